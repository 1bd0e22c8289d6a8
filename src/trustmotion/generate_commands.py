"""`trustmotion generate`: text to motion files with a bundled (or given) generator."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.generator_options import add_generator_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "generate", help="generate motion from text",
        description="Generate 3D human motion from text; writes results.npy (MDM layout), joints.npy, "
        "a BVH and a video per motion, and prints their paths.",
    )
    p.add_argument("text", nargs="?", help="the prompt (or use --prompts for one prompt per 2-second chunk)")
    p.add_argument("--prompts", nargs="+", metavar="PROMPT",
                   help="DiP only: one prompt per 40-frame chunk, e.g. --prompts 'walk forward' 'wave'")
    p.add_argument("--seconds", type=float, default=6.0, help="motion length in seconds (default 6)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--num-samples", type=int, default=1, help="motions per prompt (different noise)")
    p.add_argument("--out", type=Path, default=Path("generated"), help="output folder (default ./generated)")
    p.add_argument("--video", choices=["mp4", "gif", "none"], default="mp4")
    p.add_argument("--overwrite", action="store_true", help="replace files already in --out")
    p.add_argument("--json", action="store_true", help="print paths and timings as JSON")
    add_generator_arguments(p)
    p.set_defaults(handler=_generate)


def _generate(args: argparse.Namespace) -> int:
    import time

    from trustmotion.cli import print_json
    from trustmotion.errors import TrustmotionError
    from trustmotion.generator_options import generator_from_args
    from trustmotion.pipeline import seconds_to_frames

    if args.prompts and args.text:
        raise TrustmotionError("give either a prompt or --prompts, not both")
    if not args.prompts and args.text is None:
        raise TrustmotionError("no prompt given (trustmotion generate \"a person waves with both hands\")")
    if args.num_samples < 1:
        raise TrustmotionError(f"--num-samples must be at least 1, got {args.num_samples}")
    n_frames = seconds_to_frames(args.seconds)
    t0 = time.perf_counter()
    gen, run, realign = generator_from_args(args)
    prompt = list(args.prompts) if args.prompts else args.text
    gen.encoder  # noqa: B018 - load the text encoder now so its time counts as loading
    load_s = time.perf_counter() - t0
    batch = run([prompt] * args.num_samples, [n_frames] * args.num_samples, seed=args.seed,
                guidance=args.guidance, steps=args.steps, sampler=args.sampler)
    t1 = time.perf_counter()
    paths = batch.save(args.out, video=None if args.video == "none" else args.video, overwrite=args.overwrite)
    timings = {"load_s": round(load_s, 3), "generate_s": round(batch.timings["generate_s"], 3),
               "save_s": round(time.perf_counter() - t1, 3)}
    if args.json:
        info = {"paths": paths, "timings": timings, "model": str(gen.path), "device": str(gen.device),
                "precision": gen.precision, "frames": n_frames, "texts": batch.texts}
        if realign is not None:
            guide = realign.last_guide
            cfg = guide.config  # the scales this call used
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
