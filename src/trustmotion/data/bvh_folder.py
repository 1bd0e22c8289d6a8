"""A folder of BVH clips with a captions file, as corpus clips (``trustmotion data build bvh``).

Each clip is read with ``motion.bvh``, mapped to the 22 HumanML3D joints (``joint_map.detect_rig`` by joint
names and hierarchy, or a YAML joint map), resampled to 20 fps in rotation space, converted to metres and Y up
(units and up axis detected from the body, or given) and checked: after the conversion the body must stand
upright and the toes point the way the hips and shoulders face (else left and right are swapped). A clip that
fails any step is left out whole, with its reason in the report; the corpus is built from the others.

Captions file (docs/corpus.md): TSV lines ``clip<TAB>caption`` or ``clip<TAB>caption<TAB>start<TAB>end``
(seconds), or JSON (``{clip: [caption or {caption, start, end}, ...]}`` or a list of
``{clip, caption, start, end}`` objects). ``clip`` is the file's path below the folder, with or without
``.bvh``, or its bare name where that is unique. Captions with the same start and end make one sample;
captions without times describe the whole clip.
"""

from __future__ import annotations

import csv
import json
import math
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np

from trustmotion.data.bandai import Clip
from trustmotion.data.corpus import FPS, MIN_FEATURE_FRAMES
from trustmotion.data.extras import canonicalize
from trustmotion.errors import TrustmotionError
from trustmotion.motion.joint_map import (
    LENGTH_UNITS,
    REFERENCE_BODY_SIZE_M,
    RigMap,
    body_size,
    map_motion,
    read_joint_map,
    rig_map_of,
)

SOURCE = "bvh"  # the corpus' source name for these clips (labels.json "source", keys "bvh/<file>")
UNLABELLED = "unlabelled"  # content and style of imported clips: captions are all the file gives
UNITS = ("auto", *LENGTH_UNITS)
UP_AXES = ("auto", "y", "z")
_MAX_LISTED = 5


@dataclass(frozen=True)
class ImportOptions:
    """How to read the clips: a joint map file (None: detect each rig), units, up axis, frame rate override."""

    joint_map: Path | None = None
    units: str = "auto"
    up: str = "auto"
    fps: float | None = None

    def __post_init__(self) -> None:
        if self.units not in UNITS:
            raise TrustmotionError(f"units must be one of {', '.join(UNITS)}, not {self.units!r}", param="units")
        if self.up not in UP_AXES:
            raise TrustmotionError(f"up must be one of {', '.join(UP_AXES)}, not {self.up!r}", param="up")
        if self.fps is not None and not (math.isfinite(self.fps) and self.fps > 0):
            raise TrustmotionError(f"fps must be a positive number, not {self.fps!r}", param="fps")


# ----------------------------------------------------------------------------------------- captions file
@dataclass(frozen=True)
class CaptionSpan:
    """One caption of a clip, for the whole clip (start = end = None) or from start to end seconds."""

    clip: str
    text: str
    start: float | None
    end: float | None
    where: str  # file:line (TSV) or file: entry (JSON), for messages


def _caption_text(text: object, where: str) -> str:
    if not isinstance(text, str) or not text.strip():
        raise TrustmotionError(f"{where}: empty caption")
    text = " ".join(text.split())
    if "#" in text:
        raise TrustmotionError(f"{where}: a caption may not contain '#' (the corpus' caption files use it)")
    return text


def _times(start: object, end: object, where: str) -> tuple[float | None, float | None]:
    if start in (None, "") and end in (None, ""):
        return None, None
    if start in (None, "") or end in (None, ""):
        raise TrustmotionError(f"{where}: give both start and end (seconds) or neither")
    if isinstance(start, bool) or isinstance(end, bool):
        raise TrustmotionError(f"{where}: start/end are not numbers: {start!r}, {end!r}")
    try:
        s, e = float(start), float(end)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise TrustmotionError(f"{where}: start/end are not numbers: {start!r}, {end!r}") from None
    if not (math.isfinite(s) and math.isfinite(e)):
        raise TrustmotionError(f"{where}: start/end are not finite numbers: {start!r}, {end!r}")
    if s < 0 or e <= s:
        raise TrustmotionError(f"{where}: start {s:g} s and end {e:g} s must satisfy 0 <= start < end")
    return s, e


