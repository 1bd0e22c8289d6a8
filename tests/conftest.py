"""Shared fixtures. Tests that need the real shared data skip, with the reason, when it is absent."""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # see trustmotion/cli.py; set before torch loads

from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from trustmotion.paths import default_data_dir  # noqa: E402


@pytest.fixture(scope="session")
def data_root() -> Path:
    root = default_data_dir()
    if root is None or not root.is_dir():
        pytest.skip("../shared/data is not present (set TRUSTMOTION_DATA to run tests on real data)")
    return root


@pytest.fixture(scope="session")
def h3d_ref(data_root: Path) -> Path:
    path = data_root / "humanml3d-reference"
    if not path.is_dir():
        pytest.skip(f"{path} is missing")
    return path


@pytest.fixture(scope="session")
def kit(data_root: Path) -> Path:
    """The KIT-ML captions folder of the shared data (tests skip without it)."""
    path = data_root / "kit-ml-captions"
    if not (path / "annotations.json").is_file():
        pytest.skip("kit-ml-captions is not in the shared data")
    return path
