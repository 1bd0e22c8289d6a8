"""`trustmotion edit MODE`: in-betweening, completion, body-part editing and root-path control
(trustmotion.methods.edit) with a bundled (or given) generator; writes the same files as `generate`."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.cli import add_group
from trustmotion.cli.generate import add_gate_arguments
from trustmotion.cli.generator_options import add_generator_arguments

MOTION_HELP = ("a BVH this project wrote, MDM's results.npy (--sample picks the motion), a joints (T, 22, 3) or "
               "features (T, 263) .npy, e.g. a corpus' new_joint_vecs/ID.npy")


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "edit", help="edit motions: in-betweening, completion, body parts, root path")
    modes = {
        "inbetween": "generate the frames between a start and an end motion",
        "complete": "continue a motion for --seconds (or generate what led up to it, --before)",
        "body": "keep some joints of a motion (default the lower body) and regenerate the rest",
        "path": "the pelvis follows a path on the floor for --seconds",
    }
    for mode, text in modes.items():
        p = sub.add_parser(mode, help=text, description=text.capitalize() + " under a prompt. Writes results.npy, "
                           "joints.npy, a BVH and a video per motion, as `trustmotion generate` does; the kept parts "
                           "are reproduced exactly in the motion's features (the constraint error is printed). "
                           "Exit codes: 0 done, 2 bad input, 3 refused.")
        p.add_argument("text", help="the prompt for what is generated")
        if mode == "path":
            p.add_argument("--path", required=True, metavar="POINTS",
                           help="floor points x,z in metres, 'x,z x,z ...' (as an SVG polyline's points) or a "
                                ".json/.txt file holding them; the motion starts at the first point facing along "
                                "the path, and the files put it there")
        else:
            p.add_argument("--motion", type=Path, required=True, metavar="FILE",
                           help=("the start motion: " if mode == "inbetween" else "the motion: ") + MOTION_HELP)
            p.add_argument("--sample", type=int, default=0, help="which motion of a results.npy (default 0)")
        if mode == "inbetween":
            p.add_argument("--end", type=Path, required=True, metavar="FILE", help="the end motion (same kinds)")
        if mode == "body":
            p.add_argument("--keep", default="lower",
                           help="joints to keep: lower (default), upper, left_arm, right_arm, arms, legs, or joint "
                                "names/indices, comma-separated")
        if mode == "complete":
            p.add_argument("--before", action="store_true", help="generate what leads up to the motion instead")
        if mode != "body":
            p.add_argument("--seconds", type=float, required=True,
                           help={"inbetween": "seconds to generate between the two motions",
                                 "complete": "seconds to generate", "path": "motion length in seconds"}[mode])
        p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
        p.add_argument("--smooth", type=int, default=None, metavar="FRAMES",
                       help="frames over which the generated motion is eased into what is kept, least jerk "
                            "first (default: the library's, chosen on val; 0: the generator's output as it is)")
        p.add_argument("--num-samples", type=int, default=1, help="motions to generate (different noise)")
        p.add_argument("--out", type=Path, default=None,
                       help="output folder (default: a new numbered folder under ./generated)")
        p.add_argument("--video", choices=["mp4", "gif", "png", "none"], default="mp4", help="a video per motion")
        p.add_argument("--overwrite", action="store_true", help="replace files already in --out")
        p.add_argument("--json", action="store_true", help="print paths, timings, constraint errors as JSON")
        add_gate_arguments(p)
        add_generator_arguments(p)
        p.set_defaults(handler=_edit, mode=mode)


def _edit(args: argparse.Namespace) -> int:
    import time

    from trustmotion.cli import print_json
    from trustmotion.cli.generate import check_run_options, print_paths
    from trustmotion.cli.generator_options import generator_from_args
    from trustmotion.methods.edit import SEAM_SMOOTH_FRAMES, edit_with
    from trustmotion.paths import new_run_dir

    video = check_run_options(args)
    t0 = time.perf_counter()
    gen, _, realign = generator_from_args(args)
    batch = edit_with(gen, args.mode, args.text, motion=getattr(args, "motion", None), end=getattr(args, "end", None),
                      seconds=getattr(args, "seconds", None), keep=getattr(args, "keep", "lower"),
                      path=getattr(args, "path", None), before=getattr(args, "before", False),
                      sample=getattr(args, "sample", 0), seed=args.seed, num_samples=args.num_samples,
                      guidance=args.guidance, steps=args.steps, sampler=args.sampler, realign=realign,
                      smooth=SEAM_SMOOTH_FRAMES if args.smooth is None else args.smooth,
                      prompt_gate=not args.no_prompt_gate, rewrite_unsafe=args.rewrite_unsafe,
                      refusal_hint="; pass --rewrite-unsafe to generate its safe rewrite instead")
    total_s = time.perf_counter() - t0
    out = args.out if args.out is not None else new_run_dir(args.text)
    paths = batch.save(out, video=video, overwrite=args.overwrite)
    errors = batch.edit["errors"]
    if args.json:
        print_json({"paths": paths, "mode": args.mode, "frames": batch.lengths[0], "texts": batch.texts,
                    "errors": errors, "path": batch.edit.get("path"), "safety": batch.safety, "model": str(gen.path),
                    "timings": {"load_and_generate_s": round(total_s, 3),
                                "generate_s": round(batch.timings["generate_s"], 3)}})
        return 0
    print_paths(paths)
    worst = {k: max((e[k] for e in errors if e[k] is not None), default=None) for k in ("joints_cm", "root_cm")}
    kept = ", ".join(f"{name} {v:.3f} cm" for name, v in (("kept joints", worst["joints_cm"]),
                                                          ("root path", worst["root_cm"])) if v is not None)
    print(f"edited ({args.mode}) {len(batch.texts)} motion(s) of {batch.lengths[0]} frames in "
          f"{batch.timings['generate_s']:.2f} s into {paths['folder']}; largest constraint error: {kept}")
    return 0
