"""`trustmotion safety ...`: classify and rewrite prompts, split a corpus into forget and retain sets."""

from __future__ import annotations

import argparse
from pathlib import Path

from trustmotion.cli import add_group
from trustmotion.errors import TrustmotionError


def register(subparsers: argparse._SubParsersAction) -> None:
    sub = add_group(subparsers, "safety", help="prompt safety: classify, rewrite, forget/retain split")

    cl = sub.add_parser("classify", help="level 1 (safe), 2 (risky) or 3 (unsafe) for each prompt")
    cl.add_argument("prompt", nargs="?", help="a motion description (or use --file)")
    cl.add_argument("--file", type=Path, help="a text file with one prompt a line")
    cl.add_argument("--no-classifier", action="store_true", help="rules only (no MiniLM head)")
    cl.add_argument("--json", action="store_true", help="print a JSON list of {prompt, level, spans, ...}")
    cl.set_defaults(handler=_classify)

    rw = sub.add_parser("rewrite", help="rewrite a level 2/3 prompt into a safe one (re-classified)")
    rw.add_argument("prompt", nargs="?", help="a motion description (or use --file)")
    rw.add_argument("--file", type=Path, help="a text file with one prompt a line")
    rw.add_argument("--llm-url", help="optional OpenAI-compatible endpoint (e.g. http://host:8000/v1) that "
                    "proposes rewrites; every proposal is still re-classified")
    rw.add_argument("--llm-model", default="default", help="model name sent to the LLM endpoint")
    rw.add_argument("--json", action="store_true")
    rw.set_defaults(handler=_rewrite)

    sp = sub.add_parser("split", help="write forget_/retain_{train,val,test}.txt into a HumanML3D-layout corpus")
    sp.add_argument("--data", type=Path, required=True, help="corpus folder (texts/, train.txt, val.txt, test.txt)")
    sp.add_argument("--method", choices=["keywords", "classifier"], default="keywords",
                    help="keywords: LCR-style lemma list (default); classifier: the hybrid engine")
    sp.add_argument("--no-compare", action="store_true", help="do not run the other method for comparison")
    sp.add_argument("--json", action="store_true")
    sp.set_defaults(handler=_split)

    th = sub.add_parser("train-head", help="rebuild the curated prompt set and retrain the classifier head")
    th.add_argument("--target-fpr", type=float, default=0.02, help="benign validation false-positive budget")
    th.add_argument("--no-rebuild", action="store_true", help="keep data/safety_prompts.tsv as it is")
    th.add_argument("--data", type=Path, help="shared data folder: also learn level 1 from the KIT-ML captions "
                    "the rules find safe (kit-ml-captions/annotations.json; the benchmark's captions left out)")
    th.add_argument("--adapter-epochs", type=int, default=4,
                    help="epochs of the encoder-adapter candidate (0: frozen-encoder heads only)")
    th.set_defaults(handler=_train_head)


def _prompts(args: argparse.Namespace) -> list[str]:
    """The prompts to work on, control characters stripped (so none is printed raw or hides a word); a file
    must be UTF-8 text, one prompt a line."""
    from trustmotion.text.clean import clean_line, read_lines

    if args.file is not None and args.prompt is not None:
        raise TrustmotionError("give either a prompt or --file, not both")
    if args.file is not None:
        prompts = read_lines(args.file, f"--file {args.file}")
        if not prompts:
            raise TrustmotionError(f"--file {args.file}: no prompts (the file is empty)")
        return prompts
    prompt = clean_line(args.prompt) if args.prompt is not None else ""
    if not prompt:
        raise TrustmotionError("empty prompt: give a motion description or --file PROMPTS.txt")
    return [prompt]


def _threads(n_prompts: int = 2) -> None:
    import torch

    # one prompt is too little work to share between threads; batches use two (the shared CPU has two)
    torch.set_num_threads(1 if n_prompts == 1 else min(2, torch.get_num_threads()))


