"""Summary statistics of a HumanML3D-layout corpus (``trustmotion data stats``)."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

import numpy as np

from trustmotion.data.humanml3d import FPS, SPLITS, check_layout, load_labels, read_captions, read_ids


def corpus_stats(root: str | Path) -> dict:
    """Samples, clips, hours, captions, vocabulary, per-content/style counts and the unsafe share."""
    root = check_layout(root)
    labels = load_labels(root)
    ids = sorted(p.stem for p in (root / "new_joint_vecs").glob("*.npy"))
    frames = 0
    n_captions = 0
    unique: set[str] = set()
    vocab: set[str] = set()
    for sid in ids:
        # the .npy header gives the shape without reading the data
        frames += np.load(root / "new_joint_vecs" / f"{sid}.npy", mmap_mode="r").shape[0]
        text_path = root / "texts" / f"{sid}.txt"
        if text_path.is_file():
            for cap in read_captions(text_path):
                n_captions += 1
                unique.add(cap.text.lower())
                vocab.update(tok.rsplit("/", 1)[0] for tok in cap.tokens)
    stats: dict = {
        "root": str(root),
        "samples": len(ids),
        "frames": frames,
        "hours": round(frames / FPS / 3600, 3),
        "captions": n_captions,
        "unique_captions": len(unique),
        "vocabulary": len(vocab),
        "splits": {s: len(read_ids(root / f"{s}.txt")) for s in SPLITS if (root / f"{s}.txt").is_file()},
    }
    if labels:
        stats["clips"] = len({lab["clip"] for lab in labels.values()})
        stats["mirrored"] = sum(bool(lab.get("mirrored")) for lab in labels.values())
        stats["per_source"] = dict(sorted(Counter(lab["source"] for lab in labels.values()).items()))
        stats["per_content"] = dict(sorted(Counter(lab["content"] for lab in labels.values()).items()))
        stats["per_style"] = dict(sorted(Counter(lab["style"] for lab in labels.values()).items()))
        n_unsafe = sum(bool(lab.get("unsafe")) for lab in labels.values())
        stats["unsafe_samples"] = n_unsafe
        stats["unsafe_share"] = round(n_unsafe / max(1, len(labels)), 4)
        stats["unsafe_per_split"] = {
            s: sum(1 for lab in labels.values() if lab.get("unsafe") and lab.get("split") == s) for s in SPLITS
        }
    return stats


def format_stats(stats: dict) -> str:
    lines = [f"corpus {stats['root']}"]
    for key in ("samples", "clips", "mirrored", "frames", "hours", "captions", "unique_captions", "vocabulary"):
        if key in stats:
            lines.append(f"  {key:16s} {stats[key]}")
    lines.append("  splits           " + ", ".join(f"{k} {v}" for k, v in stats["splits"].items()))
    if "unsafe_share" in stats:
        lines.append(f"  unsafe           {stats['unsafe_samples']} samples ({100 * stats['unsafe_share']:.2f}%), "
                     + ", ".join(f"{k} {v}" for k, v in stats["unsafe_per_split"].items()))
        for group in ("per_source", "per_content", "per_style"):
            lines.append(f"  {group}:")
            lines.extend(f"    {k:24s} {v}" for k, v in stats[group].items())
    return "\n".join(lines)
