"""`trustmotion train ...`: train a generator on a corpus, export a run as a generator bundle."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.cli import add_group


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "train", help="train generators and export them as bundles")

    gen = sub.add_parser(
        "generator", help="train an MDM or DiP denoiser on a HumanML3D-layout corpus (resumable)",
        description="Train (or resume) a generator run. Under torchrun it trains data-parallel "
        "(gloo on CPU, NCCL on GPU): torchrun --nproc_per_node 2 -m trustmotion.cli.train ...",
    )
    add_train_arguments(gen)
    gen.add_argument("--json", action="store_true", help="print the run summary as JSON")
    gen.set_defaults(handler=_train)

    export = sub.add_parser("export", help="write a generator bundle (.safetensors) from a run's latest checkpoint")
    export.add_argument("run", type=Path, help="a run folder or one checkpoint folder")
    export.add_argument("--data", type=Path, required=True, help="the corpus the run was trained on (statistics)")
    export.add_argument("--out", type=Path, required=True, help="output .safetensors bundle")
    export.add_argument("--recipe", type=Path, help="a JSON file with the recipe to store in the bundle")
    export.add_argument("--sentence-only", action="store_true",
                        help="a DiP with the sentence slot: the bundle reads that slot alone (word_tokens: false)")
    export.add_argument("--overwrite", action="store_true")
    export.set_defaults(handler=_export)


def add_train_arguments(parser: argparse.ArgumentParser) -> None:
    """The training arguments shared by `trustmotion train generator` and `python -m trustmotion.cli.train`."""
    parser.add_argument("--config", required=True,
                        help="a model config name (the package's configs/models/) or a YAML path")
    parser.add_argument("--data", required=True, help="HumanML3D-layout corpus folder")
    parser.add_argument("--out", required=True, help="run folder (resumed when it has checkpoints)")
    parser.add_argument("--set", nargs="*", default=[], metavar="KEY=VALUE",
                        help="override training options, e.g. steps=2000 batch_size=32 autocast_bf16=true")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads per process")
    parser.add_argument("--fresh", action="store_true", help="start over: the run folder's checkpoints are removed")
    parser.add_argument("--init", help="fine-tune: start from this generator bundle or run (same model config)")
    parser.add_argument("--extra-captions", type=Path,
                        help="an extra-captions bank (content<TAB>caption; trustmotion data kit-captions writes one)")
    parser.add_argument("--extra-caption-prob", type=float, default=0.5,
                        help="how often a training item takes an extra caption of its content (default 0.5)")


def _train(args: argparse.Namespace) -> int:
    from trustmotion.cli import print_json
    from trustmotion.train.loop import train_from_corpus

    summary = train_from_corpus(args.config, args.data, args.out, overrides=args.set, threads=args.threads,
                                fresh=args.fresh, init=args.init, extra_captions=args.extra_captions,
                                extra_caption_prob=args.extra_caption_prob)
    if args.json:
        print_json(summary)
    else:
        print(f"trained {args.config} to step {summary.get('step')} in {summary.get('wall_s', 0):.0f} s -> {args.out}")
    return 0


def _export(args: argparse.Namespace) -> int:
    import json

    from trustmotion.errors import TrustmotionError
    from trustmotion.generation.bundle import export_bundle

    if args.out.exists() and not args.overwrite:
        raise TrustmotionError(f"{args.out} exists; pass --overwrite to replace it")
    recipe = json.loads(args.recipe.read_text()) if args.recipe else None
    print(export_bundle(args.run, args.data, args.out, recipe=recipe, sentence_only=args.sentence_only))
    return 0


def main(argv: list[str] | None = None) -> int:
    """``python -m trustmotion.cli.train --config dip_default --data DIR --out RUN`` (or under torchrun)."""
    import json
    import os

    import torch.distributed as dist

    from trustmotion.train.loop import train_from_corpus

    parser = argparse.ArgumentParser(prog="python -m trustmotion.cli.train", description=main.__doc__)
    add_train_arguments(parser)
    args = parser.parse_args(argv)
    summary = train_from_corpus(args.config, args.data, args.out, overrides=args.set, threads=args.threads,
                                fresh=args.fresh, init=args.init, extra_captions=args.extra_captions,
                                extra_caption_prob=args.extra_caption_prob)
    if int(os.environ.get("RANK", "0")) == 0:
        print(json.dumps(summary))
    if dist.is_initialized():
        dist.destroy_process_group()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
