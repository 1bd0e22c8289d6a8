"""A non-editable install (the built wheel, outside the checkout) generates and finds its configs: everything it
needs is package data, nothing is read from the source tree."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile

from trustmotion.paths import REPO_ROOT

CHECK = """
import sys, trustmotion
from pathlib import Path
site = Path(sys.argv[1]).resolve()
assert Path(trustmotion.__file__).resolve().is_relative_to(site), trustmotion.__file__
from trustmotion.models.build import load_config
from trustmotion.reward.model import load_reward_config
assert load_config("dip_default")["model"]["arch"] == "dip" and load_reward_config("default")
from trustmotion.paths import config_path
assert config_path("eval", "evaluator").is_file()
from trustmotion.methods.sopo import load_sopo_config
assert load_sopo_config("dip")["k"] == 4 and load_sopo_config("mdm")["tau"] == 0.45
batch = trustmotion.generate("a person waves with both hands", seconds=2)
paths = batch.save(video=None)
print(paths["results"], batch.safety[0]["action"])
"""


def test_a_built_wheel_generates_outside_the_checkout(tmp_path):
    # build from a clean copy of what a clone has: no build/ or egg-info of an earlier build can leak in
    source = tmp_path / "source"
    ignore = shutil.ignore_patterns("build", "*.egg-info", "__pycache__", ".import_linter_cache")
    shutil.copytree(REPO_ROOT / "src", source / "src", ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy(REPO_ROOT / name, source / name)
    wheels = tmp_path / "wheels"
    subprocess.run([sys.executable, "-m", "pip", "wheel", str(source), "--no-deps", "--no-build-isolation",
                    "-q", "-w", str(wheels)], check=True, capture_output=True, timeout=300)  # fmt: skip
    (wheel,) = wheels.glob("trustmotion-*.whl")
    site = tmp_path / "site"
    zipfile.ZipFile(wheel).extractall(site)
    work = tmp_path / "elsewhere"
    work.mkdir()
    env = {**os.environ, "PYTHONPATH": str(site)}
    proc = subprocess.run([sys.executable, "-c", CHECK, str(site)], cwd=work, env=env, capture_output=True,
                          text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    results, action = proc.stdout.split()
    assert (work / results).is_file() and action == "as-written"
