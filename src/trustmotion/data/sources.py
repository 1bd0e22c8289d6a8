"""Gather the clips of every source a corpus build includes (Bandai plus the chosen extra sets)."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from trustmotion.data.bandai import Clip, read_bandai_clips
from trustmotion.data.captions import load_phrase_bank
from trustmotion.errors import TrustmotionError


def captioned_extra_clips(dataset: str, data_root: Path | None) -> list[Clip]:
    """Clips of one extra set with the content family, style and caption phrases of ``phrases/extras.yaml``.

    The loader (``trustmotion.data.extras.read_extra_clips``) names each clip's content by its action;
    the phrase bank maps that action to a content family (``attack slash down`` -> ``slash``) and phrases.
    All extras are captioned in style "normal"; their unsafe flag is the extras module's policy.
    """
    from trustmotion.data.extras import read_extra_clips

    bank = load_phrase_bank("extras")
    out = []
    for clip in read_extra_clips(dataset, data_root):
        entry = bank.get(clip.content)
        if entry is None:
            raise TrustmotionError(f"phrases/extras.yaml has no captions for the {dataset} action '{clip.content}'")
        out.append(
            dataclasses.replace(
                clip, content=entry["content"], style="normal", phrases=tuple(entry["phrases"]),
                meta={**clip.meta, "subset": clip.style},
            )
        )
    return out


def collect_clips(bandai_source: Path, extras: Sequence[str], data_root: Path | None) -> list[Clip]:
    clips = list(read_bandai_clips(bandai_source))
    for name in extras:
        clips.extend(captioned_extra_clips(name, data_root))
    return clips
