"""Build a HumanML3D-layout corpus from labelled clips: windows, mirrored copies, captions, splits, statistics.

Windowing rule (20 fps): a clip of L joint frames gives features of L-1 frames. Clips shorter than
2 s (41 joint frames, so 40 feature frames) are dropped, as HumanML3D drops samples under 40 frames.
A clip whose features fit in 196 frames is one sample. A longer clip is cut into
n = ceil((L-1) / 196) consecutive windows of equal length (L // n joint frames), so every window lasts
between 4.9 and 9.8 s and no frame is used twice.

Captions: a clip's own captions (``Clip.captions``, e.g. from a BVH folder's captions file) as given; otherwise
``CAPTIONS_PER_SAMPLE`` composed from the phrase banks. Every window of a clip gets the clip's captions.

Mirrored copies (id prefix ``M``) negate X and swap left/right joints; their captions swap left/right
words and their content label swaps too (``wave-left-hand`` -> ``wave-right-hand``).

Splits are at clip level (all windows of a clip, and its mirror, stay in one split; clips sharing a
``Clip.unit``, the sub-clips of one file, too), stratified by
(content, style) over all sources, seeded and stable: within each group clips are sorted by key and
shuffled with a generator seeded from the group name (a source's own ``_mirror`` take counts
with its original); a group of n >= 3 clips gives
max(1, round(0.1 n)) clips to test and to val and the rest to train; 2 clips go to train and test,
1 clip to train.
"""

from __future__ import annotations

import hashlib
import json
import math
import time
from collections import Counter, defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from trustmotion.data.bandai import Clip
from trustmotion.data.captions import compose_captions, pos_tokens, swap_left_right
from trustmotion.data.humanml3d import SPLITS, Caption, write_captions, write_ids
from trustmotion.errors import OutputExistsError, TrustmotionError

FPS = 20
MIN_FEATURE_FRAMES = 40
MAX_FEATURE_FRAMES = 196
CAPTIONS_PER_SAMPLE = 6


@dataclass
class SampleLabel:
    content: str
    style: str
    source: str
    clip: str
    file: str
    frame_start: int  # in 20 fps joint frames of the source clip
    frame_end: int
    mirrored: bool
    unsafe: bool
    split: str


def windows(n_frames: int) -> list[tuple[int, int]]:
    """[start, end) joint-frame windows for a clip of ``n_frames`` frames at 20 fps (see module doc)."""
    n_feat = n_frames - 1
    if n_feat < MIN_FEATURE_FRAMES:
        return []
    if n_feat <= MAX_FEATURE_FRAMES:
        return [(0, n_frames)]
    n = math.ceil(n_feat / MAX_FEATURE_FRAMES)
    size = n_frames // n
    return [(i * size, (i + 1) * size) for i in range(n)]


def mirror_content(content: str) -> str:
    return swap_left_right(content.replace("-", " ")).replace(" ", "-")


def _stable_seed(*parts: object) -> int:
    digest = hashlib.sha256("/".join(map(str, parts)).encode()).digest()
    return int.from_bytes(digest[:8], "little")


def assign_splits(clips: Sequence[tuple[str, str, str]], seed: int = 0) -> dict[str, str]:
    """{clip key: split} for (key, content, style) triples, by the module's stratified rule."""
    # a source's own mirrored take ("..._mirror", DeepMimic) shares its original's split unit
    groups: dict[tuple[str, str], set[str]] = defaultdict(set)
    for key, content, style in clips:
        groups[(content, style)].add(split_unit(key))
    units: dict[str, str] = {}
    for (content, style), unit_set in sorted(groups.items()):
        keys = sorted(unit_set)
        rng = np.random.default_rng(_stable_seed(seed, content, style))
        order = [keys[i] for i in rng.permutation(len(keys))]
        n = len(order)
        if n >= 3:
            n_test = n_val = max(1, round(0.1 * n))
        elif n == 2:
            n_test, n_val = 1, 0
        else:
            n_test = n_val = 0
        for i, key in enumerate(order):
            units[key] = "test" if i < n_test else "val" if i < n_test + n_val else "train"
    return {key: units[split_unit(key)] for key, _, _ in clips}


def split_unit(key: str) -> str:
    return key.removesuffix("_mirror")


