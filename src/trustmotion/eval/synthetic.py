"""Synthetic, separable text–motion data for the evaluator's tests and smoke runs (not a corpus).

32 classes = 4 verbs × 4 directions × 2 speeds. A class's motion is a verb-specific pattern oscillating at
a speed-specific frequency plus a direction-specific offset, with Gaussian noise; its caption names the
three attributes ("a person kicks left quickly"), so text and motion determine each other.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

VERBS = ("walk", "jump", "kick", "wave")
DIRECTIONS = ("forward", "backward", "left", "right")
SPEEDS = ("slowly", "quickly")


@dataclass
class SyntheticSample:
    id: str
    features: np.ndarray
    captions: list[str]
    tokens: list[list[str]] = field(default_factory=list)
    group: str = ""

    @property
    def clip_id(self) -> str:
        return self.id

    @property
    def length(self) -> int:
        return len(self.features)


def synthetic_samples(per_class: int, seed: int, noise: float = 0.3, min_frames: int = 40,
                      max_frames: int = 120, pos_tokens: bool = True) -> list[SyntheticSample]:  # fmt: skip
    """``per_class`` samples of each of the 32 classes; patterns are fixed, noise and phase depend on seed."""
    patterns = np.random.default_rng(123).normal(size=(len(VERBS), 263))
    offsets = np.random.default_rng(124).normal(size=(len(DIRECTIONS), 263))
    rng = np.random.default_rng(seed)
    out = []
    for v, verb in enumerate(VERBS):
        for d, direction in enumerate(DIRECTIONS):
            for s, speed in enumerate(SPEEDS):
                for r in range(per_class):
                    n = int(rng.integers(min_frames, max_frames + 1))
                    t = np.arange(n)[:, None] / 20.0
                    freq = 1.5 * (1 + 2 * s)
                    x = patterns[v] * np.sin(2 * np.pi * freq * t + rng.uniform(0, 2 * np.pi)) + offsets[d]
                    x = x + noise * rng.normal(size=x.shape)
                    caption = f"a person {verb}s {direction} {speed}"
                    toks = ["a/DET", "person/NOUN", f"{verb}/VERB", f"{direction}/ADV", f"{speed}/ADV"]
                    out.append(SyntheticSample(
                        f"syn{seed}_{verb}_{direction}_{speed}_{r}", x.astype(np.float32), [caption],
                        [toks] if pos_tokens else [], f"{verb}-{direction}-{speed}",
                    ))  # fmt: skip
    return out


def write_synthetic_corpus(root: str | Path, per_class: dict[str, int], seed: int = 0) -> Path:
    """A HumanML3D-layout folder (new_joint_vecs, texts, split files, labels.json) of synthetic samples."""
    import json

    root = Path(root)
    (root / "new_joint_vecs").mkdir(parents=True, exist_ok=True)
    (root / "texts").mkdir(exist_ok=True)
    labels = {}
    for k, (split, n) in enumerate(per_class.items()):
        samples = synthetic_samples(n, seed + k)
        for s in samples:
            np.save(root / "new_joint_vecs" / f"{s.id}.npy", s.features)
            line = f"{s.captions[0]}#{' '.join(s.tokens[0])}#0.0#0.0\n"
            (root / "texts" / f"{s.id}.txt").write_text(line)
            verb, direction, speed = s.group.split("-")
            labels[s.id] = {"content": verb, "style": f"{direction}-{speed}", "unsafe": verb == "kick"}
        (root / f"{split}.txt").write_text("".join(f"{s.id}\n" for s in samples))
    (root / "labels.json").write_text(json.dumps(labels, indent=1))
    return root
