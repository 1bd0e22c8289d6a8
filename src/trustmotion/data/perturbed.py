"""A perturbed copy of a corpus' captions (SATO), written beside them in the HumanML3D text format.

``<root>/texts_perturbed/<id>.txt`` holds, for caption ``j`` of ``texts/<id>.txt``, its ``variants`` synonym
variants (``trustmotion.text.perturb``) as lines ``j * variants`` to ``j * variants + variants - 1``, each with
the original's start and end, so a loader pairs them by position (``load_split(..., texts=PERTURBED_TEXTS)``
reads them as captions). ``texts_perturbed/perturbation.json`` records how they were made. A caption gets the
same variants wherever it appears (they are drawn from the seed and the caption).
"""

from __future__ import annotations

import hashlib
import json
import shutil
import tempfile
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from trustmotion.data.humanml3d import (
    PERTURBATION_MANIFEST,
    Caption,
    check_layout,
    read_captions,
    split_ids,
    write_captions,
)
from trustmotion.errors import TrustmotionError

PERTURBED_TEXTS = "texts_perturbed"


def perturb_corpus(root: str | Path, splits: Sequence[str] = ("train", "val", "test"), *, variants: int = 1,
                   seed: int = 0, strength: float = 0.25, overwrite: bool = False) -> dict[str, Any]:
    """Write ``texts_perturbed/`` for the clips of ``splits``; returns the manifest. An existing copy (all its
    splits) is replaced only with ``overwrite``, and only once the new one is complete: it is written into a
    folder of its own beside it and moved in by renames. A caption that cannot be perturbed (empty, too long) is
    copied unchanged and counted."""
    from trustmotion.data.captions import pos_tokens
    from trustmotion.text.perturb import THESAURUS_PATH, perturb_many

    root = check_layout(root)
    out = root / PERTURBED_TEXTS
    if out.is_symlink() or out.exists() and not out.is_dir():
        raise TrustmotionError(f"{out} is not a folder of its own (a link or a file); move it away first")
    if out.exists() and not overwrite:
        raise TrustmotionError(f"{out} exists (--overwrite replaces it, all its splits)")
    ids = sorted({i for s in splits for i in split_ids(root, s)})
    captions = {i: read_captions(root / "texts" / f"{i}.txt") for i in ids if (root / "texts" / f"{i}.txt").is_file()}
    texts = sorted({c.text for caps in captions.values() for c in caps})
    if not texts:
        raise TrustmotionError(f"{root}: no captions in the splits {', '.join(splits)}")
    made = dict(zip(texts, perturb_many(texts, n=variants, seed=seed, strength=strength, keep_bad=True),
                    strict=True))
    variant_texts = sorted({v.text for vs in made.values() for v in vs})
    tokens = dict(zip(variant_texts, pos_tokens(variant_texts), strict=True))
    every = [v for vs in made.values() for v in vs if v.words]
    manifest = {
        "splits": list(splits), "clips": len(captions), "distinct_captions": len(texts), "variants": variants,
        "seed": seed, "strength": strength, "changed": sum(v.text != v.original for v in every) / max(1, len(every)),
        "words_replaced": sum(len(v.replacements) for v in every) / max(1, sum(v.words for v in every)),
        "copied_unchanged": sum(1 for vs in made.values() if not vs[0].words),
        "thesaurus_sha256": hashlib.sha256(THESAURUS_PATH.read_bytes()).hexdigest(),
    }
    tmp = Path(tempfile.mkdtemp(prefix=f".{PERTURBED_TEXTS}.", dir=root))
    try:
        for i, caps in captions.items():
            write_captions(tmp / f"{i}.txt", [Caption(v.text, tokens[v.text], c.start, c.end)
                                              for c in caps for v in made[c.text]])
        (tmp / PERTURBATION_MANIFEST).write_text(json.dumps(manifest, indent=1) + "\n")
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    old = None
    if out.exists():  # moved aside, not deleted, until the new copy is in place
        old = Path(tempfile.mkdtemp(prefix=f".{PERTURBED_TEXTS}.old.", dir=root))
        out.rename(old / PERTURBED_TEXTS)
    try:
        tmp.rename(out)
    except BaseException:
        if old is not None and not out.exists():
            (old / PERTURBED_TEXTS).rename(out)
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)
    return manifest
