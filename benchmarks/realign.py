"""ReAlign on our corpus and evaluator (issue 5 §3): scale selection on val, the paper's Tables 5 and 6 on test.

Every row is the evaluation protocol (``trustmotion.eval.protocol.run_protocol``, MultiModality off) over
one generator configuration: the bundled generator, with or without ReAlign's reward-gradient hook
(``trustmotion.methods.realign``), with the step-aware reward or the "RM" reward trained without noise.

    # 1. choose μ (text weight) and η (motion weight) on the validation split
    python benchmarks/realign.py select --model dip --mu 0 10 30 100 --eta 0 30 --reps 3
    # 2. Table 5 (T2M / M2M / both, step-aware on and off) and Table 6 (CFG × ReAlign) on test
    python benchmarks/realign.py table5 --model dip --mu 30 --eta 30 --rm-reward runs/reward_rm --reps 20
    python benchmarks/realign.py table6 --model dip --mu 30 --eta 30 --guidance 1 2.5 7.5 --reps 20

Selection rule (``select``): among the rows whose FID interval is not above the unguided row's (mean minus
half-width at most the unguided mean plus half-width), the one with the highest R@3, ties broken by
MM-Dist. Results go to ``benchmarks/RESULTS.md`` (one section per mode and model) with the command.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # before torch loads: idle threads sleep, not spin

import argparse  # noqa: E402
import json  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from collections.abc import Callable, Sequence  # noqa: E402
from dataclasses import asdict, dataclass  # noqa: E402
from pathlib import Path  # noqa: E402
from typing import Any  # noqa: E402

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from benchmarks.common import command_line, machine_info, markdown_table, replace_section  # noqa: E402
from trustmotion.errors import TrustmotionError  # noqa: E402

DEFAULT_DATA = Path("/work/corpus/bandai")
RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
COLUMNS = (("r_precision_top1", "R@1 ↑"), ("r_precision_top2", "R@2 ↑"), ("r_precision_top3", "R@3 ↑"),
           ("fid", "FID ↓"), ("mm_dist", "MM-Dist ↓"), ("diversity", "Diversity →"))  # fmt: skip


@dataclass(frozen=True)
class Row:
    """One generator configuration. ``reward`` None = the bundled step-aware reward; μ = η = 0 = no ReAlign."""

    name: str
    text_weight: float = 0.0
    motion_weight: float = 0.0
    reward: str | None = None
    guidance: float | None = None
    step_range: tuple[float, float] = (0.0, 1.0)

    @property
    def guided(self) -> bool:
        return self.text_weight != 0.0 or self.motion_weight != 0.0


def select_rows(mus: Sequence[float], etas: Sequence[float], reward: str | None) -> list[Row]:
    rows = [Row("no ReAlign")]
    rows += [Row(f"μ={m:g}, η={e:g}", m, e, reward) for m in mus for e in etas if m != 0.0 or e != 0.0]
    return rows


def table5_rows(mu: float, eta: float, reward: str | None, rm_reward: str | None) -> list[Row]:
    """The paper's Table 5 ablation: T2M only, M2M only, both; with the step-aware reward and with RM."""
    rows = [Row("baseline (no ReAlign)")]
    for label, path in (("step-aware", reward), ("RM (no step awareness)", rm_reward)):
        if label.startswith("RM") and rm_reward is None:
            continue
        rows += [Row(f"T2M, {label}", mu, 0.0, path), Row(f"M2M, {label}", 0.0, eta, path),
                 Row(f"T2M + M2M, {label}", mu, eta, path)]  # fmt: skip
    return rows


def table6_rows(mu: float, eta: float, guidances: Sequence[float], reward: str | None) -> list[Row]:
    """The paper's Table 6: classifier-free guidance scales, each without and with ReAlign."""
    rows = []
    for g in guidances:
        rows += [Row(f"CFG {g:g}", guidance=g), Row(f"CFG {g:g} + ReAlign", mu, eta, reward, guidance=g)]
    return rows


