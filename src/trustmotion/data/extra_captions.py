"""Extra captions per corpus content: real people's wording to train on beside the phrase-bank captions.

The corpus' own captions are composed from phrase banks with a few hundred distinct words, so a generator
trained on them alone meets most real wording for the first time at generation. An extra-captions bank maps a
content label to captions written by people (``kit_caption_bank``: KIT-ML captions the rule of
``data.caption_rule`` labels with exactly one content); training draws a caption from it with some probability
instead of the sample's own (``train.dataset.MotionWindows``). The bank is a TSV file, ``content<TAB>caption``.
"""

from __future__ import annotations

import json
from collections.abc import Collection, Iterable
from pathlib import Path

from trustmotion.data.caption_rule import normalise, propose
from trustmotion.errors import TrustmotionError

HEADER = "# extra captions: content<TAB>caption, one per line"


def kit_caption_bank(kit: str | Path, splits: Iterable[str] = ("train",), exclude: Collection[str] = ()
                     ) -> dict[str, list[str]]:  # fmt: skip
    """KIT-ML captions of the motions of ``splits`` that the rule gives one corpus content, by content.

    Mirrored copies are left out (their texts were rewritten by a program, and mirroring is the corpus'
    business). ``exclude``: seg_ids or captions (compared lower-cased, without the final full stop) never to
    include, such as a benchmark's prompts. A sprint counts as ``dash``. Each text appears once.
    """
    kit = Path(kit)
    path = kit / "annotations.json"
    try:
        ann = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise TrustmotionError(f"cannot read KIT-ML annotations {path}: {exc}") from exc
    keys: set[str] = set()
    for split in splits:
        split_file = kit / "splits" / f"{split}.txt"
        if not split_file.is_file():
            raise TrustmotionError(f"no KIT-ML split file {split_file}")
        keys |= set(split_file.read_text().split())
    # an excluded seg_id leaves its text out wherever else it occurs (KIT-ML repeats short captions)
    skip = {normalise(e) for e in exclude} | {normalise(a["text"]) for v in ann.values()
                                              for a in v["annotations"] if a["seg_id"] in exclude}
    bank: dict[str, list[str]] = {}
    seen: set[str] = set()
    for key in sorted(keys):
        if key.startswith("M") or key not in ann:
            continue
        for a in ann[key]["annotations"]:
            text = " ".join(a["text"].split())
            norm = normalise(text)
            if norm in skip or norm in seen:
                continue
            kind, contents = propose(text)
            if kind != "in" or not (len(contents) == 1 or contents == ("dash", "run")):
                continue
            seen.add(norm)
            bank.setdefault(contents[0], []).append(text)
    return bank


def write_extra_captions(path: str | Path, bank: dict[str, list[str]]) -> Path:
    path = Path(path)
    lines = [HEADER] + [f"{c}\t{t}" for c in sorted(bank) for t in bank[c]]
    path.write_text("\n".join(lines) + "\n")
    return path


def read_extra_captions(path: str | Path) -> dict[str, list[str]]:
    """``content -> captions`` from a bank file; a malformed line is an error naming it."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise TrustmotionError(f"cannot read extra captions {path}: {exc.strerror or exc}") from exc
    bank: dict[str, list[str]] = {}
    for no, line in enumerate(text.splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        content, sep, caption = line.partition("\t")
        if not sep or not content.strip() or not caption.strip() or "\t" in caption:
            raise TrustmotionError(f"{path}:{no}: expected 'content<TAB>caption', got {line[:80]!r}")
        bank.setdefault(content.strip(), []).append(caption.strip())
    if not bank:
        raise TrustmotionError(f"{path} holds no captions")
    return bank
