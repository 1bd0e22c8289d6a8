"""`trustmotion export --rig FILE.bvh MOTION`: a saved motion written onto the user's own skeleton."""

from __future__ import annotations

import argparse
from pathlib import Path


def add_rig_arguments(p: argparse.ArgumentParser, required: bool) -> None:
    """The rig options shared by `export` and `generate`."""
    g = p.add_argument_group("your rig (docs/corpus.md, 'Motion on your own rig')")
    g.add_argument("--rig", type=Path, required=required,
                   help="a BVH file of your skeleton (a T-pose or any clip): the motion is written onto its joint "
                   "names, bone lengths, rest pose, units, up axis and channel order")
    g.add_argument("--rig-joint-map", type=Path, help="a YAML joint map for the rig (default: detect it by names)")
    g.add_argument("--rig-units", default="auto", help="the rig's length unit: auto (default), m, cm, mm, inch, cmu")
    g.add_argument("--rig-up", default="auto", choices=("auto", "y", "z"), help="the rig's up axis (default auto)")
    g.add_argument("--keep-size", action="store_true",
                   help="keep the motion's size in metres instead of scaling it to the rig's leg length")


def load_rig(args: argparse.Namespace):
    """The rig the options name (read before any work, so a bad rig costs nothing)."""
    from trustmotion.errors import TrustmotionError
    from trustmotion.motion.retarget import read_rig

    if not args.rig.is_file():
        raise TrustmotionError(f"--rig {args.rig}: no such file")
    if args.rig_joint_map is not None and not args.rig_joint_map.is_file():
        raise TrustmotionError(f"--rig-joint-map {args.rig_joint_map}: no such file")
    return read_rig(args.rig, args.rig_joint_map, units=args.rig_units, up=args.rig_up)


def default_rig_name(motion: Path, n_motions: int, sample: int, rig: Path) -> str:
    """Where a motion's copy on the rig goes by default, as ``generate`` names its files: ``<motion>_<rig>.bvh``
    for a file of one motion, ``<motion>_<NN>_<rig>.bvh`` (the sample) for a file of several."""
    stem = motion.stem if n_motions == 1 else f"{motion.stem}_{sample:02d}"
    return f"{stem}_{rig.stem}.bvh"


def rig_summary(path: Path, result) -> str:
    """One line on a motion written onto the rig: how well its bones and joints follow the motion's, and why they
    do not where they do not (joints whose rotation channels cannot follow, else differences of proportion)."""
    worst = max(result.errors_cm, key=lambda h: result.errors_cm[h]["max"])
    bone = max(result.bone_errors_deg, key=lambda h: result.bone_errors_deg[h]["max"])
    if result.limited:
        stiff = sorted(result.limited.items(), key=lambda item: -item[1])
        why = ("too few rotation channels to follow the motion at " + ", ".join(
            f"{name} (up to {deg:.1f} degrees off)" for name, deg in stiff))  # fmt: skip
    elif result.max_error_cm < 0.05:
        why = "as the motion's"
    else:
        why = "differences of proportion"
    return (f"{path}: on the rig, motion scaled x{result.scale:.3f}; bones within "
            f"{result.bone_errors_deg[bone]['max']:.1f} degrees of the motion's ({bone}), joints within "
            f"{result.max_error_cm:.2f} cm ({worst}): {why} (--json for every joint)")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "export", help="write a saved motion onto your own rig (a BVH skeleton)",
        description="Write one motion of a results.npy (MDM layout), a joints .npy, a features .npy or a BVH this "
        "project wrote onto your skeleton: its joint names, bone lengths, rest pose, units, up axis and channel "
        "order, rotations solved so its bones point as the motion's; prints how far each of the 22 joints is "
        "from the motion's (cm).",
    )
    p.add_argument("motion", type=Path, help="results.npy, joints .npy, features .npy or a trustmotion .bvh")
    p.add_argument("--sample", type=int, default=0, help="which motion of a file holding several (default 0)")
    p.add_argument("--out", type=Path, help="output .bvh (default: <motion>_<rig>.bvh beside the motion, "
                   "<motion>_<sample>_<rig>.bvh for a file of several motions)")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default: the file's, else 20)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.add_argument("--json", action="store_true", help="print the rig map and per-joint errors as JSON")
    add_rig_arguments(p, required=True)
    p.set_defaults(handler=_export)


def _export(args: argparse.Namespace) -> int:
    import numpy as np

    from trustmotion.cli import print_json
    from trustmotion.errors import OutputExistsError
    from trustmotion.motion.retarget import write_on_rig
    from trustmotion.motion.saved import load_motion, motion_count

    out = args.out or args.motion.with_name(default_rig_name(args.motion, motion_count(args.motion), args.sample,
                                                             args.rig))  # fmt: skip
    if out.exists() and not args.overwrite:
        raise OutputExistsError(out)
    rig = load_rig(args)
    motion, _, fps = load_motion(args.motion, args.sample)
    joints = np.asarray(motion, dtype=np.float64)
    if joints.ndim == 2 and joints.shape[1] == 263:
        from trustmotion.motion.features import features_to_joints

        joints = np.asarray(features_to_joints(joints))
    result = write_on_rig(joints, out, rig, fps=args.fps or fps or 20.0, scale=not args.keep_size,
                          overwrite=args.overwrite)
    if args.json:
        print_json({"path": str(out), **rig.report(), **result.report()})
    else:
        print(rig_summary(out, result))
    return 0
