"""Attention kernels at the generators' shapes (issue 7): ``F.scaled_dot_product_attention`` against a
written-out softmax(QKᵀ/√d)V in batched matrix products, bf16, on this machine.

The batch-32 profile in RESULTS.md ("Where the time goes at batch 32") puts a third of paper-size DiP's time in
the attention kernel at 61 GFLOP/s. This measures whether another kernel would do better at the shapes the
generators use (classifier-free guidance doubles the batch; 4 heads): DiP attends over 60 frames (20 prefix +
40 chunk) and a text memory of about 24 slots, MDM over 197 tokens, plus a sweep of lengths.

    python benchmarks/attention.py [--repeats 30] [--generation-repeats 4] \
        [--store benchmarks/results/speed_attention.json]

``--store benchmarks/results/speed_attention.json`` also keeps what the section is made of; the committed
RESULTS.md is built from such stores by ``python benchmarks/results_md.py``.
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import trustmotion  # noqa: E402, F401  - before torch: trustmotion chooses the OpenMP wait policy

# isort: split
import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch import Tensor  # noqa: E402

from benchmarks.common import (  # noqa: E402
    command_line,
    fmt_ci,
    machine_info,
    markdown_table,
    matmul_ceiling,
    mean_ci,
    replace_section,
    time_calls,
)
from trustmotion.models.attention import batched_attention  # noqa: E402

# (name, batch × heads split as batch and heads, query length, key length, head dim, key padding mask)
SHAPES = [("DiP paper self-attention, batch 1", 2, 4, 60, 60, 128, False),
          ("DiP paper text cross-attention, batch 1", 2, 4, 60, 24, 128, True),
          ("MDM paper self-attention, batch 1", 2, 4, 197, 197, 128, True),
          ("DiP paper self-attention, batch 4", 8, 4, 60, 60, 128, False),
          ("DiP paper self-attention, batch 8", 16, 4, 60, 60, 128, False),
          ("DiP paper self-attention, batch 16", 32, 4, 60, 60, 128, False),
          ("DiP paper self-attention, batch 32", 64, 4, 60, 60, 128, False),
          ("DiP paper text cross-attention, batch 32", 64, 4, 60, 24, 128, True),
          ("DiP default self-attention, batch 32", 64, 4, 60, 60, 64, False),
          ("MDM paper self-attention, batch 32", 64, 4, 197, 197, 128, True),
          *((f"self-attention over {n}, batch 32", 64, 4, n, n, 128, True) for n in (80, 100, 120, 150))]  # fmt: skip


def inputs(b: int, h: int, lq: int, lk: int, d: int, masked: bool, seed: int = 0
           ) -> tuple[Tensor, Tensor, Tensor, Tensor | None]:  # fmt: skip
    """fp32 Q, K, V and, when ``masked``, a (B, 1, 1, Lk) key mask with each row's length in [Lk/2, Lk]."""
    g = torch.Generator().manual_seed(seed)
    q, k, v = (torch.randn(b, h, n, d, generator=g) for n in (lq, lk, lk))
    if not masked:
        return q, k, v, None
    lengths = torch.randint(lk // 2, lk + 1, (b,), generator=g)
    return q, k, v, (torch.arange(lk)[None] < lengths[:, None])[:, None, None, :]


def measure(shape: tuple, repeats: int) -> list:
    name, b, h, lq, lk, d, masked = shape
    q, k, v, mask = inputs(b, h, lq, lk, d, masked)
    ref = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)  # fp32
    qb, kb, vb = q.bfloat16(), k.bfloat16(), v.bfloat16()
    kernels = {"sdpa": lambda: F.scaled_dot_product_attention(qb, kb, vb, attn_mask=mask),
               "explicit": lambda: batched_attention(qb, kb, vb, mask)}  # fmt: skip
    flop = 2 * 2 * b * h * lq * lk * d
    row: list = [name, b * h, lq, lk, d, "yes" if masked else "no"]
    means = {}
    for kname, fn in kernels.items():
        err = (fn().float() - ref).abs().max().item()
        time_calls(fn, 3)  # warm-up
        m, half = mean_ci(time_calls(fn, repeats))
        means[kname] = m
        row += [fmt_ci(m * 1e3, half * 1e3), round(flop / m / 1e9), round(err, 4)]
    row.append(f"{means['sdpa'] / means['explicit']:.2f}")
    return row


# (model, frames): the batch-32 generations where the kernel "auto" takes the batched products
GENERATIONS = (("dip_paper", 196), ("dip_default", 196))


