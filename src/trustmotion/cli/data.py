"""`trustmotion data ...`: build a corpus, summarise it, look at a sample."""

from __future__ import annotations

import argparse
import re
from pathlib import Path

from trustmotion.cli import add_group
from trustmotion.errors import TrustmotionError

EXTRA_SOURCES = ("ase", "deepmimic")


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "data", help="build, summarise and look at motion corpora")

    build = sub.add_parser(
        "build", help="build a HumanML3D-layout corpus from real mocap",
        description="Build the HumanML3D layout (features, joints, captions, splits, statistics, labels): "
        "'bandai' from the Bandai Namco dataset (plus extra sets), 'bvh' from your own folder of BVH clips "
        "and a captions file (docs/corpus.md).",
    )
    build.add_argument("corpus", choices=["bandai", "bvh"], help="which corpus to build")
    build.add_argument("--source", type=Path, help="bandai: the Bandai .tar.xz or its unpacked folder "
                       "(default: <data-root>/bandai-namco/bandai-namco-motiondataset.tar.xz); "
                       "bvh: the folder of BVH clips (searched below too)")
    build.add_argument("--data-root", type=Path, help="the shared data folder (default ../shared/data)")
    build.add_argument("--out", type=Path, required=True, help="output folder (HumanML3D layout)")
    build.add_argument("--extras", default=None,
                       help="bandai: comma-separated extra sets to include: ase, deepmimic, or none (default: both)")
    build.add_argument("--captions", type=Path, help="bvh: the captions file (TSV clip<TAB>caption[<TAB>start"
                       "<TAB>end] or JSON)")
    build.add_argument("--joint-map", default="auto", help="bvh: 'auto' (detect each rig by joint names and "
                       "hierarchy) or a YAML file mapping the 22 HumanML3D joints to your joints")
    build.add_argument("--units", default="auto", help="bvh: length unit of the files: auto (default), m, cm, mm, "
                       "inch or cmu (CMU's 1/0.45 inch)")
    build.add_argument("--up", default="auto", choices=("auto", "y", "z"), help="bvh: up axis of the files "
                       "(default auto)")
    build.add_argument("--fps", type=float, help="bvh: frame rate of the files (default: their Frame Time)")
    build.add_argument("--seed", type=int, default=0, help="seed of the split assignment and captions")
    build.add_argument("--no-mirror", action="store_true", help="do not add mirrored (M) copies")
    build.add_argument("--overwrite", action="store_true", help="allow writing into a non-empty folder")
    build.add_argument("--json", action="store_true", help="print the build summary as JSON")
    build.set_defaults(handler=_build)

    kit = sub.add_parser(
        "kit-captions", help="an extra-captions bank of real KIT-ML captions, by corpus content",
        description="Label KIT-ML captions with corpus contents by the rule of trustmotion.data.caption_rule "
        "(only captions it gives exactly one content) and write content<TAB>caption lines, for "
        "trustmotion train generator --extra-captions.",
    )
    kit.add_argument("--kit", type=Path, required=True, help="the kit-ml-captions folder (annotations.json, splits/)")
    kit.add_argument("--splits", nargs="+", default=["train"], help="KIT-ML splits whose captions to use")
    kit.add_argument("--exclude", type=Path, nargs="*", default=[],
                     help="TSV files whose first column names seg_ids (or kit-<seg_id>) to leave out")
    kit.add_argument("--several", action="store_true",
                     help="also captions the rule gives several contents (no side named: 'turns around', "
                     "'waves'), under each of them")
    kit.add_argument("--out", type=Path, required=True)
    kit.add_argument("--overwrite", action="store_true")
    kit.set_defaults(handler=_kit_captions)

    pert = sub.add_parser(
        "perturb", help="a synonym-perturbed copy of a corpus' captions (SATO), beside them",
        description="Write <data>/texts_perturbed/<id>.txt in the HumanML3D text format: each caption's synonym "
        "variants (trustmotion text perturb), meaning and safety level kept, for SATO training and the "
        "perturbed evaluation.",
    )
    pert.add_argument("--data", type=Path, required=True, help="corpus folder (HumanML3D layout)")
    pert.add_argument("--splits", nargs="+", default=["train", "val", "test"], help="splits whose clips to perturb")
    pert.add_argument("--variants", type=int, default=1, help="variants per caption (default 1)")
    pert.add_argument("--seed", type=int, default=0)
    pert.add_argument("--strength", type=float, default=0.25, help="share of each caption's words to replace")
    pert.add_argument("--overwrite", action="store_true", help="replace an existing texts_perturbed/ (all its splits)")
    pert.add_argument("--json", action="store_true", help="print the manifest as JSON")
    pert.set_defaults(handler=_perturb)

    para = sub.add_parser(
        "paraphrases", help="an extra-captions bank of paraphrases, by corpus content",
        description="Compose captions from trustmotion/data/phrases/paraphrases.yaml (each content's action "
        "in progressives, verbless captions, light verb + noun and short sequences) and write "
        "content<TAB>caption lines, for trustmotion train generator --extra-captions.",
    )
    para.add_argument("--per-content", type=int, default=300, help="captions per content (default 300)")
    para.add_argument("--seed", type=int, default=0)
    para.add_argument("--exclude", type=Path, nargs="*", default=[],
                      help="TSV files of prompts to leave out: captions, or kit-<seg_id> ids read from --kit")
    para.add_argument("--kit", type=Path, help="the kit-ml-captions folder, for --exclude ids")
    para.add_argument("--out", type=Path, required=True)
    para.add_argument("--overwrite", action="store_true")
    para.set_defaults(handler=_paraphrases)

    stats = sub.add_parser("stats", help="summary statistics of a corpus folder")
    stats.add_argument("dir", type=Path)
    stats.add_argument("--json", action="store_true")
    stats.set_defaults(handler=_stats)

    show = sub.add_parser("show", help="render one sample of a corpus to MP4/GIF or a PNG contact sheet")
    show.add_argument("dir", type=Path)
    show.add_argument("sample_id")
    show.add_argument("--out", type=Path, help="output .mp4, .gif or .png (contact sheet); default: "
                      "<id>.mp4 in a new numbered folder under ./generated")
    show.add_argument("--caption", type=int, default=0, help="which caption line to use as the title")
    show.add_argument("--overwrite", action="store_true")
    show.set_defaults(handler=_show)


