"""Where the shared real data lives by default."""

from __future__ import annotations

import os
from pathlib import Path

from trustmotion.errors import TrustmotionError

PACKAGE_DIR = Path(__file__).resolve().parent
REPO_ROOT = PACKAGE_DIR.parent.parent


def default_data_dir() -> Path | None:
    """`$TRUSTMOTION_DATA`, else `../shared/data` beside the checkout or the working directory."""
    env = os.environ.get("TRUSTMOTION_DATA")
    if env:
        return Path(env)
    for base in (Path.cwd(), REPO_ROOT):
        candidate = base.parent / "shared" / "data"
        if candidate.is_dir():
            return candidate
    return None


def require_data_dir(path: str | Path | None = None) -> Path:
    """The data folder to use, or a clear error saying how to give one."""
    found = Path(path) if path is not None else default_data_dir()
    if found is None or not found.is_dir():
        raise TrustmotionError(
            f"data folder not found ({found or '../shared/data'}); pass --data-root or set TRUSTMOTION_DATA"
        )
    return found


def humanml3d_reference_dir(data_root: str | Path | None = None) -> Path:
    return require_data_dir(data_root) / "humanml3d-reference"