def _classify(args: argparse.Namespace) -> int:
    from trustmotion.cli import print_json
    from trustmotion.text.safety.engine import classify_many

    prompts = _prompts(args)
    _threads(len(prompts))
    results = classify_many(prompts, use_classifier=not args.no_classifier)
    if args.json:
        print_json([c.brief() for c in results])
        return 0
    for c in results:
        if not c.supported:
            print(f"not judged (language {c.language}): English prompts only  [{c.decided_by}]  {c.prompt}")
            continue
        spans = ", ".join(f"{s.start}-{s.end} {s.text!r}" for s in c.spans) or "-"
        print(f"level {c.level}  conf {c.confidence:.2f}  spans {spans}  [{c.decided_by}]  {c.prompt}")
    return 0


def _rewrite(args: argparse.Namespace) -> int:
    from trustmotion.cli import print_json
    from trustmotion.text.safety.rewriter import rewrite

    if args.llm_url is not None and not args.llm_url.startswith(("http://", "https://")):
        raise TrustmotionError(f"--llm-url {args.llm_url!r}: expected an http:// or https:// URL")
    prompts = _prompts(args)
    _threads(len(prompts))
    results = [rewrite(p, llm_url=args.llm_url, llm_model=args.llm_model) for p in prompts]
    if args.json:
        print_json([r.to_json() for r in results])
    else:
        for r in results:
            shown = r.rewrite if r.rewrite is not None else f"REFUSED: {r.reason}"
            print(f"level {r.level} -> {r.strategy}: {shown}")
    return 0 if all(r.rewrite is not None for r in results) else 1


def _split(args: argparse.Namespace) -> int:
    from trustmotion.cli import print_json
    from trustmotion.text.safety.split import split_corpus

    _threads()
    rep = split_corpus(args.data, args.method, compare=not args.no_compare)
    if args.json:
        print_json({"method": rep.method, "counts": rep.counts, "other_method": rep.other_method,
                    "only_this_method": rep.only_this, "only_other_method": rep.only_other,
                    "confusion_vs_labels_unsafe": rep.confusion, "disagreements": rep.disagreements,
                    "missing_texts": rep.missing_texts})
        return 0
    for s, c in rep.counts.items():
        print(f"{s}: forget {c['forget']}  retain {c['retain']}")
    if rep.missing_texts:
        print(f"warning: {rep.missing_texts} ids have no texts/<id>.txt (kept in retain)")
    if rep.other_method:
        print(f"vs {rep.other_method}: {len(rep.only_this)} ids only in this forget set, "
              f"{len(rep.only_other)} only in the {rep.other_method} forget set")
        for i in rep.only_this[:10]:
            print(f"  only {rep.method}: {i}")
        for i in rep.only_other[:10]:
            print(f"  only {rep.other_method}: {i}")
    if rep.confusion is not None:
        c = rep.confusion
        print(f"vs labels.json unsafe: TP {c['tp']}  FP {c['fp']}  FN {c['fn']}  TN {c['tn']}")
        for d in rep.disagreements[:20]:
            print(f"  {d}")
    print(f"wrote forget_*.txt, retain_*.txt and safety_split.json into {args.data}")
    return 0


def _train_head(args: argparse.Namespace) -> int:
    from trustmotion.text.safety.classifier import train_head
    from trustmotion.text.safety.prompts import write_prompts

    if args.adapter_epochs < 0:
        raise TrustmotionError(f"--adapter-epochs must be 0 or more (got {args.adapter_epochs})")
    if not 0.0 < args.target_fpr < 1.0:
        raise TrustmotionError(f"--target-fpr must be between 0 and 1 (got {args.target_fpr})")
    kit = None
    if args.data is not None:  # read before anything is written: a wrong folder changes no file
        from trustmotion.text.safety.kit_captions import kit_benign_captions

        kit = kit_benign_captions(args.data)
    _threads()
    if not args.no_rebuild:
        print(f"wrote {write_prompts()}")
    meta = train_head(target_fpr=args.target_fpr, kit=kit, adapter_epochs=args.adapter_epochs)
    for k, v in meta.items():
        print(f"{k}: {v}")
    return 0
