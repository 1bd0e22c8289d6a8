"""`trustmotion render`: a generated (or any saved) motion to a video or a PNG contact sheet."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.errors import TrustmotionError


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "render", help="render a saved motion (results.npy, joints .npy or a BVH) to MP4, GIF or PNG",
        description="Render one motion of a results.npy (MDM layout), a joints .npy ((T, 22, 3) or (N, T, 22, 3)), "
        "a features .npy ((T, 263)) or a BVH written by trustmotion to .mp4, .gif or a .png contact sheet.",
    )
    p.add_argument("motion", type=Path, help="results.npy, joints.npy, a features .npy or a .bvh")
    p.add_argument("--out", type=Path, required=True, help="output .mp4, .gif or .png (a contact sheet of frames)")
    p.add_argument("--sample", type=int, default=0, help="which motion of a file holding several (default 0)")
    p.add_argument("--title", help="title drawn above the motion (default: its prompt, where the file has one)")
    p.add_argument("--fps", type=float, default=None, help="frame rate (default: the file's, else 20)")
    p.add_argument("--overwrite", action="store_true", help="replace --out if it exists")
    p.set_defaults(handler=_render)


def load_motion(path: Path, sample: int = 0) -> tuple[object, str | None, float | None]:
    """(joints or features, prompt or None, fps or None) of motion ``sample`` in a saved file."""
    import numpy as np

    if not path.is_file():
        raise TrustmotionError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        from trustmotion.motion.bvh import read_bvh
        from trustmotion.motion.skeleton import JOINT_NAMES

        motion = read_bvh(path)
        missing = [n for n in JOINT_NAMES if n not in motion.joint_names]
        if missing:
            raise TrustmotionError(f"{path}: not a trustmotion BVH (no joint {missing[0]!r} of the project's "
                                   "22-joint skeleton); other rigs cannot be rendered yet")
        order = [motion.joint_names.index(n) for n in JOINT_NAMES]
        scale = 0.01 if np.abs(motion.offsets).max() > 5 else 1.0  # written in cm or in m
        return motion.positions[:, order] * scale, None, motion.fps
    if suffix != ".npy":
        raise TrustmotionError(f"{path}: expected a .npy or .bvh file")
    if path.name == "results.npy" or _is_pickled(path):
        from trustmotion.motion.results import load_results, results_joints

        res = load_results(path)
        motions = results_joints(res)
        _check_sample(sample, len(motions), path)
        fps = (res.get("metadata") or {}).get("fps") if isinstance(res.get("metadata"), dict) else None
        return motions[sample], res["text"][sample], fps
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise TrustmotionError(f"{path}: not a readable numeric .npy ({exc})") from None
    if arr.ndim == 4:
        _check_sample(sample, arr.shape[0], path)
        arr = arr[sample]
        moving = np.abs(arr).sum(axis=(1, 2)) > 0  # joints.npy pads shorter motions with zero frames
        arr = arr[: int(np.nonzero(moving)[0].max()) + 1] if moving.any() else arr
    elif sample != 0:
        raise TrustmotionError(f"{path}: holds one motion; --sample {sample} does not exist")
    return arr, None, None


def _is_pickled(path: Path) -> bool:
    import numpy as np

    with open(path, "rb") as fh:
        try:
            version = np.lib.format.read_magic(fh)
            header = (np.lib.format.read_array_header_1_0 if version == (1, 0)
                      else np.lib.format.read_array_header_2_0)(fh)
        except ValueError as exc:
            raise TrustmotionError(f"{path}: not a readable .npy file ({exc})") from None
    return header[2] == np.dtype(object)


def _check_sample(sample: int, n: int, path: Path) -> None:
    if not 0 <= sample < n:
        raise TrustmotionError(f"{path}: --sample {sample} is out of range (the file holds {n} motions)")


def _render(args: argparse.Namespace) -> int:
    from trustmotion.motion.render import render_to

    motion, prompt, fps = load_motion(args.motion, args.sample)
    out = render_to(motion, args.out, title=args.title if args.title is not None else prompt,
                    fps=args.fps or fps or 20.0, overwrite=args.overwrite)
    print(out)
    return 0
