"""Attention kernels at the generators' shapes (issue 7): ``F.scaled_dot_product_attention`` against a
written-out softmax(QKᵀ/√d)V in batched matrix products, bf16, on this machine.

The batch-32 profile in RESULTS.md ("Where the time goes at batch 32") puts a third of paper-size DiP's time in
the attention kernel at 61 GFLOP/s. This measures whether another kernel would do better at the shapes the
generators use (classifier-free guidance doubles the batch; 4 heads): DiP attends over 60 frames (20 prefix +
40 chunk) and a text memory of about 24 slots, MDM over 197 tokens, plus a sweep of lengths.

    python benchmarks/attention.py [--repeats 30] [--results benchmarks/RESULTS.md]
"""

from __future__ import annotations

import argparse
import math
import sys
from collections.abc import Sequence
from pathlib import Path

if __package__ in (None, ""):  # run as a script: make `benchmarks` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

import torch  # noqa: E402
import torch.nn.functional as F  # noqa: E402
from torch import Tensor  # noqa: E402

from benchmarks.common import (  # noqa: E402
    command_line,
    fmt_ci,
    machine_info,
    markdown_table,
    mean_ci,
    replace_section,
    time_calls,
)

RESULTS = Path(__file__).resolve().parent / "RESULTS.md"
# (name, batch × heads split as batch and heads, query length, key length, head dim, key padding mask)
SHAPES = [("DiP paper self-attention, batch 1", 2, 4, 60, 60, 128, False),
          ("DiP paper text cross-attention, batch 1", 2, 4, 60, 24, 128, True),
          ("MDM paper self-attention, batch 1", 2, 4, 197, 197, 128, True),
          ("DiP paper self-attention, batch 32", 64, 4, 60, 60, 128, False),
          ("DiP paper text cross-attention, batch 32", 64, 4, 60, 24, 128, True),
          ("DiP default self-attention, batch 32", 64, 4, 60, 60, 64, False),
          ("MDM paper self-attention, batch 32", 64, 4, 197, 197, 128, True),
          *((f"self-attention over {n}, batch 32", 64, 4, n, n, 128, True) for n in (80, 100, 120, 150))]  # fmt: skip


def explicit_attention(q: Tensor, k: Tensor, v: Tensor, mask: Tensor | None = None) -> Tensor:
    """softmax(QKᵀ/√d)V as two batched products; scores are added to the mask's -inf in the first product
    and the softmax runs in fp32 (bf16's is slower here and rounds the weights)."""
    b, h, lq, d = q.shape
    lk = k.shape[2]
    q3, k3, v3 = q.reshape(b * h, lq, d), k.reshape(b * h, lk, d), v.reshape(b * h, lk, d)
    if mask is None:
        scores = torch.bmm(q3, k3.transpose(1, 2)) * (1.0 / math.sqrt(d))
    else:
        add = torch.zeros(mask.shape, dtype=q.dtype).masked_fill(~mask, float("-inf"))
        scores = torch.baddbmm(add.expand(b, h, lq, lk).reshape(b * h, lq, lk), q3, k3.transpose(1, 2),
                               alpha=1.0 / math.sqrt(d))  # fmt: skip
    weights = scores.float().softmax(-1).to(v.dtype)
    return torch.bmm(weights, v3).reshape(b, h, lq, d)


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
               "explicit": lambda: explicit_attention(qb, kb, vb, mask)}  # fmt: skip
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


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--repeats", type=int, default=30)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--results", type=Path, default=RESULTS)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    with torch.inference_mode():
        rows = [measure(s, args.repeats) for s in SHAPES]
    mi = machine_info()
    head = ["shape", "batch × heads", "Lq", "Lk", "head dim", "key mask", "SDPA ms", "SDPA GFLOP/s", "SDPA max err",
            "explicit ms", "explicit GFLOP/s", "explicit max err", "SDPA time / explicit"]  # fmt: skip
    text = "\n".join([
        f"Reproduce: `{command_line('attention.py', argv)}`", "",
        f"Machine: {mi['cpu']}, {mi['logical_cpus']} logical CPUs, torch {mi['torch']}, {mi['threads']} threads, "
        f"load average {mi['load_average']}, {mi['date_utc']}.", "",
        f"bf16 inputs; ms = mean ± 95% interval over {args.repeats} calls after 3 warm-up calls; GFLOP/s on the "
        "two products' FLOPs (4·B·H·Lq·Lk·d); max err = largest absolute difference from fp32 SDPA on the same "
        "inputs (unit-variance Q, K, V). 'explicit' = `benchmarks.attention.explicit_attention`: QKᵀ by "
        "(b)addbmm with the mask as -inf, fp32 softmax, then ·V.", "",
        markdown_table(head, rows), ""])  # fmt: skip
    print(text)
    replace_section(args.results, "Attention kernels at the generators' shapes (issue 7)", text)
    print(f"wrote {args.results}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
