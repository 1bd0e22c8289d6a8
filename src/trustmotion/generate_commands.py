"""`trustmotion generate`: text to motion files with a bundled (or given) generator."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "generate", help="generate motion from text",
        description="Generate 3D human motion from text; writes results.npy (MDM layout), joints.npy, "
        "a BVH and a video per motion, and prints their paths.",
    )
    p.add_argument("text", nargs="?", help="the prompt (or use --prompts for one prompt per 2-second chunk)")
    p.add_argument("--prompts", nargs="+", metavar="PROMPT",
                   help="DiP only: one prompt per 40-frame chunk, e.g. --prompts 'walk forward' 'wave'")
    p.add_argument("--model", default="dip", help="dip, mdm, or a path to a generator .safetensors (default dip)")
    p.add_argument("--seconds", type=float, default=6.0, help="motion length in seconds (default 6)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-samples", type=int, default=1, help="motions per prompt (different noise)")
    p.add_argument("--guidance", type=float, default=None, help="classifier-free guidance scale (model default)")
    p.add_argument("--steps", type=int, default=None, help="sampling steps (model default: DiP 10, MDM 50)")
    p.add_argument("--sampler", choices=["ddpm", "ddim"], default="ddpm")
    p.add_argument("--precision", choices=["fp32", "bf16-autocast", "bf16"], default="fp32",
                   help="bf16 runs a bf16 copy of the network (about 2x faster on CPUs with bf16 support)")
    p.add_argument("--out", type=Path, default=Path("generated"), help="output folder (default ./generated)")
    p.add_argument("--video", choices=["mp4", "gif", "none"], default="mp4")
    p.add_argument("--overwrite", action="store_true", help="replace files already in --out")
    p.add_argument("--json", action="store_true", help="print paths and timings as JSON")
    add_realign_arguments(p)
    p.set_defaults(handler=_generate)


def add_realign_arguments(p: argparse.ArgumentParser) -> None:
    """ReAlign's switches (reward-gradient guidance, trustmotion.methods.realign); also for other commands."""
    g = p.add_argument_group("ReAlign (reward-guided sampling)")
    g.add_argument("--realign", action="store_true", help="guide sampling with the step-aware reward model")
    g.add_argument("--realign-text-weight", type=float, default=None, metavar="MU",
                   help="text-to-motion reward weight mu (default 1; the paper gives none: to be chosen on val)")
    g.add_argument("--realign-motion-weight", type=float, default=None, metavar="ETA",
                   help="motion-to-motion reward weight eta (default 1; 0 needs no retrieval index)")
    g.add_argument("--realign-steps", default=None, metavar="A:B",
                   help="fraction of the sampling steps guided, 0 = first (noisiest) to 1 = last (default 0:1)")
    g.add_argument("--reward", type=Path, default=None, metavar="PATH",
                   help="reward model bundle, checkpoint or run folder (default: the bundled one)")
    g.add_argument("--reward-index-data", type=Path, default=None, metavar="DIR",
                   help="corpus whose train split is the retrieval database (default: the reward's training corpus)")


def realign_from_args(args: argparse.Namespace):  # noqa: ANN201 - trustmotion.methods.realign.ReAlign or None
    """The ReAlign object the switches ask for, or None without --realign (other switches then refused)."""
    from trustmotion.errors import TrustmotionError

    extra = [name for name in ("realign_text_weight", "realign_motion_weight", "realign_steps", "reward",
                               "reward_index_data") if getattr(args, name) is not None]
    if not args.realign:
        if extra:
            raise TrustmotionError(f"--{extra[0].replace('_', '-')} needs --realign")
        return None
    from trustmotion.methods.realign import (
        DEFAULT_MOTION_WEIGHT,
        DEFAULT_STEP_RANGE,
        DEFAULT_TEXT_WEIGHT,
        ReAlign,
        ReAlignConfig,
        parse_step_range,
    )

    config = ReAlignConfig(
        text_weight=DEFAULT_TEXT_WEIGHT if args.realign_text_weight is None else args.realign_text_weight,
        motion_weight=DEFAULT_MOTION_WEIGHT if args.realign_motion_weight is None else args.realign_motion_weight,
        step_range=DEFAULT_STEP_RANGE if args.realign_steps is None else parse_step_range(args.realign_steps),
    )
    return ReAlign.from_files(args.reward, args.reward_index_data, config, progress=True)


def _generate(args: argparse.Namespace) -> int:
    import time

    from trustmotion.cli import print_json
    from trustmotion.errors import TrustmotionError
    from trustmotion.pipeline import load_generator, seconds_to_frames

    if args.prompts and args.text:
        raise TrustmotionError("give either a prompt or --prompts, not both")
    if not args.prompts and args.text is None:
        raise TrustmotionError("no prompt given (trustmotion generate \"a person waves with both hands\")")
    if args.num_samples < 1:
        raise TrustmotionError(f"--num-samples must be at least 1, got {args.num_samples}")
    if args.steps is not None and args.steps < 1:
        raise TrustmotionError(f"--steps must be positive, got {args.steps}")
    n_frames = seconds_to_frames(args.seconds)
    t0 = time.perf_counter()
    gen = load_generator(args.model, precision=args.precision)
    prompt = list(args.prompts) if args.prompts else args.text
    gen.encoder  # noqa: B018 - load the text encoder now so its time counts as loading
    realign = realign_from_args(args)
    load_s = time.perf_counter() - t0
    run = gen.generate if realign is None else lambda *a, **k: realign.generate(gen, *a, **k)
    batch = run([prompt] * args.num_samples, [n_frames] * args.num_samples, seed=args.seed,
                guidance=args.guidance, steps=args.steps, sampler=args.sampler)
    t1 = time.perf_counter()
    paths = batch.save(args.out, video=None if args.video == "none" else args.video, overwrite=args.overwrite)
    timings = {"load_s": round(load_s, 3), "generate_s": round(batch.timings["generate_s"], 3),
               "save_s": round(time.perf_counter() - t1, 3)}
    if args.json:
        info = {"paths": paths, "timings": timings, "model": str(gen.path), "frames": n_frames,
                "texts": batch.texts}
        if realign is not None:
            cfg, guide = realign.config, realign.last_guide
            info["realign"] = {"text_weight": cfg.text_weight, "motion_weight": cfg.motion_weight,
                               "step_range": list(cfg.step_range), "guided_steps": len(guide.trace),
                               "retrieved": {str(k): v for k, v in guide.retrieved.items()}}
        print_json(info)
    else:
        for key in ("results", "joints"):
            print(paths[key])
        for path in [*paths["bvh"], *paths["video"]]:
            print(path)
        print(f"generated {len(batch.texts)} motion(s) of {n_frames} frames in {timings['generate_s']:.2f} s "
              f"(model load {timings['load_s']:.2f} s)")
    return 0
