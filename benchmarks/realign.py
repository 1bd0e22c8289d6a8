"""ReAlign on our corpus and evaluator (issue 5 §3): scale selection on val, the paper's Tables 5 and 6 on test.

Every row is the evaluation protocol (``trustmotion.eval.protocol.run_protocol``, MultiModality off) over
one generator configuration: the bundled generator, with or without ReAlign's reward-gradient hook
(``trustmotion.methods.realign``), with the step-aware reward or the "RM" reward trained without noise.

    # 1. choose μ (text weight) and η (motion weight) on the validation split
    python benchmarks/realign.py select --model dip --mu 0 10 30 100 --eta 0 30 --reps 3
    # 2. Table 5 (T2M / M2M / both, step-aware on and off) and Table 6 (CFG × ReAlign) on test, at the
    #    scales chosen on val (RESULTS.md: μ = 3000 and η = 0 for DiP; Table 5's M2M rows need an η > 0:
    #    100, the first grid's M2M value)
    python benchmarks/realign.py table5 --model dip --mu 3000 --eta 100 --rm-reward runs/reward_rm --reps 20 \
        --json runs/table5_dip.json --reuse runs/table5_dip.json [--only "T2M, step-aware"]
    python benchmarks/realign.py table6 --model dip --mu 3000 --eta 0 --guidance 1 2.5 7.5 --reps 20 \
        --json runs/table6_dip.json --reuse runs/table6_dip.json runs/table5_dip.json

A 20-repetition ReAlign row on DiP's test split takes 35–40 min on a 2-core CPU (unguided: 21), so a
table can be filled over several runs (or in parallel lanes): ``--only NAME ...`` runs those rows,
``--json`` keeps each finished row with the setting it was measured in, and ``--reuse FILE ...`` takes
rows from earlier JSON files whose row and setting (model, generator file, precision, split, samples,
repetitions, seed, evaluator, the generator's default guidance scale) match exactly. The report lists the
rows still missing; ``--report-only`` writes it from the reused rows without running anything.
``--chunk-reps K`` stores a row every K repetitions (with each repetition's values), so a run stopped
mid-row resumes after its last stored piece. The pieces use a whole run's draws and seeds; their numbers
agree with one whole run up to rounding (text embeddings are cached per process, so a caption's embedding
depends on the batch it was first encoded in: FID 41.777 against 41.784 in a 16-sample check). Each piece
records the machine it ran on (CPU model, bf16 native or emulated); a table whose rows ran on several
machines names them beside s / motion.

Selection rule (``select``): among the rows whose FID interval is not above the unguided row's (mean minus
half-width at most the unguided mean plus half-width), the one with the highest R@3, ties broken by
MM-Dist. The report is printed and written as a section of ``--results`` (one per mode and model); the committed
benchmarks/RESULTS.md is built from the ``--json`` stores by ``python benchmarks/results_md.py``.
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
from benchmarks.common import metric_cell as cell  # noqa: E402
from trustmotion.errors import TrustmotionError  # noqa: E402

DEFAULT_DATA = Path("/work/corpus/bandai")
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


ALL_STEPS = (0.0, 1.0)


def steps_label(step_range: tuple[float, float]) -> str:
    return "" if tuple(step_range) == ALL_STEPS else f", steps {step_range[0]:g}:{step_range[1]:g}"


def select_rows(mus: Sequence[float], etas: Sequence[float], reward: str | None,
                step_ranges: Sequence[tuple[float, float]] = (ALL_STEPS,),
                guidance: float | None = None) -> list[Row]:  # fmt: skip
    """The grid, every row at one CFG scale (None: the generator's default, as Table 5's rows)."""
    rows = [Row("no ReAlign", guidance=guidance)]
    rows += [Row(f"μ={m:g}, η={e:g}{steps_label(r)}", m, e, reward, guidance=guidance, step_range=tuple(r))
             for m in mus for e in etas if m != 0.0 or e != 0.0 for r in step_ranges]  # fmt: skip
    return rows


def table5_rows(mu: float, eta: float, reward: str | None, rm_reward: str | None,
                step_range: tuple[float, float] = ALL_STEPS) -> list[Row]:  # fmt: skip
    """The paper's Table 5 ablation: T2M only, M2M only, both; with the step-aware reward and with RM."""
    rows = [Row("baseline (no ReAlign)")]
    r = tuple(step_range)
    for label, path in (("step-aware", reward), ("RM (no step awareness)", rm_reward)):
        if label.startswith("RM") and rm_reward is None:
            continue
        rows += [Row(f"T2M, {label}", mu, 0.0, path, step_range=r), Row(f"M2M, {label}", 0.0, eta, path, step_range=r),
                 Row(f"T2M + M2M, {label}", mu, eta, path, step_range=r)]  # fmt: skip
    return rows