def check_output_folder(out: str | Path, inputs: dict | None = None, overwrite: bool = False) -> bool:
    """Whether ``out`` already holds a complete corpus built from ``inputs`` (then there is nothing to do);
    False when ``out`` is empty or missing, or ``overwrite`` is given. Otherwise a non-empty ``out`` is an
    ``OutputExistsError``: nothing there is replaced unless asked."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputExistsError(out, "is a file, not a folder", replaceable=False)
    if overwrite or not out.exists() or not any(out.iterdir()):
        return False
    try:
        built = json.loads((out / "build.json").read_text())
    except (OSError, ValueError):
        built = None
    if inputs is not None and isinstance(built, dict) and built.get("inputs") == inputs:
        return True
    raise OutputExistsError(out, "is not empty (and holds no corpus built from the same inputs)")


def build_corpus(
    clips: Iterable[Clip],
    out: str | Path,
    seed: int = 0,
    mirror: bool = True,
    overwrite: bool = False,
    progress: bool = True,
    inputs: dict | None = None,
) -> dict:
    """Write the HumanML3D layout for ``clips`` into ``out``; returns a build summary. ``inputs`` (what the
    corpus was built from) goes into ``build.json``, so a rebuild from the same inputs can be skipped
    (``check_output_folder``)."""
    from trustmotion.motion.features import (
        evaluator_statistics,
        feature_statistics,
        features_to_joints,
        joints_to_features,
        mirror_joints,
    )

    out = Path(out)
    if out.exists() and any(out.iterdir()) and not overwrite:
        raise OutputExistsError(out, "is not empty")
    t0 = time.perf_counter()
    clips = list(clips)
    if not clips:
        raise TrustmotionError("no clips to build a corpus from")
    split_of = assign_splits([(c.unit or c.key, c.content, c.style) for c in clips], seed=seed)
    (out / "new_joint_vecs").mkdir(parents=True, exist_ok=True)
    (out / "new_joints").mkdir(exist_ok=True)
    (out / "texts").mkdir(exist_ok=True)

    labels: dict[str, dict] = {}
    captions: dict[str, list[str]] = {}
    ids_by_split: dict[str, list[str]] = {s: [] for s in SPLITS}
    train_features: list[np.ndarray] = []
    dropped: Counter[str] = Counter()
    iterator: Iterable[Clip] = clips
    if progress:
        from tqdm import tqdm

        iterator = tqdm(clips, desc="features", unit="clip")
    next_id = 0
    for clip in iterator:
        spans = windows(len(clip.joints))
        if not spans:
            dropped[clip.source] += 1
            continue
        split = split_of[clip.unit or clip.key]
        for w, (a, b) in enumerate(spans):
            sid = f"{next_id:06d}"
            next_id += 1
            base_caps = list(clip.captions) or compose_captions(
                clip.content,
                clip.style,
                seed=_stable_seed(seed, clip.key, w),
                n=CAPTIONS_PER_SAMPLE,
                actions=clip.phrases or None,
            )
            variants = [(sid, clip.joints[a:b], base_caps, clip.content, False)]
            if mirror:
                variants.append(
                    (
                        "M" + sid,
                        mirror_joints(clip.joints[a:b]),
                        [swap_left_right(c) for c in base_caps],
                        mirror_content(clip.content),
                        True,
                    )
                )
            for vid, joints, caps, content, mirrored in variants:
                feats = joints_to_features(joints).astype(np.float32)
                np.save(out / "new_joint_vecs" / f"{vid}.npy", feats)
                np.save(out / "new_joints" / f"{vid}.npy", features_to_joints(feats).astype(np.float32))
                captions[vid] = caps
                labels[vid] = asdict(
                    SampleLabel(
                        content=content,
                        style=clip.style,
                        source=clip.source,
                        clip=clip.key,
                        file=clip.meta.get("file", clip.key),
                        frame_start=a + clip.frame_offset,
                        frame_end=b + clip.frame_offset,
                        mirrored=mirrored,
                        unsafe=clip.unsafe,
                        split=split,
                    )
                )
                ids_by_split[split].append(vid)
                if split == "train":
                    train_features.append(feats)

    # POS tags once per distinct caption (there are far fewer distinct captions than lines)
    flat = [c for caps in captions.values() for c in caps]
    tokens = dict(zip(flat, pos_tokens(flat), strict=True))
    for vid, caps in captions.items():
        write_captions(out / "texts" / f"{vid}.txt", [Caption(c, tokens[c]) for c in caps])

    for split, ids in ids_by_split.items():
        write_ids(out / f"{split}.txt", sorted(ids))
    write_ids(out / "all.txt", sorted(labels))
    if not train_features:
        raise TrustmotionError("the train split is empty; cannot compute statistics")
    mean, std = feature_statistics(train_features)
    np.save(out / "Mean.npy", mean.astype(np.float32))
    np.save(out / "Std.npy", std.astype(np.float32))
    t2m_mean, t2m_std = evaluator_statistics(mean, std)
    np.save(out / "t2m_mean.npy", t2m_mean.astype(np.float32))
    np.save(out / "t2m_std.npy", t2m_std.astype(np.float32))
    (out / "labels.json").write_text(json.dumps(labels, indent=1, sort_keys=True))
    summary = {
        "samples": len(labels),
        "clips_used": len({lab["clip"] for lab in labels.values()}),
        "clips_dropped_too_short": dict(dropped),
        "splits": {s: len(v) for s, v in ids_by_split.items()},
        "build_seconds": round(time.perf_counter() - t0, 1),
        "seed": seed,
        "inputs": inputs,
    }
    (out / "build.json").write_text(json.dumps(summary, indent=2))
    return summary
