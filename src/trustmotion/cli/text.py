"""`trustmotion text ...`: caption tools (synonym perturbation)."""

from __future__ import annotations

import argparse

from trustmotion.cli import add_group


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "text", help="caption tools: synonym perturbation")

    pt = sub.add_parser("perturb", help="synonym variants of a caption, meaning and safety level kept (SATO)")
    pt.add_argument("prompt", help="a motion description")
    pt.add_argument("--n", type=int, default=1, help="how many variants (default 1)")
    pt.add_argument("--seed", type=int, default=0, help="the same seed gives the same variants (default 0)")
    pt.add_argument("--strength", type=float, default=0.25,
                    help="share of the words to replace, in (0, 1] (default 0.25, about SATO's)")
    pt.add_argument("--json", action="store_true", help="print a JSON list of {original, text, share, replacements}")
    pt.set_defaults(handler=_perturb)


def _perturb(args: argparse.Namespace) -> int:
    import torch

    from trustmotion.cli import print_json
    from trustmotion.errors import TrustmotionError
    from trustmotion.text.perturb import check_caption, perturb

    if not 1 <= args.n <= 100:
        raise TrustmotionError(f"--n {args.n}: give 1 to 100 variants")
    text = check_caption(args.prompt)  # a bad caption fails before the models load
    torch.set_num_threads(1)  # one caption's safety check is too little work to share
    variants = perturb(text, n=args.n, seed=args.seed, strength=args.strength)
    if args.json:
        print_json([v.to_json() for v in variants])
    else:
        for v in variants:
            changes = ", ".join(f"{r.old} -> {r.new}" for r in v.replacements) or "no replaceable word"
            print(f"{v.text}  [{changes}]")
    return 0
