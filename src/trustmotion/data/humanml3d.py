"""The HumanML3D folder layout: reading it (for HumanML3D itself and for our own corpora) and writing it.

Layout::

    root/new_joint_vecs/<id>.npy   (T, 263) features
    root/new_joints/<id>.npy       (T+1, 22, 3) joints (optional for training)
    root/texts/<id>.txt            one caption a line: ``caption#word/POS ...#start#end``
    root/{train,val,test}.txt      ids, one a line
    root/Mean.npy, root/Std.npy    group-averaged statistics (263,)
    root/labels.json               our corpora only: per-id metadata

As in HumanML3D, a caption whose ``#start#end`` is a sub-range (not 0.0/0.0) becomes a sample of its own,
cut from the clip at 20 fps, and samples shorter than 40 or at least 200 frames are dropped.
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trustmotion.errors import TrustmotionError

FPS = 20
MIN_FRAMES = 40  # HumanML3D drops shorter samples
MAX_FRAMES_EXCLUSIVE = 200  # ... and samples of 200 frames or more
SPLITS = ("train", "val", "test")


@dataclass
class Caption:
    """One caption line: text, HumanML3D ``word/POS`` tokens and the time range (0, 0 = whole clip)."""

    text: str
    tokens: list[str] = field(default_factory=list)
    start: float = 0.0
    end: float = 0.0

    def to_line(self) -> str:
        return f"{self.text}#{' '.join(self.tokens)}#{self.start:.1f}#{self.end:.1f}"

    @property
    def whole_clip(self) -> bool:
        return self.start == 0.0 and self.end == 0.0


@dataclass
class Sample:
    """A (motion, captions) training/evaluation sample; ``features`` are un-normalised."""

    id: str
    features: np.ndarray  # (T, 263) float32
    captions: list[str]
    tokens: list[list[str]]
    clip_id: str  # the file id this sample was cut from (== id unless a sub-range)

    @property
    def length(self) -> int:
        return int(self.features.shape[0])


def parse_caption_line(line: str, source: str = "<text>", line_no: int = 0) -> Caption:
    """Parse ``caption#tokens#start#end``; a bare caption (no ``#``) is accepted as a whole-clip caption."""
    line = line.strip()
    parts = line.split("#")
    if len(parts) == 1:
        return Caption(text=parts[0])
    if len(parts) != 4:
        raise TrustmotionError(
            f"{source}:{line_no}: caption line must be 'caption#tokens#start#end', got {len(parts)} fields"
        )
    text, tokens, start, end = parts
    try:
        s, e = float(start or 0.0), float(end or 0.0)
    except ValueError as exc:
        raise TrustmotionError(f"{source}:{line_no}: start/end are not numbers: {start!r}, {end!r}") from exc
    if math.isnan(s) or math.isnan(e):
        s, e = 0.0, 0.0  # HumanML3D writes nan for 'whole clip' in a few files
    return Caption(text=text.strip(), tokens=tokens.split(), start=s, end=e)


def read_captions(path: Path) -> list[Caption]:
    try:
        with open(path, encoding="utf-8") as fh:
            lines = [(i + 1, ln) for i, ln in enumerate(fh) if ln.strip()]
    except UnicodeDecodeError as exc:
        raise TrustmotionError(f"{path}: not UTF-8 text (invalid byte at offset {exc.start})") from None
    return [parse_caption_line(ln, str(path), i) for i, ln in lines]


def write_captions(path: Path, captions: Iterable[Caption]) -> None:
    path.write_text("".join(c.to_line() + "\n" for c in captions), encoding="utf-8")


def read_ids(path: Path) -> list[str]:
    if not path.is_file():
        raise TrustmotionError(f"split file not found: {path}")
    return [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]


def write_ids(path: Path, ids: Sequence[str]) -> None:
    path.write_text("".join(f"{i}\n" for i in ids))


def check_layout(root: str | Path) -> Path:
    """The root as a Path, or one clear error saying which part of the layout is missing."""
    root = Path(root)
    if not root.is_dir():
        raise TrustmotionError(f"corpus folder not found: {root}")
    for part in ("new_joint_vecs", "texts"):
        if not (root / part).is_dir():
            raise TrustmotionError(f"{root} is not a HumanML3D-layout folder: missing {part}/")
    return root


def split_ids(root: str | Path, split: str) -> list[str]:
    root = check_layout(root)
    return read_ids(root / f"{split}.txt")


