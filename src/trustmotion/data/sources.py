"""Gather the clips of every source a corpus build includes (Bandai plus the chosen extra sets)."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

from trustmotion.data.bandai import Clip, read_bandai_clips
from trustmotion.data.captions import load_phrase_bank
from trustmotion.errors import TrustmotionError


def read_extra_clips(dataset: str, data_root: Path | None, progress: bool = True) -> Iterator[Clip]:
    """Clips of one extra set ("ase" or "deepmimic"), captioned from ``phrases/extras.yaml``.

    Byte-identical duplicates (the ASE "(0)" files) are skipped. The unsafe flag is the extras
    module's documented policy on the action name.
    """
    from trustmotion.data.extras import list_extra_clips, load_extra_clip

    bank = load_phrase_bank("extras")
    listed = [c for c in list_extra_clips(data_root) if c.dataset == dataset and not c.duplicate]
    if progress:
        from tqdm import tqdm

        listed = tqdm(listed, desc=f"reading {dataset}", unit="clip")
    for extra in listed:
        entry = bank.get(extra.action)
        if entry is None:
            raise TrustmotionError(f"phrases/extras.yaml has no captions for the {dataset} action '{extra.action}'")
        joints, meta = load_extra_clip(extra)
        yield Clip(
            key=f"{dataset}/{extra.name}",
            source=dataset,
            content=entry["content"],
            style="normal",
            joints=joints,
            unsafe=extra.unsafe,
            meta={"file": extra.member or extra.path.name, "action": extra.action},
            phrases=tuple(entry["phrases"]),
        )


def collect_clips(bandai_source: Path, extras: Sequence[str], data_root: Path | None) -> list[Clip]:
    clips = list(read_bandai_clips(bandai_source))
    for name in extras:
        clips.extend(read_extra_clips(name, data_root))
    return clips