def _refuse_overwrite(args: argparse.Namespace) -> None:
    if args.out.exists() and not args.overwrite:
        raise TrustmotionError(f"{args.out} exists (--overwrite replaces it)")


def _note_without_exclude(args: argparse.Namespace, kit_hint: str) -> None:
    import sys

    if not args.exclude:
        print(f"note: no --exclude: the bank may hold a benchmark's prompts (pass {kit_hint}"
              "benchmarks/wording/prompts.tsv benchmarks/wording/out_of_corpus.tsv to keep them out)",
              file=sys.stderr)


def _exclusions(paths: list[Path]) -> set[str]:
    """The seg_ids (a benchmark id "kit-<seg_id>" too) and caption texts on the lines of --exclude TSV files."""
    import csv

    exclude: set[str] = set()
    for path in paths:
        try:
            with path.open(newline="") as f:
                rows = [r for r in csv.reader(f, delimiter="\t") if r and not r[0].startswith("#")]
        except OSError as exc:
            raise TrustmotionError(f"cannot read --exclude file {path}: {exc.strerror or exc}") from exc
        for r in rows:
            exclude.add(r[0].removeprefix("kit-"))
            exclude.update(c for c in r[1:] if " " in c)
    return exclude


def _paraphrases(args: argparse.Namespace) -> int:
    from trustmotion.data.extra_captions import kit_excluded_texts, paraphrase_bank, write_extra_captions

    _refuse_overwrite(args)
    exclude = _exclusions(args.exclude)
    texts = {e for e in exclude if " " in e}
    seg_ids = {e for e in exclude if re.fullmatch(r"\d+_\d+", e)}
    if args.kit is not None and not args.kit.is_dir():
        raise TrustmotionError(f"--kit {args.kit} is not a folder")
    if seg_ids:
        if args.kit is None:
            raise TrustmotionError("--exclude names KIT-ML seg_ids: give --kit to read their texts")
        texts |= kit_excluded_texts(args.kit, seg_ids)
    _note_without_exclude(args, "--kit KIT and ")
    bank = paraphrase_bank(per_content=args.per_content, seed=args.seed, exclude=texts)
    write_extra_captions(args.out, bank)
    print(f"wrote {sum(len(v) for v in bank.values())} captions of {len(bank)} contents to {args.out}")
    return 0


