"""Shared benchmark helpers: machine description, measured matmul ceilings, mean ± 95% CI, tables.

Each benchmark sets its OpenMP wait policy itself before torch loads (trustmotion.runtime): the
throughput ones sleep idle threads (they share the machine), the generation-latency one uses what
`trustmotion generate` would.
"""

from __future__ import annotations

import csv
import math
import os
import platform
import shlex
import statistics
import sys
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

CPU_FLAGS_OF_INTEREST = ("avx2", "avx512f", "avx512_bf16", "amx_bf16", "amx_tile")


# ------------------------------------------------------------------------------------------ the machine
def cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def cpu_flags() -> list[str]:
    """The flags of CPU_FLAGS_OF_INTEREST this CPU has (trustmotion.runtime reads them)."""
    from trustmotion.runtime import cpu_flags as all_flags

    have = all_flags()
    return [f for f in CPU_FLAGS_OF_INTEREST if f in have]


def command_line(script: str, argv: Sequence[str] | None = None) -> str:
    """How a benchmark was invoked, for its report: ``python benchmarks/<script> <quoted arguments>``."""
    args = sys.argv[1:] if argv is None else argv
    return " ".join(["python", f"benchmarks/{script}", *(shlex.quote(a) for a in args)])


def gpu_info(device: str) -> str | None:
    """The GPU ``device`` names, in words (name, memory, CUDA version), or None for the CPU."""
    import torch

    dev = torch.device(device)
    if dev.type == "cuda":
        props = torch.cuda.get_device_properties(dev)
        return (f"{props.name} ({props.total_memory / 2**30:.0f} GiB, {props.multi_processor_count} SMs), "
                f"CUDA {torch.version.cuda}")
    return None if dev.type == "cpu" else dev.type


