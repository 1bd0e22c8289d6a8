"""Where the shared real data lives by default."""

from __future__ import annotations

import importlib.resources
import os
from pathlib import Path

from trustmotion.errors import OutputExistsError, TrustmotionError

PACKAGE_DIR = Path(str(importlib.resources.files("trustmotion")))  # installed package data lives below it
REPO_ROOT = PACKAGE_DIR.parent.parent  # a source checkout's root (tests, benchmarks); not in an installed package
CONFIG_DIR = PACKAGE_DIR / "configs"  # models/, reward/, eval/: YAML recipes, package data


def config_path(kind: str, name_or_path: str | Path) -> Path:
    """A config by name (``dip_default`` -> configs/<kind>/dip_default.yaml, from the installed package) or a
    path to a YAML file."""
    path = Path(name_or_path)
    if path.suffix:
        return path
    return CONFIG_DIR / kind / f"{name_or_path}.yaml"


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
            f"data folder not found ({found or '../shared/data'}); give its path or set TRUSTMOTION_DATA",
            param="data_root",
        )
    return found


def humanml3d_reference_dir(data_root: str | Path | None = None) -> Path:
    return require_data_dir(data_root) / "humanml3d-reference"


# ------------------------------------------------------------------------------------------ run folders
DEFAULT_OUTPUT_ROOT = Path("generated")  # relative: beside where the user runs the command
_SLUG_CHARS = 40


def slug(text: str, limit: int = _SLUG_CHARS) -> str:
    """A short file-name-safe form of ``text`` ("a person waves" -> "a-person-waves")."""
    words = "".join(c.lower() if c.isalnum() else " " for c in text).split()
    out = ""
    for w in words:
        nxt = f"{out}-{w}" if out else w
        if len(nxt) > limit:
            break
        out = nxt
    return out or "run"


def new_run_dir(label: str, root: str | Path | None = None) -> Path:
    """Create and return a new numbered folder ``root/NNNN-<label slug>`` (``root``: ./generated); the
    number is one past the highest already there, so earlier runs are never touched."""
    root = Path(DEFAULT_OUTPUT_ROOT if root is None else root)
    if root.exists() and not root.is_dir():
        raise OutputExistsError(root, "exists and is not a folder", replaceable=False)
    root.mkdir(parents=True, exist_ok=True)
    taken = [int(p.name[:4]) for p in root.iterdir() if p.name[:4].isdigit()]
    n = max(taken, default=0) + 1
    while True:  # another process may take a number between the scan and mkdir
        path = root / f"{n:04d}-{slug(label)}"
        try:
            path.mkdir()
            return path
        except FileExistsError:
            n += 1
