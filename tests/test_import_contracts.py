"""The import contracts of pyproject.toml ([tool.importlinter]): no library module imports the command line, and
the lowest layer imports nothing above it. A broken contract names the import that breaks it."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

from trustmotion.paths import REPO_ROOT


def test_import_contracts_hold():
    exe = shutil.which("lint-imports") or str(Path(sys.executable).with_name("lint-imports"))
    proc = subprocess.run([exe, "--no-cache", str(REPO_ROOT / "pyproject.toml")], cwd=REPO_ROOT / "src",
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-2000:]
    assert "2 kept, 0 broken" in proc.stdout