def machine_info() -> dict[str, Any]:
    """What a timing depends on: CPU, core count, torch build, threads and the OpenMP wait policy."""
    import torch

    return {
        "cpu": cpu_model(),
        "cpu_flags": " ".join(cpu_flags()) or "unknown",
        "logical_cpus": os.cpu_count(),
        "torch": torch.__version__,
        "threads": torch.get_num_threads(),
        "OMP_WAIT_POLICY": os.environ.get("OMP_WAIT_POLICY", "(unset)"),
        "GOMP_SPINCOUNT": os.environ.get("GOMP_SPINCOUNT", "(unset)"),
        "python": platform.python_version(),
        "load_average": " ".join(f"{x:.2f}" for x in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a",
        "date_utc": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
    }


# ------------------------------------------------------------------------------------- matmul ceilings
def matmul_ceiling(dtype: str = "fp32", n: int = 2048, min_seconds: float = 1.0, min_runs: int = 3,
                   device: str = "cpu") -> dict[str, Any]:  # fmt: skip
    """Best achieved GFLOP/s of an (n × n) @ (n × n) matmul in ``dtype`` ("fp32" or "bf16") on ``device``.

    The best run, not the mean, is the ceiling: it is what the matmul kernel can do on this machine when
    nothing interferes. One untimed run first primes the kernel (oneDNN picks AMX/AVX-512 code then). On a
    GPU every timed product is waited for (``runtime.synchronize``); fp32 is torch's default there (no TF32
    unless the user turned it on).
    """
    import torch

    from trustmotion.runtime import synchronize

    dt = {"fp32": torch.float32, "bf16": torch.bfloat16}[dtype]
    dev = torch.device(device)
    g = torch.Generator().manual_seed(0)
    a = torch.randn(n, n, generator=g).to(dev, dt)
    b = torch.randn(n, n, generator=g).to(dev, dt)
    out = torch.empty(n, n, dtype=dt, device=dev)
    torch.mm(a, b, out=out)
    synchronize(dev)
    flops = 2 * n**3
    times: list[float] = []
    start = time.perf_counter()
    while len(times) < min_runs or time.perf_counter() - start < min_seconds:
        t0 = time.perf_counter()
        torch.mm(a, b, out=out)
        synchronize(dev)
        times.append(time.perf_counter() - t0)
    return {"dtype": dtype, "n": n, "runs": len(times), "gflops": flops / min(times) / 1e9,
            "mean_gflops": flops / statistics.fmean(times) / 1e9}


def matmul_ceilings(sizes: Sequence[int] = (1024, 2048, 4096), min_seconds: float = 1.0,
                    device: str = "cpu") -> dict[str, dict[str, Any]]:  # fmt: skip
    """fp32 and bf16 ceilings: for each dtype the size with the best GFLOP/s (all sizes kept in ``by_size``)."""
    out: dict[str, dict[str, Any]] = {}
    for dtype in ("fp32", "bf16"):
        runs = [matmul_ceiling(dtype, n, min_seconds, device=device) for n in sizes]
        best = max(runs, key=lambda r: r["gflops"])
        out[dtype] = {**best, "by_size": {r["n"]: round(r["gflops"], 1) for r in runs}}
    return out


# -------------------------------------------------------------------------------------------- statistics
def read_tsv(path: Path) -> list[dict[str, str]]:
    """The rows of a benchmark's TSV file as dicts keyed by its header (``#`` lines are comments). Fields are
    taken as written (no quoting: the files are written without it), and a row with another number of fields
    than the header is an error naming the row."""
    with path.open(newline="", encoding="utf-8") as f:
        rows = [r for r in csv.reader(f, delimiter="\t", quoting=csv.QUOTE_NONE) if r and not r[0].startswith("#")]
    if not rows:
        raise SystemExit(f"{path}: no header row")
    head, body = rows[0], rows[1:]
    for i, r in enumerate(body):
        if len(r) != len(head):
            raise SystemExit(f"{path}: row {i + 2} has {len(r)} fields, the header {len(head)}")
    return [dict(zip(head, r, strict=True)) for r in body]


def mean_ci(values: Sequence[float]) -> tuple[float, float]:
    """``trustmotion.metrics.mean_ci``, the project's one 95% interval (Student's t; NaN half-width for one
    value), imported when called so that importing this module loads neither trustmotion nor torch."""
    from trustmotion.metrics import mean_ci as student_t

    return student_t(values)


def fmt_ci(mean: float, half: float, digits: int = 3) -> str:
    """``mean ± half`` with ``digits`` significant digits for the mean (the half-width at the same decimals)."""
    if mean == 0 or not math.isfinite(mean):
        decimals = digits
    else:
        decimals = max(0, digits - 1 - int(math.floor(math.log10(abs(mean)))))
    if math.isnan(half):
        return f"{mean:.{decimals}f} (1 run)"
    return f"{mean:.{decimals}f} ± {half:.{decimals}f}"


def metric_cell(v: dict[str, Any]) -> str:
    """A protocol metric ``{"mean", "ci95"}`` as a table cell: ``mean ± half-width`` at 3 decimals, ``-`` when
    it was not computed (MultiModality off), the mean alone from one repetition."""
    if v.get("mean") is None:
        return "-"
    return f"{v['mean']:.3f}" if v.get("ci95") is None else f"{v['mean']:.3f} ± {v['ci95']:.3f}"


def time_calls(fn: Callable[[], Any], repeats: int) -> list[float]:
    """Wall seconds of ``repeats`` calls of ``fn``."""
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return times


# ------------------------------------------------------------------------------------------------ output
def markdown_table(headers: Sequence[str], rows: Sequence[Sequence[Any]]) -> str:
    """A GitHub-flavoured Markdown table; numbers right-aligned."""
    def cell(v: Any) -> str:
        return str(v).replace("|", "\\|")

    numeric = [all(isinstance(r[i], int | float) for r in rows) if rows else False for i in range(len(headers))]
    lines = ["| " + " | ".join(headers) + " |",
             "|" + "|".join("---:" if num else "---" for num in numeric) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines)


def replace_section(path: str | Path, heading: str, body: str) -> Path:
    """Write ``## heading`` + ``body`` into a Markdown file, replacing only that section (up to the next
    ``## `` heading) and keeping everything else; the section is appended when absent.

    For a user's own report file: the committed benchmarks/RESULTS.md is generated by
    ``python benchmarks/results_md.py`` from the stores in benchmarks/results/ and benchmarks/readings.md, so a
    script's section written there is replaced at the next build (commit the script's store instead)."""
    path = Path(path)
    title = f"## {heading}"
    text = path.read_text(encoding="utf-8") if path.is_file() else "# Benchmark results\n"
    lines = text.splitlines()
    start = next((i for i, ln in enumerate(lines) if ln.strip() == title), None)
    new = [title, "", *body.strip("\n").splitlines(), ""]
    if start is None:
        while lines and not lines[-1].strip():
            lines.pop()
        lines += ["", *new]
    else:
        end = next((i for i in range(start + 1, len(lines)) if lines[i].startswith("## ")), len(lines))
        lines[start:end] = new
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text("\n".join(lines).rstrip("\n") + "\n", encoding="utf-8")
    tmp.replace(path)
    return path