# ------------------------------------------------------------------------------------------------ running
def make_generate(gen: Any, row: Row, realigns: dict[Any, Any], index_data: Path | None
                  ) -> Callable[[list[str], list[int], int], list[Any]]:  # fmt: skip
    """The protocol's ``generate(texts, lengths, seed)`` for one row (ReAlign objects shared per reward)."""
    from trustmotion.methods.realign import ReAlign, ReAlignConfig

    run = gen.generate
    if row.guided:
        key = (row.reward, row.motion_weight != 0.0)
        if key not in realigns:  # loads the reward (and builds or reads the cached index) once per reward
            realigns[key] = ReAlign.from_files(row.reward, index_data if key[1] else None,
                                               ReAlignConfig(motion_weight=1.0 if key[1] else 0.0))  # fmt: skip
        base = realigns[key]
        realign = ReAlign(base.reward, ReAlignConfig(row.text_weight, row.motion_weight, row.step_range), base.index)
        run = lambda *a, **k: realign.generate(gen, *a, **k)  # noqa: E731

    def generate(texts: list[str], lengths: list[int], seed: int) -> list[Any]:
        return run(list(texts), [int(n) for n in lengths], seed=seed, guidance=row.guidance).features

    return generate


def run_rows(rows: Sequence[Row], gen: Any, evaluator: Any, samples: Sequence[Any], reps: int, seed: int,
             index_data: Path | None, progress: bool = True,
             on_row: Callable[[list[dict[str, Any]]], None] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """One protocol run per row; ``on_row(results so far)`` after each (a long run keeps what it finished)."""
    from trustmotion.eval.protocol import ProtocolConfig, run_protocol

    realigns: dict[Any, Any] = {}
    out = []
    for row in rows:
        generate = make_generate(gen, row, realigns, index_data)
        t0 = time.time()
        cfg = ProtocolConfig(reps=reps, seed=seed, multimodality=False)
        result = run_protocol(evaluator, samples, generate, cfg, progress=progress)
        gen_s = result["config"]["generation_seconds_per_rep"]
        out.append({"row": asdict(row), "generated": result["rows"]["generated"], "real": result["rows"]["real"],
                    "seconds": time.time() - t0, "s_per_motion": gen_s / len(samples)})  # fmt: skip
        if progress:
            g = result["rows"]["generated"]
            print(f"{row.name}: R@3 {g['r_precision_top3']['mean']:.3f} FID {g['fid']['mean']:.3f} "
                  f"MM-Dist {g['mm_dist']['mean']:.3f} ({gen_s / len(samples):.3f} s/motion)", file=sys.stderr)
        if on_row is not None:
            on_row(out)
    return out


def choose(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The selection rule of the module doc; the first row is the unguided reference."""
    base = results[0]["generated"]["fid"]
    limit = base["mean"] + (base["ci95"] or 0.0)
    ok = [r for r in results if r["generated"]["fid"]["mean"] - (r["generated"]["fid"]["ci95"] or 0.0) <= limit]
    return max(ok, key=lambda r: (r["generated"]["r_precision_top3"]["mean"], -r["generated"]["mm_dist"]["mean"]))


# ------------------------------------------------------------------------------------------------- report
def cell(v: dict[str, float | None]) -> str:
    if v["mean"] is None:
        return "-"
    return f"{v['mean']:.3f} ± {v['ci95']:.3f}"


def report(mode: str, results: Sequence[dict[str, Any]], command: str, machine: dict[str, Any],
           info: dict[str, Any]) -> str:  # fmt: skip
    head = ["configuration", *(h for _, h in COLUMNS), "s / motion"]
    rows = [["Real", *(cell(results[0]["real"][k]) for k, _ in COLUMNS), ""]]
    rows += [[r["row"]["name"], *(cell(r["generated"][k]) for k, _ in COLUMNS), round(r["s_per_motion"], 3)]
             for r in results]  # fmt: skip
    lines = [f"Reproduce: `{command}`", "",
             f"Machine: {machine['cpu']}, {machine['logical_cpus']} logical CPUs, torch {machine['torch']}, "
             f"{machine['threads']} threads, load average {machine['load_average']}, {machine['date_utc']}.", "",
             f"Generator {info['generator']}; split `{info['split']}` ({info['n']} samples), {info['reps']} "
             f"repetitions (mean ± 95% interval), MultiModality off; evaluator `{info['evaluator']}`; "
             f"{info['seconds'] / 60:.0f} min in all.", "",
             markdown_table(head, rows), ""]  # fmt: skip
    if mode == "select":
        best = choose(results)
        lines += [f"Chosen on {info['split']}: **{best['row']['name']}** (highest R@3 whose FID interval is not "
                  "above the unguided row's).", ""]  # fmt: skip
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("mode", choices=["select", "table5", "table6"])
    p.add_argument("--model", default="dip", help="dip, mdm or a generator bundle (default dip)")
    p.add_argument("--data", type=Path, default=DEFAULT_DATA, help=f"corpus folder (default {DEFAULT_DATA})")
    p.add_argument("--split", default=None, help="default: val for select, test for the tables")
    p.add_argument("--limit", type=int, help="evaluate only the first N samples of the split")
    p.add_argument("--reps", type=int, default=20)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--mu", type=float, nargs="+", default=[30.0], help="text-reward weight(s)")
    p.add_argument("--eta", type=float, nargs="+", default=[30.0], help="motion-reward weight(s)")
    p.add_argument("--guidance", type=float, nargs="+", default=[1.0, 2.5, 7.5], help="CFG scales (table6)")
    p.add_argument("--reward", help="step-aware reward bundle or run (default: the bundled one)")
    p.add_argument("--rm-reward", help="reward trained with --no-step-aware, for table5's RM rows")
    p.add_argument("--index-data", type=Path, help="corpus of the M2M retrieval index (default: --data)")
    p.add_argument("--precision", default="bf16", choices=["fp32", "bf16"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--results", type=Path, default=RESULTS)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)

    import torch

    from trustmotion.data.humanml3d import load_split
    from trustmotion.eval.commands import DEFAULT_EVALUATOR
    from trustmotion.eval.evaluator import load_evaluator
    from trustmotion.pipeline import load_generator

    torch.set_num_threads(max(1, args.threads))
    split = args.split or ("val" if args.mode == "select" else "test")
    if args.mode == "select":
        rows = select_rows(args.mu, args.eta, args.reward)
    elif args.mode == "table5":
        rows = table5_rows(args.mu[0], args.eta[0], args.reward, args.rm_reward)
    else:
        rows = table6_rows(args.mu[0], args.eta[0], args.guidance, args.reward)
    gen = load_generator(args.model, precision=args.precision)
    evaluator = load_evaluator(DEFAULT_EVALUATOR)
    samples = load_split(args.data, split, progress=True)
    if args.limit is not None:
        samples = samples[: args.limit]
    t0 = time.time()

    def save_partial(done: list[dict[str, Any]]) -> None:
        if args.json:
            args.json.write_text(json.dumps({"partial": True, "results": done}, indent=2, default=float) + "\n")

    results = run_rows(rows, gen, evaluator, samples, args.reps, args.seed, args.index_data or args.data,
                       on_row=save_partial)
    command = command_line("realign.py", argv)
    info = {"generator": f"{gen.path.name} ({gen.arch}, {args.precision})", "split": split, "n": len(samples),
            "reps": args.reps, "evaluator": DEFAULT_EVALUATOR.name, "seconds": time.time() - t0}  # fmt: skip
    text = report(args.mode, results, command, machine_info(), info)
    print(text)
    title = {"select": "ReAlign scale selection", "table5": "ReAlign Table 5", "table6": "ReAlign Table 6"}
    replace_section(args.results, f"{title[args.mode]} ({gen.arch})", text)
    print(f"wrote {args.results}", file=sys.stderr)
    if args.json:
        args.json.write_text(json.dumps({"info": info, "results": results}, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TrustmotionError as exc:
        sys.exit(f"error: {exc}")
