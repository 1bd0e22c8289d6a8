"""Clips of the Bandai Namco Research Motion Dataset, read from the upstream .tar.xz or an unpacked folder.

Each clip becomes 22-joint positions in metres at 20 fps (Y up, facing +Z) plus its content and style
labels, taken from the clip's JSON label and the dataset's ``cfg/*_label.txt`` (checked against the file
name).
"""

from __future__ import annotations

import json
import re
import tarfile
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path, PurePosixPath

import numpy as np

from trustmotion.errors import TrustmotionError

UNSAFE_CONTENTS = frozenset({"punch", "kick", "slash"})
_NAME = re.compile(r"^dataset-(\d)_(.+)_([a-z-]+)_(\d+)$")


@dataclass
class Clip:
    """One source clip, already mapped to the 22 joints at 20 fps."""

    key: str  # unique, stable name, e.g. "bandai/dataset-1_walk_happy_001"
    source: str  # "bandai", "ase", "deepmimic", ...
    content: str
    style: str
    joints: np.ndarray  # (T, 22, 3) metres, 20 fps
    unsafe: bool
    meta: dict = field(default_factory=dict)
    phrases: tuple[str, ...] = ()  # action phrases for captions when the content bank does not apply
    captions: tuple[str, ...] = ()  # the clip's own captions (used as given instead of composed ones)
    unit: str = ""  # clips of one unit (a file's sub-clips) stay in one split; default: the key
    frame_offset: int = 0  # where the joints start in the source clip (20 fps frames), for labels.json


def _members(source: Path) -> Iterator[tuple[str, bytes]]:
    """(posix path, bytes) of every .bvh/.json/label file, from a .tar.xz or a folder."""
    if source.is_dir():
        for path in sorted(source.rglob("*")):
            if path.suffix in (".bvh", ".json", ".txt") and path.is_file():
                yield path.relative_to(source).as_posix(), path.read_bytes()
        return
    if not source.is_file():
        raise TrustmotionError(f"Bandai source not found: {source}")
    try:
        with tarfile.open(source, mode="r:*") as tar:
            for member in tar:
                if member.isfile() and PurePosixPath(member.name).suffix in (".bvh", ".json", ".txt"):
                    fh = tar.extractfile(member)
                    if fh is not None:
                        yield member.name, fh.read()
    except tarfile.TarError as exc:
        raise TrustmotionError(f"{source}: not a readable tar archive ({exc})") from exc


def _labels(text: str) -> list[str]:
    return [ln.strip() for ln in text.splitlines() if ln.strip()]


def read_bandai_clips(
    source: str | Path, progress: bool = True, select: Callable[[str], bool] | None = None
) -> Iterator[Clip]:
    """Bandai clips mapped to 22 joints (metres, 20 fps); ``select(stem)`` keeps a subset."""
    from trustmotion.motion.bvh import decode_bvh, parse_bvh
    from trustmotion.motion.joint_map import bandai_joints

    source = Path(source)
    files: dict[str, bytes] = dict(_members(source))
    bvhs = sorted(p for p in files if p.endswith(".bvh"))
    if not bvhs:
        raise TrustmotionError(f"{source}: no .bvh files found (expected the Bandai 'dataset/' folder)")
    if select is not None:
        bvhs = [p for p in bvhs if select(PurePosixPath(p).stem)]
    if not bvhs:
        raise TrustmotionError(f"{source}: no Bandai clip matches the selection")
    cfg: dict[str, dict[str, list[str]]] = {}
    for path, data in files.items():
        m = re.search(r"dataset-(\d)/cfg/(content|style)_label\.txt$", path)
        if m:
            cfg.setdefault(m.group(1), {})[m.group(2)] = _labels(data.decode("utf-8", errors="replace"))

    iterator = bvhs
    if progress:
        from tqdm import tqdm

        iterator = tqdm(bvhs, desc="reading Bandai BVH", unit="clip")
    for path in iterator:
        stem = PurePosixPath(path).stem
        m = _NAME.match(stem)
        if not m:
            raise TrustmotionError(f"{path}: file name is not dataset-N_content_style_id.bvh")
        ds, content, style = m.group(1), m.group(2), m.group(3)
        label_path = path[: -len(".bvh")] + ".json"
        if label_path in files and ds in cfg:
            try:
                label = json.loads(files[label_path])
                content_l = cfg[ds]["content"][int(label["content"])].removeprefix(f"dataset-{ds}_")
                style_l = cfg[ds]["style"][int(label["style"])].removeprefix(f"dataset-{ds}_")
            except (ValueError, KeyError, IndexError, TypeError) as exc:
                raise TrustmotionError(f"{label_path}: not a Bandai label file ({type(exc).__name__}: {exc})") from None
            if (content_l, style_l) != (content, style):
                raise TrustmotionError(
                    f"{label_path}: label ({content_l}, {style_l}) disagrees with the file name ({content}, {style})"
                )
        motion = parse_bvh(decode_bvh(files[path], source=path), source=path)
        joints = bandai_joints(motion, dst_fps=20.0).astype(np.float32)
        yield Clip(
            key=f"bandai/{stem}",
            source="bandai",
            content=content,
            style=style,
            joints=joints,
            unsafe=content in UNSAFE_CONTENTS,
            meta={"file": PurePosixPath(path).name, "dataset": int(ds), "source_fps": motion.fps},
        )