def table6_rows(mu: float, eta: float, guidances: Sequence[float], reward: str | None,
                step_range: tuple[float, float] = ALL_STEPS) -> list[Row]:  # fmt: skip
    """The paper's Table 6: classifier-free guidance scales, each without and with ReAlign."""
    rows = []
    for g in guidances:
        rows += [Row(f"CFG {g:g}", guidance=g),
                 Row(f"CFG {g:g} + ReAlign", mu, eta, reward, guidance=g, step_range=tuple(step_range))]
    return rows


# ----------------------------------------------------------------------------------- rows kept across runs
def row_key(row: dict[str, Any], setting: dict[str, Any] | None) -> str:
    """What makes two measured rows the same measurement: the row's configuration (not its display name)
    and the setting it was measured in. Guidance None is the generator's default (``setting["guidance"]``),
    so Table 5's baseline and Table 6's row at the default scale are one measurement."""
    conf = {k: v for k, v in row.items() if k != "name"}
    conf["step_range"] = [float(x) for x in conf.get("step_range", ALL_STEPS)]
    if conf.get("guidance") is None and setting is not None:
        conf["guidance"] = setting.get("guidance")
    if conf.get("guidance") is not None:
        conf["guidance"] = float(conf["guidance"])
    return json.dumps([conf, setting], sort_keys=True, default=float)


