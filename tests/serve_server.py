"""A real `trustmotion serve` process on 127.0.0.1 and a free port, for the server and browser tests."""

from __future__ import annotations

import socket
import subprocess
import sys
import time
from pathlib import Path


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_server(port: int, store: Path, *extra: str) -> subprocess.Popen:
    """The server, once /healthz answers; its output goes to ``server.log`` beside ``store`` (a pipe nobody
    reads would fill up and stall it)."""
    log = store.parent / "server.log"
    with open(log, "ab") as out:
        proc = subprocess.Popen([sys.executable, "-m", "trustmotion.cli", "serve", "--port", str(port), "--store",
                                 str(store), "--batch-window", "0", *extra], stdout=out, stderr=subprocess.STDOUT)
    import httpx

    end = time.time() + 120
    while time.time() < end:
        if proc.poll() is not None:
            raise AssertionError(f"server exited: {log.read_text(errors='replace')[-2000:]}")
        try:
            if httpx.get(f"http://127.0.0.1:{port}/healthz", timeout=1).status_code == 200:
                return proc
        except httpx.HTTPError:
            time.sleep(0.3)
    proc.kill()
    raise AssertionError("server did not start in 120 s")
