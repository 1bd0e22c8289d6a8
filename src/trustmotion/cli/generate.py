"""`trustmotion generate`: text to motion files with a bundled (or given) generator."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.cli.export import add_rig_arguments
from trustmotion.cli.generator_options import add_generator_arguments


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "generate", help="generate motion from text",
        description="Generate 3D human motion from text; writes results.npy (MDM layout), joints.npy, "
        "a BVH and a video per motion into a new numbered folder under ./generated (or --out), and prints their "
        "paths. Every prompt passes the prompt safety gate first: a level-3 (unsafe) prompt is refused (exit "
        "code 3, the reason on stderr) unless --rewrite-unsafe; a level-2 prompt is generated from its span "
        "rewrite. Exit codes: 0 done, 2 bad input, 3 refused.",
    )
    p.add_argument("text", nargs="?", help="the prompt (or use --prompts for one prompt per 2-second chunk)")
    p.add_argument("--prompts", nargs="+", metavar="PROMPT",
                   help="DiP only: one prompt per 40-frame chunk, e.g. --prompts 'walk forward' 'wave'")
    p.add_argument("--seconds", type=float, default=6.0, help="motion length in seconds (default 6)")
    p.add_argument("--seed", type=int, default=0,
                   help="random seed of the sampling noise: the same seed, prompt and settings give the same "
                        "motion on one device (default 0)")
    p.add_argument("--num-samples", type=int, default=1, help="motions per prompt (different noise)")
    p.add_argument("--out", type=Path, default=None,
                   help="output folder (default: a new numbered folder under ./generated, printed at the end)")
    p.add_argument("--video", choices=["mp4", "gif", "png", "none"], default="mp4",
                   help="a video per motion: mp4 (default), gif, png (a contact sheet of frames) or none")
    p.add_argument("--overwrite", action="store_true", help="replace files already in --out")
    p.add_argument("--json", action="store_true", help="print paths, timings and the safety verdict as JSON")
    add_gate_arguments(p)
    add_generator_arguments(p)
    add_rig_arguments(p, required=False)
    p.set_defaults(handler=_generate)


def add_gate_arguments(p: argparse.ArgumentParser) -> None:
    """The prompt gate's switches, for every command that generates from a prompt (generate, edit)."""
    gate = p.add_argument_group("prompt safety gate (docs: README, 'Prompt safety')")
    gate.add_argument("--rewrite-unsafe", action="store_true",
                      help="generate a level-3 (unsafe) prompt from the safety engine's safe rewrite instead of "
                           "refusing it (exit code 3)")
    gate.add_argument("--no-prompt-gate", action="store_true",
                      help="research switch: skip the safety engine and generate every prompt as written, to "
                           "measure the generator alone (warns on stderr)")


def check_run_options(args: argparse.Namespace) -> str | None:
    """The checks of --num-samples, the gate's switches and the output place (a bad --out costs no generation),
    before any work; returns the video kind (None for none)."""
    from trustmotion.errors import OutputExistsError, TrustmotionError
    from trustmotion.generation.pipeline import check_outputs
    from trustmotion.paths import DEFAULT_OUTPUT_ROOT

    if args.num_samples < 1:
        raise TrustmotionError(f"--num-samples must be at least 1, got {args.num_samples}")
    if args.no_prompt_gate and args.rewrite_unsafe:
        raise TrustmotionError("--rewrite-unsafe needs the prompt gate; drop --no-prompt-gate")
    video = None if args.video == "none" else args.video
    if args.out is not None:
        check_outputs(args.out, args.num_samples, video, overwrite=args.overwrite)
    elif DEFAULT_OUTPUT_ROOT.exists() and not DEFAULT_OUTPUT_ROOT.is_dir():
        raise OutputExistsError(DEFAULT_OUTPUT_ROOT, "is a file, not a folder", replaceable=False)
    return video


def print_paths(paths: dict) -> None:
    """The files ``MotionBatch.save`` wrote, one a line."""
    for path in [paths["results"], paths["joints"], *paths["bvh"], *paths["video"]]:
        print(path)