def load_results(path: Path) -> list[dict[str, Any]]:
    """The measured rows of a ``--json`` file (final or partial)."""
    try:
        data = json.loads(Path(path).read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise TrustmotionError(f"{path}: not a readable results file ({exc})") from None
    rows = data.get("results") if isinstance(data, dict) else None
    if not isinstance(rows, list):
        raise TrustmotionError(f"{path}: not a realign.py results file (no 'results' list)")
    return [r for r in rows if isinstance(r, dict) and isinstance(r.get("row"), dict)]


def merge_results(prior: Sequence[dict[str, Any]], done: Sequence[dict[str, Any]]) -> list[dict[str, Any]]:
    """A store's rows after a run: every earlier row kept unless the run re-measured it (same row, same
    setting), then the run's rows."""
    fresh = {row_key(r["row"], r.get("setting")) for r in done}
    return [r for r in prior if row_key(r["row"], r.get("setting")) not in fresh] + list(done)


def table_results(rows: Sequence[Row], measured: Sequence[dict[str, Any]], setting: dict[str, Any]
                  ) -> tuple[list[dict[str, Any]], list[str]]:  # fmt: skip
    """The table's rows in order, from whichever run measured them (named as the table names them), and
    the names of the rows no run has measured yet."""
    by_key = {row_key(r["row"], r.get("setting")): r for r in measured}
    keys = [row_key(asdict(r), setting) for r in rows]
    done = [{**by_key[k], "row": asdict(r)} for r, k in zip(rows, keys, strict=True) if k in by_key]
    return done, [r.name for r, k in zip(rows, keys, strict=True) if k not in by_key]


def load_reusable(files: Sequence[Path], setting: dict[str, Any]) -> dict[str, dict[str, Any]]:
    """Finished rows of earlier ``--json`` files measured in exactly ``setting``, by ``row_key``."""
    return {row_key(r["row"], setting): r for f in files for r in load_results(f) if r.get("setting") == setting}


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


def reps_done(entry: dict[str, Any]) -> int | None:
    """Repetitions a stored row holds: those of its ``per_rep`` record; None (all) for a row stored whole."""
    per_rep = entry.get("per_rep")
    return None if per_rep is None else len(per_rep["reps"])


def is_complete(entry: dict[str, Any]) -> bool:
    done = reps_done(entry)
    return done is None or done >= int((entry.get("setting") or {}).get("reps", done))


UNRECORDED = {"cpu": "not recorded", "bf16": "not recorded"}  # the machine of pieces stored before it was kept


def piece_machine(device: Any = None, products: str | None = None) -> dict[str, str]:
    """The machine a piece of repetitions ran on, as its s / motion depends on it: the CPU's model and
    whether ``device`` (default the CPU) runs bf16 natively, and if not, how its products were taken:
    ``products``, the generator's ``bf16_products`` (the stored tables are bf16; on the Ice Lake-class CPU,
    which emulates it, an MDM CFG 7.5 repetition took 746 s with oneDNN's products and 273 s with "fp32",
    the same bf16 numbers as fp32 products, models.packed)."""
    import torch

    from benchmarks.common import cpu_model
    from trustmotion.runtime import native_bf16

    native = native_bf16(torch.device("cpu") if device is None else device)
    how = "native" if native else "as fp32 products" if products == "fp32" else "emulated"
    return {"cpu": cpu_model(), "bf16": how}


def join_piece(entry: dict[str, Any] | None, result: dict[str, Any], seconds: float, row: Row, n: int,
               threads: int, setting: dict[str, Any] | None,
               machine: dict[str, str] | None = None) -> dict[str, Any]:  # fmt: skip
    """A stored row after one more piece of repetitions (``result`` from ``run_protocol``): the pieces'
    per-repetition values joined and summarised as one run of them all would be. ``machine``
    (``piece_machine``) is kept per piece, with its number of repetitions, under ``machines``."""
    from trustmotion.eval.protocol import summarise

    new = result["per_rep"]
    if entry is None:
        per_rep = new
    else:
        old = entry["per_rep"]
        per_rep = {"reps": old["reps"] + new["reps"], "generation_seconds": old["generation_seconds"]
                   + new["generation_seconds"], **{side: {k: old[side][k] + new[side][k] for k in new[side]}
                                                   for side in ("real", "generated")}}  # fmt: skip
    gen_s = sum(per_rep["generation_seconds"]) / len(per_rep["generation_seconds"])
    out = {"row": asdict(row), "generated": summarise(per_rep["generated"]), "real": summarise(per_rep["real"]),
           "seconds": (entry["seconds"] if entry else 0.0) + seconds, "s_per_motion": gen_s / n,
           "threads": threads, "setting": setting, "per_rep": per_rep}  # fmt: skip
    machines = list((entry or {}).get("machines", []))
    if entry is not None and not machines:  # pieces stored before machines were recorded
        machines.append({**UNRECORDED, "reps": len(entry["per_rep"]["reps"])})
    if machine is not None:
        out["machines"] = machines + [{**machine, "reps": len(new["reps"])}]
    elif machines:
        out["machines"] = machines
    return out


def progress_note(entry: dict[str, Any] | None, reps: int) -> str:
    """`` (K of N repetitions stored)`` for a row stored in pieces, else nothing."""
    return "" if entry is None else f" ({reps_done(entry)} of {reps} repetitions stored)"


def run_rows(rows: Sequence[Row], gen: Any, evaluator: Any, samples: Sequence[Any], reps: int, seed: int,
             index_data: Path | None, progress: bool = True, length_sorted: bool = False,
             on_row: Callable[[list[dict[str, Any]]], None] | None = None,
             setting: dict[str, Any] | None = None, chunk_reps: int | None = None,
             started: dict[str, dict[str, Any]] | None = None) -> list[dict[str, Any]]:  # fmt: skip
    """One protocol run per row, in pieces of ``chunk_reps`` repetitions (None: all at once), a row in
    ``started`` (by ``row_key``) resumed after its stored repetitions; ``on_row(results so far)`` after
    each piece, so a stopped run keeps every piece it finished."""
    import torch

    from trustmotion.eval.protocol import ProtocolConfig, run_protocol

    if chunk_reps is not None and chunk_reps < 1:
        raise TrustmotionError(f"--chunk-reps must be at least 1, got {chunk_reps}")
    realigns: dict[Any, Any] = {}
    out: list[dict[str, Any]] = []
    machine = piece_machine(getattr(gen, "device", None), getattr(gen, "bf16_products", None))
    for row in rows:
        key = row_key(asdict(row), setting)
        entry = (started or {}).get(key)
        if progress:
            print(f"row {row.name} ({time.strftime('%H:%M:%S')})", file=sys.stderr)
        generate = make_generate(gen, row, realigns, index_data)
        first = 0 if entry is None else (reps_done(entry) or reps)  # started rows are stored in pieces
        while first < reps:
            stop = reps if chunk_reps is None else min(reps, first + chunk_reps)
            t0 = time.time()
            cfg = ProtocolConfig(reps=reps, seed=seed, multimodality=False, length_sorted=length_sorted,
                                 rep_range=(first, stop))  # fmt: skip
            result = run_protocol(evaluator, samples, generate, cfg, progress=progress)
            entry = join_piece(entry, result, time.time() - t0, row, len(samples), torch.get_num_threads(), setting,
                               machine)  # fmt: skip
            out = [e for e in out if row_key(e["row"], e.get("setting")) != key] + [entry]
            if progress:
                g = entry["generated"]
                print(f"{row.name} ({stop} of {reps} repetitions): R@3 {g['r_precision_top3']['mean']:.3f} FID "
                      f"{g['fid']['mean']:.3f} MM-Dist {g['mm_dist']['mean']:.3f} "
                      f"({entry['s_per_motion']:.3f} s/motion)", file=sys.stderr)  # fmt: skip
            if on_row is not None:
                on_row(out)
            first = stop
    return out


def choose(results: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The selection rule of the module doc; the first row is the unguided reference."""
    base = results[0]["generated"]["fid"]
    limit = base["mean"] + (base["ci95"] or 0.0)
    ok = [r for r in results if r["generated"]["fid"]["mean"] - (r["generated"]["fid"]["ci95"] or 0.0) <= limit]
    return max(ok, key=lambda r: (r["generated"]["r_precision_top3"]["mean"], -r["generated"]["mm_dist"]["mean"]))


def whole_table_args(argv: Sequence[str]) -> list[str]:
    """The arguments that measure every row at once: ``argv`` without ``--only``, ``--reuse`` (and their
    values) and ``--report-only``, for the report's reproduce line when a table was filled run by run."""
    out, skipping = [], False
    for a in argv:
        if a.startswith("--"):
            skipping = a.split("=", 1)[0] in ("--only", "--reuse", "--chunk-reps")
            if skipping or a == "--report-only":
                continue
        if not skipping:
            out.append(a)
    return out


# ------------------------------------------------------------------------------------------------- report
def machine_labels(results: Sequence[dict[str, Any]]) -> tuple[list[str], list[str]]:
    """Per row, the machines its repetitions ran on as letters ("B", or "A 5 + B 15" for a row stored in
    pieces on two), and the legend of the letters; both empty when the rows share one machine (or none
    recorded one), as the report's Machine line then says where the times come from."""
    def kind(m: dict[str, Any]) -> tuple[str, str]:
        return m["cpu"], m["bf16"]

    pieces = [[(kind(m), m.get("reps") or 0) for m in r.get("machines") or [UNRECORDED]] for r in results]
    kinds = list(dict.fromkeys(k for row in pieces for k, _ in row))
    if len(kinds) < 2:
        return [], []
    letter = {k: chr(ord("A") + i) for i, k in enumerate(kinds)}
    labels = []
    for row in pieces:
        reps: dict[str, int] = {}  # repetitions per machine, in the order the pieces ran
        for k, n in row:
            reps[letter[k]] = reps.get(letter[k], 0) + n
        labels.append(next(iter(reps)) if len(reps) == 1 else " + ".join(f"{x} {n}" for x, n in reps.items()))
    legend = [f"{letter[k]}: {k[0]}" + ("" if k == kind(UNRECORDED) else f", bf16 {k[1]}") for k in kinds]
    return labels, legend


def report(mode: str, results: Sequence[dict[str, Any]], command: str, machine: dict[str, Any],
           info: dict[str, Any], missing: Sequence[str] = ()) -> str:  # fmt: skip
    """The section of one run: how it was invoked, the machine it ran on, then ``report_body``."""
    return "\n".join([f"Reproduce: `{command}`", "",
                      f"Machine: {machine['cpu']}, {machine['logical_cpus']} logical CPUs, torch {machine['torch']}, "
                      f"{machine['threads']} threads, load average {machine['load_average']}, {machine['date_utc']}.",
                      "", report_body(mode, results, info, missing)])  # fmt: skip


def report_body(mode: str, results: Sequence[dict[str, Any]], info: dict[str, Any],
                missing: Sequence[str] = ()) -> str:  # fmt: skip
    """What a store holds of a table (``info`` and the rows, in the table's order): the setting line, the
    table, the machines of its times, the rows not run yet and, for ``select``, the chosen row.
    ``benchmarks/results_md.py`` renders the committed tables with it."""
    threads = {r.get("threads") for r in results}
    per_row = len(threads) > 1  # rows from lanes with other thread counts: say which, beside their time
    machines, legend = machine_labels(results)  # rows from other machines: say which, likewise
    notes = ["threads"] * per_row + ["machine"] * bool(machines)
    head = ["configuration", *(h for _, h in COLUMNS), "s / motion" + (f" ({', '.join(notes)})" if notes else "")]
    rows = [["Real", *(cell(results[0]["real"][k]) for k, _ in COLUMNS), ""]]
    for i, r in enumerate(results):
        tags = [str(r.get("threads"))] * per_row + ([machines[i]] if machines else [])
        rows.append([r["row"]["name"], *(cell(r["generated"][k]) for k, _ in COLUMNS),
                     f"{r['s_per_motion']:.3f}" + (f" ({', '.join(tags)})" if tags else "")])
    lines = [f"Generator {info['generator']}; split `{info['split']}` ({info['n']} samples), {info['reps']} "
             f"repetitions (mean ± 95% interval), MultiModality off; evaluator `{info['evaluator']}`; "
             f"{info['seconds'] / 60:.0f} min in all{info.get('realign', '')}"
             f"{'; prompts batched in order of length' if info.get('length_sorted') else ''}.", "",
             markdown_table(head, rows), ""]  # fmt: skip
    if legend:
        lines += ["Machines of the s / motion column: " + "; ".join(legend) + ". The other columns are the "
                  "same setting and protocol on any of them.", ""]  # fmt: skip
    if missing:
        lines += ["Not run yet (the table is incomplete): " + "; ".join(missing) + ".", ""]
    if mode == "select" and not (results[0]["row"].get("text_weight") or results[0]["row"].get("motion_weight")):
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
    p.add_argument("--guidance", type=float, nargs="+", metavar="W",
                   help="CFG scales (table6; default 1 2.5 7.5); select: one scale for every row (default: the "
                   "generator's), e.g. to ask on val whether a Table 6 row's μ suits its scale")
    p.add_argument("--reward", help="step-aware reward bundle or run (default: the bundled one)")
    p.add_argument("--rm-reward", help="reward trained with --no-step-aware, for table5's RM rows")
    p.add_argument("--index-data", type=Path, help="corpus of the M2M retrieval index (default: --data)")
    p.add_argument("--steps", dest="step_ranges", nargs="+", default=["0:1"], metavar="A:B",
                   help="guided fraction(s) of the sampling steps (select: one row per range; tables: the first)")
    p.add_argument("--only", nargs="+", metavar="NAME", help="run only these rows (names as in the table)")
    p.add_argument("--reuse", type=Path, nargs="+", default=[], metavar="JSON",
                   help="take finished rows from these earlier --json files when row and setting match")
    p.add_argument("--report-only", action="store_true", help="run nothing; report the reused rows")
    p.add_argument("--chunk-reps", type=int, metavar="K", help="store each row every K repetitions, so a "
                   "stopped run resumes (with --json F --reuse F) after its last stored piece")
    p.add_argument("--precision", default="bf16", choices=["fp32", "bf16"])
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--attention", choices=["sdpa", "auto"], default="sdpa",
                   help="attention kernel (default sdpa, as the stored tables were measured; models.attention)")
    p.add_argument("--sort-lengths", action="store_true",
                   help="batch prompts in order of length (faster, other noise draws: rows are kept apart)")
    p.add_argument("--results", type=Path, default=None,
                   help="also write the report as a section of this Markdown file (the committed RESULTS.md "
                   "is built by results_md.py)")
    p.add_argument("--title", help="section heading in --results (default: from the mode and the model)")
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)

    import torch

    from trustmotion.data.humanml3d import load_split
    from trustmotion.eval import DEFAULT_EVALUATOR
    from trustmotion.eval.evaluator import load_evaluator
    from trustmotion.generation.pipeline import load_generator
    from trustmotion.methods.realign import parse_step_range
    from trustmotion.runtime import emulated_bf16_note

    torch.set_num_threads(max(1, args.threads))
    split = args.split or ("val" if args.mode == "select" else "test")
    ranges = [parse_step_range(r) for r in args.step_ranges]
    scale = None  # select's one CFG scale for all its rows (None: the generator's)
    if args.mode == "select":
        if args.guidance is not None and len(args.guidance) != 1:
            raise TrustmotionError(f"select takes one --guidance scale for all its rows, got {len(args.guidance)}")
        scale = None if args.guidance is None else args.guidance[0]
        rows = select_rows(args.mu, args.eta, args.reward, ranges, scale)
    elif args.mode == "table5":
        rows = table5_rows(args.mu[0], args.eta[0], args.reward, args.rm_reward, ranges[0])
    else:
        rows = table6_rows(args.mu[0], args.eta[0], args.guidance or [1.0, 2.5, 7.5], args.reward, ranges[0])
    unknown = sorted(set(args.only or ()) - {r.name for r in rows})
    if unknown:
        raise TrustmotionError(f"--only: no row named {unknown[0]!r} in {args.mode} (rows: "
                               + "; ".join(r.name for r in rows) + ")")
    gen = load_generator(args.model, precision=args.precision, attention=args.attention)
    note = emulated_bf16_note(gen.precision, gen.device)  # the stored tables are bf16: say when that is slow here
    if note is not None:
        print(note, file=sys.stderr)
    evaluator = load_evaluator(DEFAULT_EVALUATOR)
    samples = load_split(args.data, split, progress=True)
    if args.limit is not None:
        samples = samples[: args.limit]
    setting = {"model": args.model, "generator": gen.path.name, "precision": args.precision, "split": split,
               "n": len(samples), "reps": args.reps, "seed": args.seed, "evaluator": DEFAULT_EVALUATOR.name,
               "guidance": gen.default_guidance}  # fmt: skip
    if args.sort_lengths:  # only when set, so rows measured before the option still match their setting
        setting["length_sorted"] = True
    if args.attention != "sdpa":
        setting["attention"] = args.attention
    # `--json F --reuse F` resumes a table; F does not exist yet on the first run
    stored = load_reusable([f for f in args.reuse if f != args.json or f.is_file()], setting)
    reusable = {k: r for k, r in stored.items() if is_complete(r)}
    started = {k: r for k, r in stored.items() if not is_complete(r)}  # resumed after their repetitions
    wanted = set(args.only) if args.only else {r.name for r in rows}
    todo = [] if args.report_only else [r for r in rows
                                        if r.name in wanted and row_key(asdict(r), setting) not in reusable]

    # --json is a store: rows it already holds (any setting) are kept, a re-measured row replaces its own
    prior = load_results(args.json) if args.json and args.json.is_file() else []

    def store(done: list[dict[str, Any]], **extra: Any) -> None:
        if args.json:
            merged = merge_results(prior, done)
            args.json.write_text(json.dumps({**extra, "results": merged}, indent=2, default=float) + "\n")

    new = run_rows(todo, gen, evaluator, samples, args.reps, args.seed, args.index_data or args.data,
                   length_sorted=args.sort_lengths, on_row=lambda done: store(done, partial=True), setting=setting,
                   chunk_reps=args.chunk_reps, started=started)
    pieces = {row_key(r["row"], setting): r for r in [*started.values(), *new] if not is_complete(r)}
    results, missing = table_results(rows, [*reusable.values(), *(r for r in new if is_complete(r))], setting)
    keys = {r.name: row_key(asdict(r), setting) for r in rows}
    missing = [name + progress_note(pieces.get(keys[name]), args.reps) for name in missing]
    if not results:
        raise TrustmotionError("no rows measured or reused: nothing to report"
                               + (f" (stored in part: {'; '.join(m for m in missing if 'stored)' in m)})"
                                  if pieces else ""))
    command = command_line("realign.py", whole_table_args(sys.argv[1:] if argv is None else list(argv)))
    kernel = f", attention {args.attention}" if args.attention != "sdpa" else ""
    info = {"generator": f"{gen.path.name} ({gen.arch}, {args.precision}{kernel})", "split": split, "n": len(samples),
            "reps": args.reps, "evaluator": DEFAULT_EVALUATOR.name,
            "seconds": sum(r["seconds"] for r in results), "length_sorted": args.sort_lengths}  # fmt: skip
    if args.mode != "select":
        info["realign"] = (f"; ReAlign rows at μ = {args.mu[0]:g}, η = {args.eta[0]:g}, guided steps "
                           f"{ranges[0][0]:g}:{ranges[0][1]:g}")
    elif scale is not None:
        info["realign"] = f"; every row at CFG {scale:g} (the generator's default: {gen.default_guidance:g})"
    text = report(args.mode, results, command, machine_info(), info, missing)
    print(text)
    title = {"select": "ReAlign scale selection", "table5": "ReAlign Table 5", "table6": "ReAlign Table 6"}
    at = "" if scale is None else f" at CFG {scale:g}"
    if args.results is not None:
        replace_section(args.results, args.title or f"{title[args.mode]}{at} ({gen.arch})", text)
        print(f"wrote {args.results}", file=sys.stderr)
    store(new, info=info, table=[r["row"]["name"] for r in results], missing=missing)
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except TrustmotionError as exc:
        sys.exit(f"error: {exc}")
