"""What ReAlign adds to a generation's time, split into the guide's own time (the reward model's forward and
backward at each step) and the rest (denoiser, guidance, sampler), per CFG scale (issue 5 §3's cost).

    python benchmarks/realign_cost.py --model mdm --guidance 1 7.5 --repeats 2

Each configuration generates one batch of ``--batch`` prompts of ``--frames`` frames; configurations run in
alternating order (forward, then backward) so a drifting machine speed falls on every row alike. With
``--flush-denormal both`` each row is also run with denormal floats flushed to zero, to tell whether tiny
gradients slow the arithmetic. Nothing else should run on the CPU meanwhile.

``--store benchmarks/results/speed_realign_cost.json`` also keeps what the report is made of; the committed
RESULTS.md is built from such stores by ``python benchmarks/results_md.py``.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # as benchmarks/realign.py, whose costs this explains

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Sequence  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, fmt_ci, machine_info, markdown_table, mean_ci  # noqa: E402

PROMPTS = ("a person walks forward slowly", "someone kicks with the right leg", "a man waves both hands",
           "a person jumps in place", "the figure turns around and sits", "a person punches forward twice",
           "someone runs in a circle", "a person bows politely")  # fmt: skip


class TimedHook:
    """A step hook that adds up the wall time spent inside the hook it wraps."""

    def __init__(self, hook: Any) -> None:
        self.hook, self.seconds = hook, 0.0

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        t0 = time.perf_counter()
        out = self.hook(*args, **kwargs)
        self.seconds += time.perf_counter() - t0
        return out


def time_rows(gen: Any, realign: Any, configs: Sequence[tuple[float, bool, bool]], batch: int, frames: int,
              repeats: int) -> dict[tuple[float, bool, bool], list[tuple[float, float]]]:  # fmt: skip
    """(wall, guide) seconds per motion of each (guidance, realign on, flush denormals) over the repeats."""
    import torch

    prompts = [PROMPTS[i % len(PROMPTS)] for i in range(batch)]
    lengths = [frames] * batch
    times: dict[tuple[float, bool, bool], list[tuple[float, float]]] = {c: [] for c in configs}
    for rep in range(repeats):
        for cfg in (configs if rep % 2 == 0 else list(configs)[::-1]):
            guidance, on, flush = cfg
            torch.set_flush_denormal(flush)
            hook = TimedHook(realign.hook(gen, prompts, lengths)) if on else None
            t0 = time.perf_counter()
            gen.generate(prompts, lengths, seed=rep, guidance=guidance, step_hook=hook)
            wall = time.perf_counter() - t0
            torch.set_flush_denormal(False)
            times[cfg].append((wall / batch, (hook.seconds if hook else 0.0) / batch))
    return times


def report(times: dict[tuple[float, bool, bool], list[tuple[float, float]]]) -> str:
    """One row per configuration: s / motion, the guide's share and the rest, mean ± 95% CI over the repeats."""
    rows = []
    for (guidance, on, flush), v in times.items():
        wall, guide = [w for w, _ in v], [g for _, g in v]
        rest = [w - g for w, g in v]
        rows.append([f"CFG {guidance:g}" + (" + ReAlign" if on else ""), "yes" if flush else "no", len(v),
                     fmt_ci(*mean_ci(wall)), fmt_ci(*mean_ci(guide)) if on else "", fmt_ci(*mean_ci(rest))])
    return markdown_table(["configuration", "denormals flushed", "runs", "s / motion", "guide s / motion",
                           "rest s / motion"], rows)


def format_section(store: dict[str, Any]) -> str:
    """The report of one run from what ``--store`` keeps of it: how it was run, the machine, the setting and
    ``report``'s table."""
    info = store["machine"]
    times = {(t["guidance"], t["realign"], t["flush"]): [tuple(x) for x in t["runs"]] for t in store["times"]}
    return "\n".join([
        f"Reproduce: `{store['command']}`",
        f"Machine: {info['cpu']} ({info['logical_cpus']} logical CPUs; flags: {info['cpu_flags']}), "
        f"torch {info['torch']}, {info['threads']} threads, load average {info['load_average']}, {info['date_utc']}",
        f"{store['model']}_default ({store['precision']}), batch {store['batch']} × {store['frames']} frames, ReAlign "
        f"at μ = {store['text_weight']:g}, η = 0, every step; mean ± 95% CI over {store['repeats']} runs", "",
        report(times)])  # fmt: skip


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--model", default="mdm", choices=("mdm", "dip"))
    p.add_argument("--guidance", type=float, nargs="+", default=[1.0, 7.5])
    p.add_argument("--batch", type=int, default=32)
    p.add_argument("--frames", type=int, default=120)
    p.add_argument("--repeats", type=int, default=2)
    p.add_argument("--precision", default="bf16", choices=("fp32", "bf16"))
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--flush-denormal", choices=("no", "both"), default="no")
    p.add_argument("--store", type=Path, metavar="JSON", help="also write what the report is made of "
                   "(benchmarks/results/speed_realign_cost.json: benchmarks/results_md.py renders it)")
    args = p.parse_args(argv)
    if args.batch < 1 or args.frames < 1 or args.repeats < 1:
        p.error("--batch, --frames and --repeats must be positive")

    import torch

    from trustmotion.generation.pipeline import load_generator
    from trustmotion.methods.realign import ReAlign, ReAlignConfig

    torch.set_num_threads(args.threads)
    gen = load_generator(args.model, precision=args.precision, attention="sdpa")
    realign = ReAlign.from_files(config=ReAlignConfig.for_generator(args.model, motion_weight=0.0))
    flushes = (False, True) if args.flush_denormal == "both" else (False,)
    configs = [(g, on, f) for f in flushes for g in args.guidance for on in (False, True)]
    # warm-up outside the timings, through the guide too, so no row pays the reward's first backward
    time_rows(gen, realign, [(args.guidance[0], True, False)], 1, min(args.frames, 40), 1)
    times = time_rows(gen, realign, configs, args.batch, args.frames, args.repeats)
    store = {"command": command_line("realign_cost.py", argv), "machine": machine_info(), "model": args.model,
             "precision": gen.precision, "batch": args.batch, "frames": args.frames,
             "text_weight": realign.config_for(gen).text_weight, "repeats": args.repeats,
             "times": [{"guidance": g, "realign": on, "flush": f, "runs": v} for (g, on, f), v in times.items()]}
    if args.store is not None:
        args.store.parent.mkdir(parents=True, exist_ok=True)
        args.store.write_text(json.dumps(store, indent=1) + "\n", encoding="utf-8")
        print(f"wrote the store {args.store}", file=sys.stderr)
    print(format_section(store))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