def read_caption_file(path: str | Path) -> list[CaptionSpan]:
    """The captions of a TSV or JSON captions file (by its content: JSON starts with '{' or '[')."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8-sig")
    except OSError as e:
        raise TrustmotionError(f"{path}: cannot read the captions file ({e.strerror or e})") from None
    except UnicodeDecodeError as e:
        raise TrustmotionError(f"{path}: not UTF-8 text (invalid byte at offset {e.start})") from None
    spans = _json_captions(text, path) if text.lstrip()[:1] in ("{", "[") else _tsv_captions(text, path)
    if not spans:
        raise TrustmotionError(f"{path}: no captions")
    return spans


def _tsv_captions(text: str, path: Path) -> list[CaptionSpan]:
    spans = []
    for n, row in enumerate(csv.reader(text.splitlines(), delimiter="\t", quoting=csv.QUOTE_NONE), start=1):
        if not row or not "".join(row).strip() or row[0].lstrip().startswith("#"):
            continue
        where = f"{path}:{n}"
        if n == 1 and [c.strip().lower() for c in row[:2]] == ["clip", "caption"]:
            continue  # a header line
        if len(row) not in (2, 4):
            raise TrustmotionError(f"{where}: expected 2 or 4 tab-separated columns (clip, caption[, start, end]), "
                                   f"found {len(row)}")
        clip = row[0].strip()
        if not clip:
            raise TrustmotionError(f"{where}: no clip name in the first column")
        start, end = _times(*(c.strip() for c in row[2:]), where) if len(row) == 4 else (None, None)
        spans.append(CaptionSpan(clip, _caption_text(row[1], where), start, end, where))
    return spans


def _json_captions(text: str, path: Path) -> list[CaptionSpan]:
    try:
        data = json.loads(text)
    except json.JSONDecodeError as e:
        raise TrustmotionError(f"{path}: not valid JSON ({e.msg} at line {e.lineno})") from None
    if isinstance(data, dict):
        entries = []
        for clip, caps in data.items():
            if not isinstance(caps, list):
                raise TrustmotionError(f"{path}: {clip!r}: expected a list of captions, got {type(caps).__name__}")
            for k, cap in enumerate(caps):
                item = {"caption": cap} if isinstance(cap, str) else cap
                entries.append((f"{path}: {clip}[{k}]", {"clip": clip, **item} if isinstance(item, dict) else item))
    elif isinstance(data, list):
        entries = [(f"{path}: entry {k}", item) for k, item in enumerate(data)]
    else:
        raise TrustmotionError(f"{path}: expected a JSON object or list of captions")
    spans = []
    for where, item in entries:
        if not isinstance(item, dict):
            raise TrustmotionError(f"{where}: expected a caption or an object with clip, caption, start, end")
        extra = sorted(set(item) - {"clip", "caption", "start", "end"})
        if extra:
            raise TrustmotionError(f"{where}: unknown field(s) {', '.join(map(str, extra))} "
                                   "(clip, caption, start, end)")
        clip = item.get("clip")
        if not isinstance(clip, str) or not clip.strip():
            raise TrustmotionError(f"{where}: no clip name")
        start, end = _times(item.get("start"), item.get("end"), where)
        spans.append(CaptionSpan(clip.strip(), _caption_text(item.get("caption"), where), start, end, where))
    return spans


# ----------------------------------------------------------------------------------------- the folder
def list_bvh_files(source: str | Path) -> dict[str, Path]:
    """{path below the folder without '.bvh' (posix): file} of every .bvh file under ``source``."""
    source = Path(source)
    if not source.is_dir():
        raise TrustmotionError(f"BVH folder not found: {source}", param="source")
    files = {p.relative_to(source).with_suffix("").as_posix(): p for p in sorted(source.rglob("*"))
             if p.suffix.lower() == ".bvh" and p.is_file()}  # fmt: skip
    if not files:
        raise TrustmotionError(f"{source}: no .bvh files in the folder or below it", param="source")
    return files


def _listed(items: list[str]) -> str:
    shown = ", ".join(items[:_MAX_LISTED])
    return shown + (f" (and {len(items) - _MAX_LISTED} more)" if len(items) > _MAX_LISTED else "")


def resolve_clips(spans: list[CaptionSpan], files: dict[str, Path], captions: Path) -> dict[str, list[CaptionSpan]]:
    """{file key: its captions}; a caption naming no file (or a bare name two files share) is an error."""
    stems = Counter(Path(k).name for k in files)
    by_stem = {Path(k).name: k for k in files}
    out: dict[str, list[CaptionSpan]] = {}
    unknown, ambiguous = [], []
    for span in spans:
        name = span.clip.removesuffix(".bvh").removesuffix(".BVH").replace("\\", "/")
        if name in files:
            key = name
        elif stems.get(name) == 1:
            key = by_stem[name]
        else:
            (ambiguous if stems.get(name, 0) > 1 else unknown).append(span.clip)
            continue
        out.setdefault(key, []).append(span)
    if unknown:
        raise TrustmotionError(f"{captions}: names clip(s) with no BVH file in the folder: "
                               f"{_listed(sorted(set(unknown)))}")
    if ambiguous:
        raise TrustmotionError(f"{captions}: clip name(s) {_listed(sorted(set(ambiguous)))} match several files; "
                               "give the path below the folder")
    return out


# ----------------------------------------------------------------------------------------- one clip
@dataclass
class ImportedClip:
    """A clip in the 22 joints: (T, 22, 3) metres, Y up, 20 fps, where the file put it (not canonicalized)."""

    joints: np.ndarray
    rig: RigMap
    info: dict = field(default_factory=dict)


def import_bvh_clip(path: str | Path, options: ImportOptions = ImportOptions(), name: str | None = None,
                    spec: tuple[object, ...] | None = None) -> ImportedClip:  # fmt: skip
    """One BVH file in the 22 joints; a TrustmotionError says why a clip cannot be imported. ``spec`` (a joint
    map already read, e.g. by ``read_joint_map``) overrides ``options.joint_map``. Mapping, units, up axis and
    the checks are ``joint_map.map_motion``'s, as for a user's rig."""
    from trustmotion.motion.bvh import read_bvh, resample_motion

    name = name or str(path)
    motion = read_bvh(path, name=name)
    if options.fps is not None:
        motion = replace(motion, fps=float(options.fps))
    if motion.n_frames < 2:
        raise TrustmotionError("a single frame is not a motion")
    if spec is None and options.joint_map is not None:
        spec = read_joint_map(options.joint_map)
    rig = rig_map_of(motion, spec, f"joint map {options.joint_map}" if options.joint_map else "joint map")
    src_fps, src_frames = motion.fps, motion.n_frames
    mapped = map_motion(resample_motion(motion, FPS), rig, options.units, options.up)
    info = {"rig": rig.convention, "units": mapped.units, "units_detected": options.units == "auto",
            "body_size_m": round(body_size(mapped.joints), 3), "up": mapped.up, "up_detected": options.up == "auto",
            "fps": round(src_fps, 3), "fps_detected": options.fps is None,
            "frames": src_frames, "seconds": round((src_frames - 1) / src_fps, 3)}  # fmt: skip
    return ImportedClip(mapped.joints, rig, info)


def _segments(spans: list[CaptionSpan]) -> dict[tuple[float | None, float | None], list[CaptionSpan]]:
    out: dict[tuple[float | None, float | None], list[CaptionSpan]] = {}
    for span in spans:
        out.setdefault((span.start, span.end), []).append(span)
    return out


def _check_times(spans: list[CaptionSpan], seconds: float, fps: float) -> None:
    for span in spans:
        if span.end is not None and span.end > seconds + 1.0 / fps:
            raise TrustmotionError(f"{span.where}: end {span.end:g} s is past the clip's end ({seconds:.2f} s)")


def read_bvh_folder(
    source: str | Path,
    captions: str | Path,
    options: ImportOptions = ImportOptions(),
    progress: bool = True,
) -> tuple[list[Clip], dict]:
    """Corpus clips of every captioned BVH file under ``source`` and the import report (what each rig mapped and
    synthesised, units, up axis and frame rate of each file, and the files and spans left out with the reason).

    Captions naming no file, bad caption lines, a bad joint map file or spans past a clip's end are errors;
    a clip that cannot be read or mapped, or a span under 2 s, is left out and listed."""
    source, captions = Path(source), Path(captions)
    files = list_bvh_files(source)
    by_clip = resolve_clips(read_caption_file(captions), files, captions)
    spec = read_joint_map(options.joint_map) if options.joint_map is not None else None
    clips: list[Clip] = []
    rigs: dict[tuple, dict] = {}
    imported, skipped, short = [], [], []
    for key in files:
        if key not in by_clip:
            skipped.append({"file": key, "reason": f"no caption in {captions.name}"})
    todo: Iterable[str] = [k for k in files if k in by_clip]
    if progress:
        from tqdm import tqdm

        todo = tqdm(list(todo), desc="reading BVH", unit="clip")
    for key in todo:
        try:
            clip = import_bvh_clip(files[key], options, name=f"{source.name}/{key}.bvh", spec=spec)
        except TrustmotionError as e:
            skipped.append({"file": key, "reason": str(e).removeprefix(f"{source.name}/{key}.bvh: ")})
            continue
        _check_times(by_clip[key], clip.info["seconds"], FPS)
        rig = rigs.setdefault(tuple(map(str, clip.rig.spec)) + (clip.rig.convention,), {**clip.rig.report(),
                                                                                         "files": 0})
        rig["files"] += 1
        n_samples = 0
        for (start, end), spans in _segments(by_clip[key]).items():
            a = 0 if start is None else int(round(start * FPS))
            b = len(clip.joints) if end is None else min(len(clip.joints), int(round(end * FPS)) + 1)
            span = "whole clip" if start is None else f"{start:g}-{end:g} s"
            if b - a - 1 < MIN_FEATURE_FRAMES:
                short.append({"file": key, "span": span, "seconds": round((b - a - 1) / FPS, 2)})
                continue
            texts = tuple(dict.fromkeys(s.text for s in spans))
            suffix = "" if start is None else f"@{start:g}-{end:g}"
            clips.append(Clip(
                key=f"{SOURCE}/{key}{suffix}", source=SOURCE, content=UNLABELLED, style=UNLABELLED,
                joints=canonicalize(clip.joints[a:b]).astype(np.float32), unsafe=False,
                meta={"file": f"{key}.bvh", "span": span, **clip.info}, captions=texts,
                unit=f"{SOURCE}/{key}", frame_offset=a,
            ))  # fmt: skip
            n_samples += 1
        imported.append({"file": key, **clip.info, "spans_used": n_samples})
    report = {
        "source": str(source), "captions": str(captions),
        "joint_map": str(options.joint_map) if options.joint_map else "auto",
        "files": len(files), "imported": imported, "rigs": list(rigs.values()), "left_out": skipped,
        "too_short": short, "clips": len(clips), "reference_body_size_m": REFERENCE_BODY_SIZE_M,
    }  # fmt: skip
    if not clips:
        uncaptioned = [s for s in skipped if s["reason"].startswith("no caption")]
        reasons = [f"{s['file']}: {s['reason']}" for s in skipped if s not in uncaptioned] + [
            f"{s['file']} ({s['span']}): too short ({s['seconds']} s, a sample needs 2 s)" for s in short] + [
            f"{s['file']}: {s['reason']}" for s in uncaptioned]
        raise TrustmotionError(f"no clip of {source} could be imported: {_listed(reasons)}")
    return clips, report


def format_report(report: dict) -> str:
    """The import report in lines for a terminal."""
    lines = [f"read {report['files']} BVH file(s) from {report['source']}: {len(report['imported'])} mapped, "
             f"{len(report['left_out'])} left out; {report['clips']} captioned clip(s) of 2 s or more"]
    for rig in report["rigs"]:
        synth = "; ".join(f"{h} = {how}" for h, how in rig["synthesised"].items()) or "none"
        lines.append(f"rig {rig['convention']} ({rig['files']} file(s)): {len(rig['mapped'])} joints mapped by name, "
                     f"synthesised: {synth}")
    for what in ("units", "up", "fps"):
        counts = Counter(f"{c[what]} ({'detected' if c[what + '_detected'] else 'given'})" for c in report["imported"])
        lines.append(f"{what}: " + ", ".join(f"{v} x{n}" for v, n in counts.most_common()))
    for s in report["left_out"]:
        lines.append(f"left out {s['file']}: {s['reason']}")
    for s in report["too_short"]:
        lines.append(f"too short {s['file']} ({s['span']}): {s['seconds']} s at 20 fps, a sample needs 2 s")
    return "\n".join(lines)