def end_to_end(repeats: int) -> tuple[list[list], float]:
    """Batch-32 bf16 generation (packed weights, K/V cache, SDPA) with and without the kernel "auto",
    timed by ``benchmarks.generation.bench_case``; rows and the bf16 matmul ceiling measured beside them."""
    from dataclasses import replace

    from benchmarks.generation import Case, bench_case, encode_batch, load_model
    from trustmotion.text.encoder import TextEncoder

    ceiling = matmul_ceiling("bf16")["gflops"]
    enc = encode_batch(TextEncoder(), 32)
    rows = []
    for model, frames in GENERATIONS:
        loaded = load_model(model)
        base = Case(model, 32, frames, precision="bf16")
        res = {c.short_kernel: bench_case(loaded, c, enc, {"fp32": ceiling, "bf16": ceiling}, repeats, repeats, 0.0)
               for c in (base, replace(base, short_kernel=True))}  # fmt: skip
        for on, r in res.items():
            rows.append([f"{model}, {frames} frames, batch 32: {Case(**r['case']).switches()}", r["weights"],
                         r["repeats"], fmt_ci(r["s_per_motion"], r["s_per_motion_ci95"]), round(r["gflops"]),
                         round(r["pct_of_ceiling"], 1), f"{res[False]['s_per_motion'] / r['s_per_motion']:.2f}"
                         if on else ""])  # fmt: skip
    return rows, ceiling


def format_section(store: dict[str, Any]) -> str:
    """The section of one run from what ``--store`` keeps of it (the measured rows, ready as table cells)."""
    mi, rows = store["machine"], store["rows"]
    head = ["shape", "batch × heads", "Lq", "Lk", "head dim", "key mask", "SDPA ms", "SDPA GFLOP/s", "SDPA max err",
            "explicit ms", "explicit GFLOP/s", "explicit max err", "SDPA time / explicit"]  # fmt: skip
    text = "\n".join([
        f"Reproduce: `{store['command']}`", "",
        f"Machine: {mi['cpu']}, {mi['logical_cpus']} logical CPUs, torch {mi['torch']}, {mi['threads']} threads, "
        f"load average {mi['load_average']}, {mi['date_utc']}.", "",
        f"bf16 inputs; ms = mean ± 95% interval over {store['repeats']} calls after 3 warm-up calls; GFLOP/s on the "
        "two products' FLOPs (4·B·H·Lq·Lk·d); max err = largest absolute difference from fp32 SDPA on the same "
        "inputs (unit-variance Q, K, V). 'explicit' = `trustmotion.models.attention.batched_attention`: QKᵀ by "
        "(b)addbmm with the mask as -inf, fp32 softmax, then ·V.", "",
        markdown_table(head, rows), ""])  # fmt: skip
    e2e = store.get("end_to_end")
    if e2e is not None:
        text += "\n".join([
            "", f"End to end: batch-32 generation (CFG on, the config's steps), s / motion = mean ± 95% interval "
            f"over {store['generation_repeats']} generations after a 1-step warm-up; % of the bf16 matmul ceiling "
            f"measured in this run ({e2e['ceiling']:.0f} GFLOP/s); FLOPs counted as in 'Generation speed (compare)'.",
            "", markdown_table(["configuration", "weights", "runs", "s / motion (95% CI)", "GFLOP/s", "% of ceiling",
                                "× vs SDPA"], e2e["rows"]), ""])  # fmt: skip
    return text


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--results", type=Path, default=None,
                   help="also write the report as a section of this Markdown file (the committed RESULTS.md "
                   "is built by results_md.py)")
    p.add_argument("--store", type=Path, metavar="JSON", help="also write what the section is made of "
                   "(benchmarks/results/speed_attention.json: benchmarks/results_md.py renders it)")
    p.add_argument("--generation-repeats", type=int, default=4, help="timed batch-32 generations per row "
                   "of the end-to-end table (0: kernels only)")
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    with torch.inference_mode():
        rows = [measure(s, args.repeats) for s in SHAPES]
    e2e = end_to_end(args.generation_repeats) if args.generation_repeats > 0 else None
    store = {"command": command_line("attention.py", argv), "machine": machine_info(), "repeats": args.repeats,
             "rows": rows, "generation_repeats": args.generation_repeats,
             "end_to_end": None if e2e is None else {"rows": e2e[0], "ceiling": e2e[1]}}  # fmt: skip
    if args.store is not None:
        args.store.parent.mkdir(parents=True, exist_ok=True)
        args.store.write_text(json.dumps(store, indent=1) + "\n", encoding="utf-8")
        print(f"wrote the store {args.store}", file=sys.stderr)
    text = format_section(store)
    print(text)
    if args.results is not None:
        replace_section(args.results, "Attention kernels at the generators' shapes (issue 7)", text)
        print(f"wrote {args.results}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
