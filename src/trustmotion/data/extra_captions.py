"""Extra captions per corpus content: real people's wording to train on beside the phrase-bank captions.

The corpus' own captions are composed from phrase banks with a few hundred distinct words, so a generator
trained on them alone meets most real wording for the first time at generation. An extra-captions bank maps a
content label to captions written by people (``kit_caption_bank``: KIT-ML captions the rule of
``data.caption_rule`` labels with exactly one content); training draws a caption from it with some probability
instead of the sample's own (``train.dataset.MotionWindows``). ``paraphrase_bank`` composes another kind from
``phrases/paraphrases.yaml``: each content's action put in the constructions the corpus captions never use
(progressives, verbless captions, light verb + noun, short sequences). The bank is a TSV file,
``content<TAB>caption``.
"""

from __future__ import annotations

import itertools
import json
import zlib
from collections.abc import Collection, Iterable
from pathlib import Path

import numpy as np

from trustmotion.data.caption_rule import normalise, propose
from trustmotion.data.captions import load_phrase_bank, swap_left_right
from trustmotion.errors import TrustmotionError

HEADER = "# extra captions: content<TAB>caption, one per line"


def kit_caption_bank(kit: str | Path, splits: Iterable[str] = ("train",), exclude: Collection[str] = (),
                     several: bool = False) -> dict[str, list[str]]:  # fmt: skip
    """KIT-ML captions of the motions of ``splits`` that the rule gives one corpus content, by content.

    Mirrored copies are left out (their texts were rewritten by a program, and mirroring is the corpus'
    business). ``exclude``: seg_ids or captions (compared lower-cased, without the final full stop) never to
    include, such as a benchmark's prompts. A sprint counts as ``dash`` (with ``several``, as ``run`` too). Each
    text appears once per content.
    ``several``: a caption the rule gives several contents goes to each of them ("a person turns around" to
    both turns and both walking turns, "someone waves" to every wave), since each one's motion shows it.
    """
    kit = Path(kit)
    ann = _kit_annotations(kit)
    keys: set[str] = set()
    for split in splits:
        split_file = kit / "splits" / f"{split}.txt"
        if not split_file.is_file():
            raise TrustmotionError(f"no KIT-ML split file {split_file}")
        keys |= set(split_file.read_text().split())
    skip = _excluded_texts(ann, exclude)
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
            if kind != "in" or not (several or len(contents) == 1 or contents == ("dash", "run")):
                continue
            seen.add(norm)
            for content in contents if several else contents[:1]:
                bank.setdefault(content, []).append(text)
    return bank


def _kit_annotations(kit: Path) -> dict:
    path = kit / "annotations.json"
    try:
        ann = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        raise TrustmotionError(f"cannot read KIT-ML annotations {path}: {exc}") from exc
    if not isinstance(ann, dict) or not all(
            isinstance(v, dict) and isinstance(v.get("annotations"), list)
            and all(isinstance(a, dict) and isinstance(a.get("text"), str) and "seg_id" in a for a in v["annotations"])
            for v in ann.values()):
        raise TrustmotionError(f"{path}: expected {{motion: {{'annotations': [{{'seg_id', 'text'}}, ...]}}}}")
    return ann


def _excluded_texts(ann: dict, exclude: Collection[str]) -> set[str]:
    # an excluded seg_id leaves its text out wherever else it occurs (KIT-ML repeats short captions)
    return {normalise(e) for e in exclude} | {normalise(a["text"]) for v in ann.values()
                                              for a in v["annotations"] if a["seg_id"] in exclude}


def kit_excluded_texts(kit: str | Path, exclude: Collection[str]) -> set[str]:
    """The texts ``exclude`` names, normalised: its captions, and the KIT-ML texts of its seg_ids."""
    return _excluded_texts(_kit_annotations(Path(kit)), exclude)


def paraphrase_bank(per_content: int = 300, seed: int = 0, exclude: Collection[str] = ()) -> dict[str, list[str]]:
    """Up to ``per_content`` distinct captions per content from ``phrases/paraphrases.yaml``, reproducibly.

    Every (frame, phrase, subject) combination of a content is a candidate; a seeded permutation picks which.
    A ``-left`` content's phrases give its ``-right`` twin with left and right swapped, unless the twin is
    written out. ``exclude``: texts never to include (compared as ``caption_rule.normalise`` does), such as a
    benchmark's prompts: short generic phrases meet some of them.
    """
    skip = {normalise(e) for e in exclude}
    if per_content < 1:
        raise TrustmotionError(f"captions per content must be at least 1, got {per_content}")
    bank = load_phrase_bank("paraphrases")
    contents = dict(bank["contents"])
    for content, forms in bank["contents"].items():
        twin = swap_left_right(content) if "left" in content.split("-") else None  # walk-left, wave-left-hand
        if twin and twin not in contents:
            contents[twin] = {form: [swap_left_right(p) for p in phrases] for form, phrases in forms.items()}
    out: dict[str, list[str]] = {}
    for content in sorted(contents):
        forms = contents[content]
        combos = [(frame, form, phrase) for form, frames in bank["frames"].items()
                  for frame in frames for phrase in forms.get(form) or []]
        candidates = list(itertools.product(combos, bank["subjects"]))
        # seeded by the content's name, so adding a content leaves the others' captions as they were
        order = np.random.default_rng([seed, zlib.crc32(content.encode())]).permutation(len(candidates))
        captions: list[str] = []
        seen: set[str] = set()
        for i in order:
            (frame, form, phrase), subject = candidates[i]
            text = frame.format(s=subject, **{form: phrase})
            text = text[0].upper() + text[1:]
            if text.lower() not in seen and normalise(text) not in skip:
                seen.add(text.lower())
                captions.append(text)
            if len(captions) == per_content:
                break
        out[content] = captions
    return out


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
