"""Process-wide run-time settings: OpenMP thread waiting, chosen before torch loads (its OpenMP runtime
reads the setting once), and whether malloc keeps freed large blocks for reuse (``keep_freed_memory``).

``import trustmotion`` applies one policy for the CLI and the Python API (``apply_process_policy``).
Measured on the 2-core machine (benchmarks/RESULTS.md, "Thread settings"): between two small operators
an idle OpenMP thread that sleeps (``OMP_WAIT_POLICY=PASSIVE``) takes so long to wake on a quiet machine
that batch-1 generation is ~2x slower than with threads that spin briefly; but on a busy machine
spinning threads fight the other processes for the cores (a generation took 14x longer). So idle threads
spin briefly (``GOMP_SPINCOUNT``, tens of microseconds) when the machine has a core to spare, and sleep
otherwise (``choose_openmp_wait(interactive=False)`` always sleeps, for callers that want it). A setting the
user made is never changed.

Also the devices: ``resolve_device`` checks a device name, and ``native_bf16`` tells whether bf16 runs in
hardware there, which ``--precision auto`` and the one-line notes on emulated bf16 go by.
"""

from __future__ import annotations

import ctypes
import functools
import os

# libgomp spin iterations before sleeping: ~tens of microseconds, enough to bridge the gap between two
# operators of one forward pass, short enough to cost little when the thread is really idle
SHORT_SPIN = "30000"
# the settings libgomp reads at start-up that this module chooses between (and never overrides)
OPENMP_VARS = ("OMP_WAIT_POLICY", "GOMP_SPINCOUNT")


_CHOSEN: set[str] = set()  # the variables this module set (the others in OPENMP_VARS are the user's)


def choose_openmp_wait(interactive: bool) -> str:
    """Set the OpenMP wait policy for this process (unless the user set one); returns what is in effect."""
    if any(k in os.environ for k in OPENMP_VARS):
        return describe_openmp_wait()
    key, value = ("GOMP_SPINCOUNT", SHORT_SPIN) if interactive and _spare_core() else ("OMP_WAIT_POLICY", "PASSIVE")
    os.environ[key] = value
    _CHOSEN.add(key)
    return describe_openmp_wait()


def user_openmp_settings() -> dict[str, str]:
    """The OpenMP settings the user made (not the ones ``choose_openmp_wait`` chose)."""
    return {k: os.environ[k] for k in OPENMP_VARS if k in os.environ and k not in _CHOSEN}


_POLICY_WARNING = ("trustmotion: torch was imported before trustmotion, so the OpenMP wait policy could not be "
                   "chosen and this machine is busy: generation may be many times slower. Import trustmotion "
                   "first, or set OMP_WAIT_POLICY=PASSIVE before starting Python")


def apply_process_policy() -> str:
    """The process-level policy of ``import trustmotion`` (CLI and Python API alike), chosen once: the OpenMP
    wait policy as ``choose_openmp_wait(interactive=True)`` picks it. A user's own OpenMP settings win. When
    torch was imported first, OpenMP has read its settings already; then nothing can be chosen, and on a
    busy machine (where libgomp's default spinning is what makes generation slow) a warning says so."""
    import sys
    import warnings

    if any(k in os.environ for k in OPENMP_VARS):
        return describe_openmp_wait()
    if "torch" in sys.modules:
        if not _spare_core():
            warnings.warn(_POLICY_WARNING, RuntimeWarning, stacklevel=3)
        return "OpenMP default (torch was imported first)"
    return choose_openmp_wait(interactive=True)


def describe_openmp_wait() -> str:
    parts = [f"{k}={os.environ[k]}" for k in OPENMP_VARS if k in os.environ]
    return ", ".join(parts) or "OpenMP default (libgomp: spin, then sleep)"


def _spare_core() -> bool:
    """Whether the last minute's load average leaves more than one core idle (room for a second thread)."""
    try:
        load = os.getloadavg()[0]
    except (AttributeError, OSError):
        return False
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    return load < cores - 1


# glibc's malloc hands freed blocks above its mmap threshold (dynamic, 128 KiB to 32 MiB) back to the OS, so
# a forward pass whose activations are tens of MB (batch-32 MDM: 25 MB per feed-forward output) maps them
# afresh and page-faults them in on every call: ~28k faults, ~8% of a batch-32 MDM forward here
# (benchmarks/RESULTS.md). With fixed, higher thresholds freed blocks stay in the heap and are reused.
M_TRIM_THRESHOLD, M_MMAP_THRESHOLD = -1, -3  # mallopt's parameter numbers (malloc.h)
KEEP_MMAP_THRESHOLD = 256 << 20  # blocks up to this size come from the heap (reused), larger ones are mapped
KEEP_TRIM_THRESHOLD = 1 << 30  # free memory at the heap's top is returned to the OS only beyond this
MALLOC_VARS = ("MALLOC_MMAP_THRESHOLD_", "MALLOC_TRIM_THRESHOLD_", "MALLOC_TOP_PAD_", "MALLOC_MMAP_MAX_")


