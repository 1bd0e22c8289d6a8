"""`trustmotion render`: a generated (or any saved) motion to a video or a PNG contact sheet."""

from __future__ import annotations

import argparse
from pathlib import Path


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


def _render(args: argparse.Namespace) -> int:
    from trustmotion.motion.render import render_to
    from trustmotion.motion.saved import load_motion

    motion, prompt, fps = load_motion(args.motion, args.sample)
    out = render_to(motion, args.out, title=args.title if args.title is not None else prompt,
                    fps=args.fps or fps or 20.0, overwrite=args.overwrite)
    print(out)
    return 0