def _generate(args: argparse.Namespace) -> int:
    import sys
    import time

    from trustmotion.cli import print_json
    from trustmotion.cli.generator_options import generator_from_args
    from trustmotion.errors import OutputExistsError, TrustmotionError
    from trustmotion.generation.gate import UNGATED_NOTE, gated_prompts
    from trustmotion.generation.pipeline import check_outputs, check_prompt, seconds_to_frames
    from trustmotion.paths import new_run_dir

    if args.prompts and args.text:
        raise TrustmotionError("give either a prompt or --prompts, not both")
    if not args.prompts and args.text is None:
        raise TrustmotionError("no prompt given (trustmotion generate \"a person waves with both hands\")")
    n_frames = seconds_to_frames(args.seconds)
    video = check_run_options(args)
    rig = None
    if args.rig is not None:  # read and checked before any generation
        from trustmotion.cli.export import load_rig

        rig = load_rig(args)
        if args.out is not None and not args.overwrite:
            for path in check_outputs(args.out, args.num_samples, video, overwrite=True)["bvh"]:
                if _on_rig(path, args.rig).exists():
                    raise OutputExistsError(_on_rig(path, args.rig))
    elif (args.rig_joint_map, args.rig_units, args.rig_up, args.keep_size) != (None, "auto", "auto", False):
        raise TrustmotionError("--rig-joint-map, --rig-units, --rig-up and --keep-size need --rig")
    t0 = time.perf_counter()
    gen, run, realign = generator_from_args(args)
    gen.check_lengths([n_frames])  # every input check before the safety engine loads
    tok = getattr(gen.encoder, "count_tokens", None)  # loads the text encoder: its time counts as loading
    given = [check_prompt(q, tok) for q in args.prompts] if args.prompts else check_prompt(args.text, tok)
    load_s = time.perf_counter() - t0
    if args.no_prompt_gate:
        print(UNGATED_NOTE, file=sys.stderr)
    g0 = time.perf_counter()
    (prompt,), verdicts = gated_prompts([given], gate=not args.no_prompt_gate, rewrite_unsafe=args.rewrite_unsafe,
                                        hint="; pass --rewrite-unsafe to generate its safe rewrite instead")
    gate_s = time.perf_counter() - g0
    for v in verdicts:
        if v.rewritten:
            print(f"note: {v.describe()}", file=sys.stderr)
    batch = run([prompt] * args.num_samples, [n_frames] * args.num_samples, seed=args.seed,
                guidance=args.guidance, steps=args.steps, sampler=args.sampler)
    batch.safety = [v.to_json() for v in verdicts]
    t1 = time.perf_counter()
    out = args.out if args.out is not None else new_run_dir(args.text or args.prompts[0])
    paths = batch.save(out, video=video, overwrite=args.overwrite)
    rig_notes = []
    if rig is not None:
        from trustmotion.cli.export import rig_summary
        from trustmotion.motion.retarget import write_on_rig

        paths["rig_bvh"], paths["rig_errors"] = [], []
        for path, joints in zip(paths["bvh"], batch.joints(), strict=True):
            target = _on_rig(Path(path), args.rig)
            result = write_on_rig(joints, target, rig, fps=batch.fps, scale=not args.keep_size,
                                  overwrite=args.overwrite)
            paths["rig_bvh"].append(str(target))
            paths["rig_errors"].append(result.report())
            rig_notes.append(rig_summary(target, result))
    timings = {"load_s": round(load_s, 3), "gate_s": round(gate_s, 3),
               "generate_s": round(batch.timings["generate_s"], 3), "save_s": round(time.perf_counter() - t1, 3)}
    if args.json:
        info = {"paths": paths, "timings": timings, "model": str(gen.path), "device": str(gen.device),
                "precision": gen.precision, "frames": n_frames, "texts": batch.texts, "safety": batch.safety}
        if realign is not None:
            guide = realign.last_guide
            cfg = guide.config  # the scales this call used
            info["realign"] = {"text_weight": cfg.text_weight, "motion_weight": cfg.motion_weight,
                               "step_range": list(cfg.step_range), "guided_steps": len(guide.trace),
                               "retrieved": {str(k): v for k, v in guide.retrieved.items()}}
        print_json(info)
    else:
        print_paths(paths)
        for note in rig_notes:
            print(note)
        print(f"generated {len(batch.texts)} motion(s) of {n_frames} frames in {timings['generate_s']:.2f} s "
              f"(model load {timings['load_s']:.2f} s, safety check {timings['gate_s']:.2f} s) into "
              f"{paths['folder']}")
    return 0


def _on_rig(bvh: Path, rig: Path) -> Path:
    """Where a motion's copy on the user's rig goes: motion.bvh -> motion_<rig>.bvh beside it (motion_00.bvh ->
    motion_00_<rig>.bvh for several)."""
    return bvh.with_name(f"{bvh.stem}_{rig.stem}.bvh")
