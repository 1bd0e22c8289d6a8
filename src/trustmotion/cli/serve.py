"""`trustmotion serve`: the HTTP API (and, at /, the viewer) on one machine."""

from __future__ import annotations

import argparse
from pathlib import Path


def default_store() -> Path:
    """Where finished jobs are kept between restarts: $XDG_CACHE_HOME/trustmotion/serve (~/.cache/...)."""
    import os

    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "trustmotion" / "serve"


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "serve", help="run the HTTP API (POST /v1/motions, docs at /docs)",
        description="Serve text-to-motion over HTTP: the bundled models are loaded once, every prompt passes the "
        "safety gate (a level-3 prompt is refused with 422 unless the request asks for its rewrite), and requests "
        "that arrive together are generated in one batch. Finished jobs are kept in --store across restarts.",
    )
    p.add_argument("--host", default="127.0.0.1", help="address to listen on (default 127.0.0.1: this machine only)")
    p.add_argument("--port", type=int, default=8000, help="port (default 8000)")
    p.add_argument("--model", action="append", choices=["dip", "mdm"], default=None,
                   help="a bundled model to serve; repeat for both (default: dip)")
    p.add_argument("--workers", type=int, default=1, help="generation threads (default 1)")
    p.add_argument("--precision", choices=["fp32", "bf16", "auto"], default="fp32",
                   help="fp32 (default), bf16, or auto (bf16 where the CPU runs it natively)")
    p.add_argument("--store", type=Path, default=None,
                   help=f"folder for jobs and their files (default {default_store()})")
    p.add_argument("--api-key-file", type=Path, default=None,
                   help="a file of API keys, one a line: requests then need one (X-API-Key or Bearer) and see only "
                        "their own jobs")
    p.add_argument("--batch-window", type=float, default=None,
                   help="seconds a request waits for others to share its batch (default 0.05)")
    p.add_argument("--max-batch", type=int, default=None, help="motions generated in one batch at most (default 16)")
    p.add_argument("--max-queue", type=int, default=None,
                   help="motions waiting at most; beyond it requests get 503 with Retry-After (default 64)")
    p.add_argument("--keep-jobs", type=int, default=None, help="finished jobs kept (default 512; oldest go first)")
    p.add_argument("--keep-hours", type=float, default=None, help="hours a finished job is kept (default 1)")
    p.set_defaults(handler=_serve)


def _serve(args: argparse.Namespace) -> int:
    import logging

    import uvicorn

    from trustmotion.errors import TrustmotionError
    from trustmotion.serve.app import create_app, read_api_keys
    from trustmotion.serve.service import ServeSettings, Service

    if not 0 < args.port < 65536:
        raise TrustmotionError(f"--port must be between 1 and 65535, got {args.port}")
    given = {"batch_window_s": args.batch_window, "max_batch_rows": args.max_batch, "max_queue_rows": args.max_queue,
             "keep_jobs": args.keep_jobs, "keep_seconds": None if args.keep_hours is None else args.keep_hours * 3600}
    given = {k: v for k, v in given.items() if v is not None}  # the rest: ServeSettings' defaults
    if given.get("batch_window_s", 0) < 0 or given.get("keep_seconds", 1) <= 0 or given.get("keep_jobs", 1) < 1:
        raise TrustmotionError("--batch-window must be 0 or more, --keep-hours and --keep-jobs positive")
    _check_port(args.host, args.port)
    keys = read_api_keys(args.api_key_file) if args.api_key_file is not None else None
    store = args.store if args.store is not None else default_store()
    if store.exists() and not store.is_dir():
        raise TrustmotionError(f"--store {store} is a file, not a folder")
    settings = ServeSettings(store=store, models=tuple(dict.fromkeys(args.model or ["dip"])),
                             precision=args.precision, workers=args.workers, **given)
    settings.max_samples = min(settings.max_samples, settings.max_batch_rows)
    service = Service(settings)
    logging.basicConfig(level=logging.INFO, format="%(asctime)s %(name)s %(levelname)s %(message)s")
    print(f"trustmotion serve: loading {', '.join(settings.models)}; jobs kept in {store}", flush=True)
    uvicorn.run(create_app(service, api_keys=keys), host=args.host, port=args.port, log_level="info")
    return 0


def _check_port(host: str, port: int) -> None:
    """A clear error, before the models load, when the address cannot be listened on."""
    import socket

    from trustmotion.errors import TrustmotionError

    try:
        infos = socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except socket.gaierror as exc:
        raise TrustmotionError(f"--host {host!r}: {exc.strerror}") from None
    family, _, _, _, addr = infos[0]
    with socket.socket(family, socket.SOCK_STREAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            s.bind(addr)
        except OSError as exc:
            raise TrustmotionError(f"cannot listen on {host}:{port}: {exc.strerror}") from None
