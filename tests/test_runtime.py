"""OpenMP waiting chosen before torch loads, once per process by ``import trustmotion`` (API and CLI alike):
the user's setting wins; idle threads spin briefly only with a core to spare. Kept freed memory: no page faults
for a repeated large allocation once it is on; malloc settings the user made win."""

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


def _import_in_subprocess(code_before: str, load: float, env_extra: dict | None = None):  # noqa: ANN202
    env = {k: v for k, v in os.environ.items() if k not in ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")}
    env.update(env_extra or {})
    code = (f"import os, sys, warnings; os.getloadavg = lambda: ({load}, 0.0, 0.0); {code_before}"
            "warnings.simplefilter('always'); import trustmotion; "
            "print(os.environ.get('OMP_WAIT_POLICY'), os.environ.get('GOMP_SPINCOUNT'))")
    return subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="a spare core needs at least two")
def test_importing_the_package_sets_one_policy_for_api_and_cli():
    """``import trustmotion`` (the Python API, and the CLI, which imports it first) chooses the policy before torch
    loads: short spinning on a quiet machine, sleeping on a busy one, the user's own setting kept."""
    quiet = _import_in_subprocess("", 0.0)
    assert quiet.stdout.split() == ["None", runtime.SHORT_SPIN]
    busy = _import_in_subprocess("", 64.0)
    assert busy.stdout.split() == ["PASSIVE", "None"] and not busy.stderr
    mine = _import_in_subprocess("", 64.0, {"OMP_WAIT_POLICY": "ACTIVE"})
    assert mine.stdout.split() == ["ACTIVE", "None"]
    cli = _import_in_subprocess("sys.argv = ['trustmotion', 'evaluate']; import trustmotion.cli; ", 64.0)
    assert cli.stdout.split() == ["PASSIVE", "None"]


def test_torch_imported_first_on_a_busy_machine_warns():
    late = _import_in_subprocess("import torch; ", 64.0)
    assert late.stdout.split() == ["None", "None"]  # too late to choose: OpenMP read its settings already
    assert "torch was imported before trustmotion" in late.stderr and "OMP_WAIT_POLICY=PASSIVE" in late.stderr
    quiet = _import_in_subprocess("import torch; ", 0.0)
    assert "torch was imported" not in quiet.stderr  # libgomp's default is fine with a core to spare



# a fresh process each (mallopt is process-wide and one-way): page faults of 20 rounds of allocating and
# freeing an activation-sized buffer (52 MB: batch-32 MDM's fp32 feed-forward output; glibc maps blocks
# over 32 MB afresh each time whatever its dynamic threshold did) before and after
FAULTS = """
import resource, sys, torch
from trustmotion.runtime import keep_freed_memory
def faults():
    f0 = resource.getrusage(resource.RUSAGE_SELF).ru_minflt
    for _ in range(20):
        a = torch.ones(64 * 197, 1024) * 2
        del a
    return resource.getrusage(resource.RUSAGE_SELF).ru_minflt - f0
faults()
before = faults()
on = keep_freed_memory()
faults()
print(before, on, faults())
"""
PAGES = 64 * 197 * 1024 * 4 // 4096  # one buffer's worth; each round faults 2 in afresh without reuse


def run_faults(code: str = FAULTS, **extra: str) -> tuple[int, str, int]:
    env = {k: v for k, v in os.environ.items() if k not in runtime.MALLOC_VARS and k != "GLIBC_TUNABLES"} | extra
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    before, on, after = out.stdout.split()
    return int(before), on, int(after)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc settings: Linux only")
def test_kept_freed_memory_stops_the_page_faults_of_large_buffers():
    before, on, after = run_faults()
    assert on == "True"
    assert before > 10 * PAGES  # freed 52 MB blocks went back to the OS and faulted in again each round
    assert after <= 2 * PAGES  # reused from the heap: at most the heap's growth by a buffer or two, not per round


def test_malloc_settings_of_the_user_win():
    before, on, after = run_faults(MALLOC_TRIM_THRESHOLD_="131072")
    assert on == "False" and after > 0
    assert run_faults(GLIBC_TUNABLES="glibc.malloc.mmap_threshold=131072")[1] == "False"


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="glibc's malloc settings: Linux only")
@pytest.mark.parametrize(("command", "kept"), [("evaluate", True), ("generate", True), ("data", False)])
def test_generation_commands_keep_freed_memory(command, kept):
    code = (f"import sys; sys.argv = ['trustmotion', {command!r}]; import trustmotion.cli\n"
            + FAULTS.replace("on = keep_freed_memory()", "on = None"))
    before, _, after = run_faults(code)
    for faults in (before, after):  # 20 rounds: 40 buffers' worth without reuse
        assert (faults <= 2 * PAGES) if kept else (faults > 10 * PAGES), (command, faults)
