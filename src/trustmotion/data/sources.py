"""Gather the clips of every source a corpus build includes (Bandai plus the chosen extra sets)."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from trustmotion.data.bandai import Clip, read_bandai_clips


def collect_clips(bandai_source: Path, extras: Sequence[str], data_root: Path | None) -> list[Clip]:
    clips = list(read_bandai_clips(bandai_source))
    for name in extras:
        from trustmotion.data.extras import read_extra_clips

        clips.extend(read_extra_clips(name, data_root))
    return clips