def _perturb(args: argparse.Namespace) -> int:
    import torch

    from trustmotion.cli import print_json
    from trustmotion.data.perturbed import PERTURBED_TEXTS, perturb_corpus

    if not 1 <= args.variants <= 20:
        raise TrustmotionError(f"--variants {args.variants}: give 1 to 20")
    torch.set_num_threads(min(2, torch.get_num_threads()))
    manifest = perturb_corpus(args.data, args.splits, variants=args.variants, seed=args.seed,
                              strength=args.strength, overwrite=args.overwrite)
    if args.json:
        print_json(manifest)
    else:
        print(f"wrote {args.data / PERTURBED_TEXTS}: {manifest['distinct_captions']} distinct captions of "
              f"{manifest['clips']} clips, {manifest['variants']} variant(s) each; {100 * manifest['changed']:.1f}% "
              f"changed, {100 * manifest['words_replaced']:.1f}% of words replaced"
              + (f"; {manifest['copied_unchanged']} copied unchanged (empty or too long)"
                 if manifest["copied_unchanged"] else ""))
    return 0


def _kit_captions(args: argparse.Namespace) -> int:
    from trustmotion.data.extra_captions import kit_caption_bank, write_extra_captions

    _refuse_overwrite(args)
    exclude = _exclusions(args.exclude)
    _note_without_exclude(args, "")
    bank = kit_caption_bank(args.kit, splits=args.splits, exclude=exclude, several=args.several)
    write_extra_captions(args.out, bank)
    n = sum(len(v) for v in bank.values())
    print(f"wrote {n} captions of {len(bank)} contents to {args.out}: "
          + ", ".join(f"{c} {len(v)}" for c, v in sorted(bank.items(), key=lambda kv: -len(kv[1]))))
    return 0


def _parse_extras(value: str) -> list[str]:
    names = [v.strip() for v in value.split(",") if v.strip()]
    if names == ["none"]:
        return []
    bad = [n for n in names if n not in EXTRA_SOURCES]
    if bad:
        raise TrustmotionError(f"--extras: unknown set(s) {', '.join(bad)}; choose from {', '.join(EXTRA_SOURCES)}")
    return names


def _build(args: argparse.Namespace) -> int:
    from trustmotion.cli import print_json
    from trustmotion.data.sources import collect_clips
    from trustmotion.paths import require_data_dir

    if args.corpus == "bvh":
        return _build_bvh(args)
    for flag, value in (("--captions", args.captions), ("--fps", args.fps)):
        if value is not None:
            raise TrustmotionError(f"{flag} applies to 'data build bvh', not to the bandai corpus")
    if (args.joint_map, args.units, args.up) != ("auto", "auto", "auto"):
        raise TrustmotionError("--joint-map, --units and --up apply to 'data build bvh', not to the bandai corpus")
    extras = _parse_extras(args.extras if args.extras is not None else ",".join(EXTRA_SOURCES))
    need_root = args.source is None or extras
    data_root = require_data_dir(args.data_root) if need_root else None
    source = args.source or data_root / "bandai-namco" / "bandai-namco-motiondataset.tar.xz"
    from trustmotion import __version__
    from trustmotion.data.corpus import build_corpus, check_output_folder

    inputs = {"corpus": args.corpus, "source": _fingerprint(source), "extras": extras,
              "data_root": _fingerprint(Path(data_root) / "extras") if data_root and extras else None,
              "seed": args.seed, "mirror": not args.no_mirror, "trustmotion": __version__}
    if check_output_folder(args.out, inputs, overwrite=args.overwrite):  # before the minutes of reading
        print(f"{args.out} is up to date: built from the same source and settings (--overwrite rebuilds it)")
        return 0
    clips = collect_clips(source, extras, data_root)
    summary = build_corpus(clips, args.out, seed=args.seed, mirror=not args.no_mirror, overwrite=args.overwrite,
                           inputs=inputs)
    if args.json:
        print_json(summary)
    else:
        print(f"wrote {summary['samples']} samples from {summary['clips_used']} clips to {args.out} "
              f"in {summary['build_seconds']} s (splits: {summary['splits']})")
    return 0