def keep_freed_memory() -> bool:
    """Make glibc's malloc keep freed large blocks for reuse, for the rest of this process (the memory a
    process holds then stays near its peak). Returns whether it is in effect: False off glibc and where the
    user set malloc's own settings (``MALLOC_*_`` variables or ``glibc.malloc`` tunables), which win."""
    if any(k in os.environ for k in MALLOC_VARS) or "glibc.malloc" in os.environ.get("GLIBC_TUNABLES", ""):
        return False
    try:
        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, AttributeError):  # not glibc (musl, macOS, Windows)
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(M_MMAP_THRESHOLD, KEEP_MMAP_THRESHOLD)) and bool(mallopt(M_TRIM_THRESHOLD, KEEP_TRIM_THRESHOLD))


def resolve_device(name: str):  # noqa: ANN201 - torch.device (torch is imported lazily, see the module doc)
    """The torch device ``name`` ("cpu", "cuda", "cuda:1", "mps") names, checked to exist in this process:
    a clear error instead of torch's deep inside the first forward pass."""
    import torch

    from trustmotion.errors import TrustmotionError

    try:
        device = torch.device(name)
    except (RuntimeError, TypeError) as exc:
        raise TrustmotionError(f"device {name!r}: not a torch device name (cpu, cuda, cuda:N, mps)",
                               param="device") from exc
    problem = None
    if device.type == "cuda":
        if not torch.cuda.is_available():
            build = "a CPU-only build" if torch.version.cuda is None else f"built for CUDA {torch.version.cuda}"
            problem = f"no CUDA GPU is usable here (torch {torch.__version__}, {build})"
        elif device.index is not None and device.index >= torch.cuda.device_count():
            problem = f"only {torch.cuda.device_count()} CUDA device(s) visible"
    elif device.type == "mps" and not (hasattr(torch.backends, "mps") and torch.backends.mps.is_available()):
        problem = "MPS is not available in this torch build or on this machine"
    elif device.type not in ("cpu", "cuda", "mps"):
        problem = "only cpu, cuda and mps are supported"
    if problem is not None:
        raise TrustmotionError(f"device {name}: {problem}", param="device")
    return device


def synchronize(device) -> None:  # noqa: ANN001 - torch.device
    """Wait for the device's queued work (GPU timings); nothing to wait for on the CPU."""
    import torch

    if device.type == "cuda":
        torch.cuda.synchronize(device)
    elif device.type == "mps":
        torch.mps.synchronize()


# CPU feature flags that mean bf16 matmuls run in hardware: x86 AVX512-BF16 / AMX-BF16 (/proc/cpuinfo), Arm
# BF16 (/proc/cpuinfo "Features", or macOS' sysctl). Without them oneDNN converts bf16 to fp32 and back around
# fp32 arithmetic: on an Ice Lake Xeon here a 2048² bf16 matmul ran at 67 GFLOP/s against 348 in fp32
# (benchmarks/RESULTS.md), so bf16 is a slowdown there, not a speed-up.
NATIVE_BF16_FLAGS = frozenset({"avx512_bf16", "amx_bf16", "bf16"})


@functools.cache
def cpu_flags() -> frozenset[str]:
    """This CPU's feature flags as the OS reports them (empty where it does not: then nothing is assumed)."""
    try:
        with open("/proc/cpuinfo", encoding="utf-8", errors="replace") as f:
            for line in f:
                key, _, value = line.partition(":")
                if key.strip().lower() in ("flags", "features"):
                    return frozenset(value.split())
    except OSError:
        pass
    try:  # macOS on Apple silicon
        import subprocess

        out = subprocess.run(["sysctl", "-n", "hw.optional.arm.FEAT_BF16"], capture_output=True, text=True,
                             timeout=2, check=False).stdout.strip()  # fmt: skip
        return frozenset({"bf16"}) if out == "1" else frozenset()
    except (OSError, subprocess.SubprocessError):
        return frozenset()


def native_bf16(device) -> bool:  # noqa: ANN001 - torch.device
    """Whether bf16 arithmetic runs in hardware on ``device``: a CUDA GPU that supports it, or a CPU with the
    flags above. MPS and unknown CPUs count as not (fp32, the reference path, is then the safe choice)."""
    import torch

    if device.type == "cuda":
        return bool(torch.cuda.is_bf16_supported())
    if device.type == "cpu":
        return bool(cpu_flags() & NATIVE_BF16_FLAGS)
    return False


def resolve_precision(precision: str, device) -> str:  # noqa: ANN001 - torch.device
    """``precision`` with "auto" made concrete: bf16 where it is native (``native_bf16``), else fp32."""
    if precision != "auto":
        return precision
    return "bf16" if native_bf16(device) else "fp32"


def emulated_bf16_note(precision: str, device, *, setting: str | None = None,  # noqa: ANN001 - torch.device
                       instead: str = "--precision auto picks the faster one") -> str | None:
    """A one-line note when bf16 was asked for on a CPU that only emulates it (None otherwise). ``setting``
    names what asked for it (default ``--precision <precision>``), ``instead`` what to do about it."""
    if not precision.startswith("bf16") or device.type != "cpu" or native_bf16(device):
        return None
    return (f"note: {setting or f'--precision {precision}'} on this CPU is emulated (no AVX512-BF16, AMX or Arm "
            f"BF16), so it runs slower than fp32; {instead}")


def autocast_bf16_note(device, instead: str) -> str | None:  # noqa: ANN001 - torch.device
    """``emulated_bf16_note`` for training's ``autocast_bf16`` (measured on an Ice Lake-class CPU: 12 reward
    training steps took 40 s with it, 22 s without); ``instead`` says how to turn it off."""
    return emulated_bf16_note("bf16-autocast", device, setting="autocast_bf16: true", instead=instead)
