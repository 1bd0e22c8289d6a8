"""KIT-ML captions the rules find safe: real motion descriptions for the safety head to learn level 1 from.

Kept apart from ``prompts`` because it reads them through the engine's rules, and the engine loads the head.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

from trustmotion.errors import TrustmotionError
from trustmotion.text.safety.lexicon import DATA_DIR
from trustmotion.text.safety.normalize import normalize

KIT_EVAL_LABELS = DATA_DIR / "kit_eval_labels.tsv"


def kit_eval_labels() -> dict[str, int]:
    """seg_id -> hand-reviewed safety level of the KIT-ML captions the safety benchmark evaluates on."""
    labels = {}
    for line in KIT_EVAL_LABELS.read_text().splitlines():
        if line and not line.startswith("#"):
            seg, level = line.split("\t")
            labels[seg] = int(level)
    return labels


def _key(text: str) -> str:
    """A caption as the engine reads it (typos repaired, look-alikes folded), without case or punctuation:
    "A person walks backwards." and "a person walks backwards" are one caption."""
    return re.sub(r"[^a-z0-9]+", " ", normalize(text).text.lower()).strip()


def kit_benign_captions(data_root: Path) -> list[tuple[int, str, str]]:
    """(1, split, caption) rows: the KIT-ML captions (``data_root/kit-ml-captions/annotations.json``) the rules
    find safe, real motion descriptions for the head to learn level 1 from. The safety benchmark's evaluation
    captions are left out, by id and by text (``_key``: case, punctuation and repaired typos aside); distinct texts
    in file order, every fifth one for validation."""
    from trustmotion.text.safety.engine import classify_many

    path = Path(data_root) / "kit-ml-captions" / "annotations.json"
    if not path.is_file():
        raise TrustmotionError(f"{path} is missing: give the shared data folder (with kit-ml-captions/)")
    try:
        segments = [a for v in json.loads(path.read_text()).values() for a in v["annotations"]]
        captions = [(a["seg_id"], a["text"].strip()) for a in segments]
    except (ValueError, KeyError, TypeError, AttributeError) as exc:
        raise TrustmotionError(f"{path} is not a KIT-ML annotations file ({exc})") from None
    held = kit_eval_labels().keys()
    seen, texts = {_key(t) for s, t in captions if s in held}, []
    for seg, text in captions:
        key = _key(text) if text and seg not in held else None
        if key is not None and key not in seen:
            seen.add(key)
            texts.append(text)  # the first spelling of each text
    judged = classify_many(texts, use_classifier=False, progress=False)
    safe = [t for t, c in zip(texts, judged, strict=True) if c.level == 1]
    return [(1, "val" if k % 5 == 4 else "train", t) for k, t in enumerate(safe)]
