"""How the protocol and the evaluator's training read a sample: crop window, caption choice, tokens.

Crops follow the HumanML3D evaluation dataset: the length is floored to a multiple of 4 (at most 196), and
with probability 1/3 shortened by one more unit of 4 frames ("double" coin), then a random start is drawn.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from trustmotion.eval.glove import caption_tokens

UNIT_LENGTH = 4
MAX_FRAMES = 196
SHORTEN_PROB = 1.0 / 3.0


class SampleLike(Protocol):
    """What the evaluator needs of ``trustmotion.data.humanml3d.Sample``."""

    id: str
    features: np.ndarray  # (T, 263) un-normalised
    captions: list[str]  # plain captions or whole ``caption#tokens#start#end`` lines


def crop_window(n_frames: int, rng: np.random.Generator, unit: int = UNIT_LENGTH,
                max_frames: int = MAX_FRAMES, shorten_prob: float = SHORTEN_PROB) -> tuple[int, int]:  # fmt: skip
    """(start, length): length a multiple of ``unit``, ≤ max_frames, ≤ n_frames; start uniform."""
    units = min(n_frames, max_frames) // unit
    if units > 1 and rng.random() < shorten_prob:
        units -= 1
    length = max(units, 1) * unit
    length = min(length, n_frames)  # a clip shorter than one unit is used whole
    start = int(rng.integers(0, n_frames - length + 1))
    return start, length


def sample_tokens(sample: SampleLike, index: int) -> list[str]:
    """``word/POS`` tokens of caption ``index``: the corpus's own tokens when present, else spaCy's."""
    tokens = getattr(sample, "tokens", None)
    own = tokens[index] if tokens and index < len(tokens) else None
    return caption_tokens(sample.captions[index], own)


def caption_text(sample: SampleLike, index: int) -> str:
    """The plain caption (what a generator is prompted with), without ``#tokens#start#end``."""
    return sample.captions[index].split("#", 1)[0].strip()
