"""OpenMP waiting chosen before torch loads: the user's setting wins; generate spins briefly only with a
core to spare; every other command sleeps idle threads."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from trustmotion import runtime


@pytest.fixture
def clean_env(monkeypatch):
    for k in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT"):
        monkeypatch.delenv(k, raising=False)
    return monkeypatch


def test_interactive_on_a_quiet_machine_spins_briefly(clean_env):
    clean_env.setattr(runtime, "_spare_core", lambda: True)
    assert runtime.choose_openmp_wait(interactive=True) == f"GOMP_SPINCOUNT={runtime.SHORT_SPIN}"
    assert "OMP_WAIT_POLICY" not in os.environ


def test_busy_machine_or_batch_command_sleeps(clean_env):
    clean_env.setattr(runtime, "_spare_core", lambda: False)
    assert runtime.choose_openmp_wait(interactive=True) == "OMP_WAIT_POLICY=PASSIVE"
    clean_env.delenv("OMP_WAIT_POLICY")
    clean_env.setattr(runtime, "_spare_core", lambda: True)
    assert runtime.choose_openmp_wait(interactive=False) == "OMP_WAIT_POLICY=PASSIVE"
    assert "GOMP_SPINCOUNT" not in os.environ


def test_a_user_setting_is_kept(clean_env):
    clean_env.setenv("OMP_WAIT_POLICY", "ACTIVE")
    clean_env.setattr(runtime, "_spare_core", lambda: True)
    assert runtime.choose_openmp_wait(interactive=True) == "OMP_WAIT_POLICY=ACTIVE"
    assert "GOMP_SPINCOUNT" not in os.environ


def test_spare_core_follows_the_load_average(monkeypatch):
    cores = len(os.sched_getaffinity(0))
    monkeypatch.setattr(os, "getloadavg", lambda: (0.0, 0.0, 0.0))
    assert runtime._spare_core() is (cores >= 2)
    monkeypatch.setattr(os, "getloadavg", lambda: (float(cores), 0.0, 0.0))
    assert runtime._spare_core() is False


def test_cli_sets_the_policy_before_torch_loads():
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    code = ("import sys; sys.argv = ['trustmotion', 'evaluate']; import trustmotion.cli, os; "
            "print(os.environ.get('OMP_WAIT_POLICY'), 'torch' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["PASSIVE", "False"]
