"""`trustmotion sopo train`: SoPo preference fine-tuning of a generator (trustmotion.methods.sopo)."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.cli import add_group


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "sopo", help="SoPo: semi-online preference fine-tuning of a generator")
    train = sub.add_parser(
        "train", help="fine-tune MDM or DiP with SoPo on a HumanML3D-layout corpus (resumable)",
        description="SoPo (paper 002): DPO against a frozen copy of the start, the dataset motion preferred over "
        "the lowest-scoring of K motions the model samples online. Running the same command again resumes OUT "
        "from its latest checkpoint. Export a bundle with: trustmotion train export OUT --data DIR --out "
        "FILE.safetensors",
    )
    train.add_argument("--model", choices=("dip", "mdm"), required=True, help="the generator's architecture")
    train.add_argument("--data", type=Path, required=True, help="HumanML3D-layout corpus folder")
    train.add_argument("--out", type=Path, required=True, help="run folder (resumed when it has checkpoints)")
    train.add_argument("--init", help="the generator bundle or run to start from, also the frozen reference "
                       "(default: the bundled generator of --model)")
    train.add_argument("--config", help="a SoPo config name (the package's configs/sopo/) or a YAML path "
                       "(default: the one named --model)")
    train.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                       help="override SoPo options, e.g. steps=200 k=2 pairs=offline reweight=false tau=0.5")
    train.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    train.add_argument("--json", action="store_true", help="print the run summary as JSON")
    train.set_defaults(handler=_train)


def _train(args: argparse.Namespace) -> int:
    from trustmotion.cli import print_json
    from trustmotion.errors import TrustmotionError
    from trustmotion.methods.sopo import sopo_from_corpus

    if args.threads is not None and args.threads < 1:
        raise TrustmotionError(f"--threads must be at least 1, got {args.threads}")
    summary = sopo_from_corpus(args.model, args.data, args.out, init=args.init, config=args.config,
                               overrides=args.set, threads=args.threads)
    if args.json:
        print_json(summary)
    else:
        terms = summary.get("terms", {})
        print(f"SoPo {args.model} to step {summary['step']} in {summary['wall_s']:.0f} s (loss "
              f"{summary['loss']:.4f}, unpreferred used {terms.get('l_used', float('nan')):.2f}) -> {args.out}; "
              f"export: trustmotion train export {args.out} --data {args.data} --out FILE.safetensors")
    return 0