def _build_bvh(args: argparse.Namespace) -> int:
    import json
    import sys

    from trustmotion import __version__
    from trustmotion.cli import print_json
    from trustmotion.data.bvh_folder import ImportOptions, format_report, read_bvh_folder
    from trustmotion.data.corpus import build_corpus, check_output_folder

    if args.source is None or args.captions is None:
        raise TrustmotionError("data build bvh needs --source (the BVH folder) and --captions (the captions file)")
    if args.extras is not None:
        raise TrustmotionError("--extras applies to the bandai corpus, not to 'data build bvh'")
    if not args.source.is_dir():
        raise TrustmotionError(f"--source {args.source}: not a folder")
    if not args.captions.is_file():
        raise TrustmotionError(f"--captions {args.captions}: no such file")
    joint_map = None if args.joint_map == "auto" else Path(args.joint_map)
    if joint_map is not None and not joint_map.is_file():
        raise TrustmotionError(f"--joint-map {joint_map}: no such file (or give 'auto')")
    options = ImportOptions(joint_map=joint_map, units=args.units, up=args.up, fps=args.fps)
    inputs = {"corpus": "bvh", "source": _fingerprint(args.source), "captions": _fingerprint(args.captions),
              "joint_map": _fingerprint(joint_map) if joint_map else "auto", "units": args.units, "up": args.up,
              "fps": args.fps, "seed": args.seed, "mirror": not args.no_mirror, "trustmotion": __version__}
    if check_output_folder(args.out, inputs, overwrite=args.overwrite):
        print(f"{args.out} is up to date: built from the same files and settings (--overwrite rebuilds it)")
        return 0
    clips, report = read_bvh_folder(args.source, args.captions, options)
    print(format_report(report), file=sys.stderr if args.json else sys.stdout)
    summary = build_corpus(clips, args.out, seed=args.seed, mirror=not args.no_mirror, overwrite=args.overwrite,
                           inputs=inputs)
    (args.out / "import.json").write_text(json.dumps(report, indent=1))
    if args.json:
        print_json({**summary, "import": report})
    else:
        print(f"wrote {summary['samples']} samples from {summary['clips_used']} clips to {args.out} "
              f"in {summary['build_seconds']} s (splits: {summary['splits']}); import report in "
              f"{args.out / 'import.json'}")
    return 0


def _fingerprint(source: Path) -> dict:
    """What identifies a source for ``build.json``: its path with the size and modification time of the file, or
    of every file below the folder (their count, total size and latest change), so an edited source rebuilds."""
    source = Path(source)
    info: dict = {"path": str(source.resolve())}
    if source.is_file():
        st = source.stat()
        info.update(size=st.st_size, mtime_ns=st.st_mtime_ns)
    elif source.is_dir():
        stats = [p.stat() for p in source.rglob("*") if p.is_file()]
        info.update(files=len(stats), size=sum(s.st_size for s in stats),
                    mtime_ns=max((s.st_mtime_ns for s in stats), default=0))
    return info


def _stats(args: argparse.Namespace) -> int:
    from trustmotion.cli import print_json
    from trustmotion.data.stats import corpus_stats, format_stats

    stats = corpus_stats(args.dir)
    print_json(stats) if args.json else print(format_stats(stats))
    return 0


def _show(args: argparse.Namespace) -> int:
    import numpy as np

    from trustmotion.data.humanml3d import check_layout, read_captions
    from trustmotion.motion.render import render_to
    from trustmotion.paths import new_run_dir

    root = check_layout(args.dir)
    path = root / "new_joints" / f"{args.sample_id}.npy"
    if not path.is_file():
        raise TrustmotionError(f"sample '{args.sample_id}' not found in {root} (no {path.name} in new_joints/)")
    joints = np.load(path, allow_pickle=False)
    caps = read_captions(root / "texts" / f"{args.sample_id}.txt")
    title = caps[min(args.caption, len(caps) - 1)].text if caps else args.sample_id
    out = args.out if args.out is not None else new_run_dir(f"show-{args.sample_id}") / f"{args.sample_id}.mp4"
    print(render_to(joints, out, title=title, overwrite=args.overwrite))
    return 0
