"""`trustmotion reward ...`: train the step-aware reward model and evaluate its retrieval."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.cli import add_group
from trustmotion.errors import TrustmotionError


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "reward", help="the step-aware text-motion reward model (ReAlign)")

    train = sub.add_parser(
        "train", help="train (or resume) a reward model on a HumanML3D-layout corpus",
        description="Train the TMR-style reward model with ReAlign's noisy-motion training (Algorithm 1). "
        "OUT is a run folder; re-running with the same OUT resumes from its latest checkpoint. "
        "The final bundle is OUT/reward.safetensors.",
    )
    train.add_argument("--data", type=Path, required=True, help="corpus folder (HumanML3D layout)")
    train.add_argument("--out", type=Path, required=True, help="run folder (checkpoints, log.jsonl, bundle)")
    train.add_argument("--config", default="default",
                       help="a name of the package's configs/reward/ or a YAML path (default: default)")
    train.add_argument("--no-step-aware", action="store_true",
                       help="the paper's 'RM' ablation: no noise and no timestep token")
    train.add_argument("--steps", type=int, help="total optimisation steps (overrides the config)")
    train.add_argument("--batch-size", type=int, help="batch size (overrides the config)")
    train.add_argument("--time-budget", type=float, help="stop with a checkpoint after this many minutes")
    train.add_argument("--threads", type=int, default=2, help="torch CPU threads (default 2)")
    train.add_argument("--seed", type=int, help="training seed (overrides the config)")
    train.add_argument("--no-resume", action="store_true", help="start from scratch even if OUT has checkpoints")
    train.add_argument("--no-val", action="store_true", help="skip validation retrieval during training")
    train.add_argument("--json", action="store_true", help="print the summary as JSON")
    train.set_defaults(handler=_train)

    ev = sub.add_parser(
        "eval", help="text-motion retrieval of a reward model at t = 0 and at noise levels",
        description="R@1/2/3/5/10 and median rank, text->motion and motion->text, on the whole split and "
        "in batches of 32, for clean motion (t = 0) and motion noised to each level of the generator's "
        "1000-step cosine schedule. With corpus labels, a 'group' variant counts same-label items as correct.",
    )
    ev.add_argument("--ckpt", type=Path, required=True, help="bundle (.safetensors), checkpoint or run folder")
    ev.add_argument("--data", type=Path, required=True, help="corpus folder (HumanML3D layout)")
    ev.add_argument("--split", default="test", help="split name (default test)")
    ev.add_argument("--noise-levels", type=int, nargs="+", default=None,
                    help="diffusion steps to evaluate at (default 0 50 200 500 800)")
    ev.add_argument("--limit", type=int, help="use only the first N samples")
    ev.add_argument("--seed", type=int, default=0, help="seed of caption/crop/noise choices and batch shuffling")
    ev.add_argument("--no-groups", action="store_true", help="do not add the label-group variant")
    ev.add_argument("--threads", type=int, default=2)
    ev.add_argument("--json", action="store_true")
    ev.set_defaults(handler=_eval)


def _train(args: argparse.Namespace) -> int:
    import torch

    from trustmotion.cli import print_json
    from trustmotion.data.humanml3d import load_split, load_statistics
    from trustmotion.reward.model import load_reward_config
    from trustmotion.reward.retrieval import label_groups
    from trustmotion.text.encoder import load_text_encoder
    from trustmotion.train.reward import train_reward

    if args.threads < 1:
        raise TrustmotionError(f"--threads must be at least 1, got {args.threads}")
    torch.set_num_threads(args.threads)
    config = load_reward_config(args.config)
    model = dict(config.get("model", {}))
    train = dict(config.get("train", {}))
    if args.no_step_aware:
        model["step_aware"] = False
    for key, value in (("steps", args.steps), ("batch_size", args.batch_size), ("seed", args.seed)):
        if value is not None:
            if value < (0 if key == "seed" else 1):
                raise TrustmotionError(f"--{key.replace('_', '-')} must be positive, got {value}")
            train[key] = value
    if args.time_budget is not None:
        train["time_budget_s"] = 60.0 * args.time_budget
    mean, std = load_statistics(args.data)
    samples = load_split(args.data, "train")
    val = [] if args.no_val else load_split(args.data, "val")
    groups = label_groups(Path(args.data), samples)
    config = {**config, "model": model, "train": train,
              "data": {"root": str(Path(args.data).resolve()), "train_samples": len(samples),
                       "label_groups": groups is not None}}  # fmt: skip
    summary = train_reward(config, samples, args.out, mean=mean, std=std, encode=load_text_encoder().encode,
                           val_samples=val or None, groups=groups, resume=not args.no_resume)
    out = {k: v for k, v in summary.items() if k not in ("model", "ema")}
    if args.json:
        print_json(out)
    else:
        done = "finished" if out["finished"] else "stopped (resume with the same command)"
        print(f"reward model {done} at step {out['step']}/{out['steps']} in {out['wall_s']:.0f} s; "
              f"loss {out['losses'].get('loss', float('nan')):.4f}; {out['parameters'] / 1e6:.2f} M parameters"
              + (f"; bundle {out['bundle']}" if out["bundle"] else ""))
    return 0


def _eval(args: argparse.Namespace) -> int:
    import torch

    from trustmotion.cli import print_json
    from trustmotion.reward.retrieval import evaluate_checkpoint, format_table

    torch.set_num_threads(max(1, args.threads))
    result = evaluate_checkpoint(args.ckpt, args.data, args.split, args.noise_levels, seed=args.seed,
                                 limit=args.limit, groups=not args.no_groups, progress=not args.json)
    if args.json:
        print_json(result)
    else:
        print(f"{args.ckpt} ({'step-aware' if result['step_aware'] else 'not step-aware'}), split {args.split}")
        print(format_table(result))
    return 0