def load_statistics(root: str | Path, evaluator: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """``Mean.npy``/``Std.npy`` (or the evaluator variant ``t2m_mean.npy``/``t2m_std.npy``)."""
    root = Path(root)
    names = ("t2m_mean.npy", "t2m_std.npy") if evaluator else ("Mean.npy", "Std.npy")
    arrays = []
    for name in names:
        path = root / name
        if not path.is_file():
            raise TrustmotionError(f"statistics file not found: {path}")
        arr = np.load(path, allow_pickle=False).astype(np.float32)
        if arr.shape != (263,):
            raise TrustmotionError(f"{path}: expected shape (263,), got {arr.shape}")
        arrays.append(arr)
    return arrays[0], arrays[1]


def load_labels(root: str | Path) -> dict[str, dict]:
    """``labels.json`` of our corpora (empty for a plain HumanML3D folder)."""
    path = Path(root) / "labels.json"
    if not path.is_file():
        return {}
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as exc:
        raise TrustmotionError(f"{path}: not valid JSON ({exc.msg} at line {exc.lineno})") from exc


def load_samples(
    root: str | Path,
    ids: Sequence[str],
    min_frames: int = MIN_FRAMES,
    max_frames_exclusive: int = MAX_FRAMES_EXCLUSIVE,
    progress: bool = False,
    texts: str = "texts",
) -> list[Sample]:
    """Samples for the given clip ids, with HumanML3D's sub-range and length rules. ``texts``: the folder of the
    caption files (``data.perturbed.PERTURBED_TEXTS`` for a perturbed copy)."""
    root = check_layout(root)
    if not (root / texts).is_dir():
        raise TrustmotionError(f"{root} has no {texts}/ folder" + (" (make it with trustmotion data perturb)"
                                                                   if texts != "texts" else ""))
    per_caption = _variants_per_caption(root / texts)

    samples: list[Sample] = []
    iterator: Iterable[str] = ids
    if progress:
        from tqdm import tqdm

        iterator = tqdm(ids, desc=f"loading {root.name}", unit="clip")
    for clip_id in iterator:
        vec_path = root / "new_joint_vecs" / f"{clip_id}.npy"
        if not vec_path.is_file() or not (root / "texts" / f"{clip_id}.txt").is_file():
            continue  # HumanML3D's split files name a few ids without data; its loader skips them too
        features = np.load(vec_path, allow_pickle=False).astype(np.float32)
        if features.ndim != 2 or features.shape[1] != 263:
            raise TrustmotionError(f"{vec_path}: expected (T, 263) features, got {features.shape}")
        if not np.isfinite(features).all():
            raise TrustmotionError(f"{vec_path}: contains NaN or inf")
        whole: list[Caption] = []
        parts: dict[int, list[Caption]] = {}
        captions = (read_captions(root / "texts" / f"{clip_id}.txt") if texts == "texts"
                    else _read_copy(root, texts, clip_id, per_caption))
        for n, cap in enumerate(captions):
            if cap.whole_clip:
                whole.append(cap)
            else:  # a perturbed copy's variants of one sub-range caption make one sample, with its id
                parts.setdefault(n // per_caption, []).append(cap)
        for n, caps in parts.items():
            part = features[int(caps[0].start * FPS) : int(caps[0].end * FPS)]
            if min_frames <= len(part) < max_frames_exclusive:
                samples.append(Sample(f"{clip_id}@{n}", part, [c.text for c in caps], [c.tokens for c in caps],
                                      clip_id=clip_id))
        if whole and min_frames <= len(features) < max_frames_exclusive:
            samples.append(
                Sample(
                    clip_id,
                    features,
                    [c.text for c in whole],
                    [c.tokens for c in whole],
                    clip_id=clip_id,
                )
            )
    return samples


PERTURBATION_MANIFEST = "perturbation.json"  # in a perturbed caption folder (data.perturbed)


def _read_copy(root: Path, texts: str, clip_id: str, per_caption: int) -> list[Caption]:
    """The clip's captions from a caption folder other than texts/ (a perturbed copy), checked to cover the clip
    with ``per_caption`` lines a caption of texts/."""
    path = root / texts / f"{clip_id}.txt"
    if not path.is_file():
        raise TrustmotionError(f"{path} is missing: the clip's split was not perturbed "
                               "(trustmotion data perturb --splits ...)")
    captions = read_captions(path)
    want = per_caption * len(read_captions(root / "texts" / f"{clip_id}.txt"))
    if len(captions) != want:
        raise TrustmotionError(f"{path} does not match texts/{clip_id}.txt ({want} lines expected: "
                               "captions changed since trustmotion data perturb?)")
    return captions


def _variants_per_caption(folder: Path) -> int:
    """Lines per original caption in a caption folder: a perturbed copy's variants (its perturbation.json), else 1."""
    manifest = folder / PERTURBATION_MANIFEST
    if not manifest.is_file():
        return 1
    try:
        return max(1, int(json.loads(manifest.read_text())["variants"]))
    except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
        raise TrustmotionError(f"{manifest}: not a perturbation manifest ({exc})") from exc


def load_split(root: str | Path, split: str, **kwargs) -> list[Sample]:
    """All samples of a split (``train``, ``val``, ``test`` or any ``<name>.txt`` id list in the root)."""
    return load_samples(root, split_ids(root, split), **kwargs)
