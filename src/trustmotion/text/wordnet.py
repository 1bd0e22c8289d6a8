"""WordNet 3.0's database files (Debian's ``wordnet-base``: ``/usr/share/wordnet``), read once: the synsets of one
part of speech (``data.POS``) and each lemma's senses, most frequent first (``index.POS``).

Only the builders of package data read these (the animacy table, the perturbation thesaurus); the shipped
tables are what the project uses at run time, so WordNet is needed only to rebuild them.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from trustmotion.errors import TrustmotionError

POS_FILES = {"noun": "noun", "verb": "verb", "adj": "adj", "adv": "adv"}

NOTICE = """\
# WordNet 3.0 Copyright 2006 by Princeton University. All rights reserved.
# Permission to use, copy, modify and distribute this software and database and its documentation for any purpose
# and without fee or royalty is hereby granted, provided that you agree to comply with the following copyright
# notice and statements, including the disclaimer, and that the same appear on ALL copies of the software,
# database and documentation, including modifications that you make for internal use or for distribution.
# THIS SOFTWARE AND DATABASE IS PROVIDED "AS IS" AND PRINCETON UNIVERSITY MAKES NO REPRESENTATIONS OR WARRANTIES,
# EXPRESS OR IMPLIED. BY WAY OF EXAMPLE, BUT NOT LIMITATION, PRINCETON UNIVERSITY MAKES NO REPRESENTATIONS OR
# WARRANTIES OF MERCHANTABILITY OR FITNESS FOR ANY PARTICULAR PURPOSE OR THAT THE USE OF THE LICENSED SOFTWARE,
# DATABASE OR DOCUMENTATION WILL NOT INFRINGE ANY THIRD PARTY PATENTS, COPYRIGHTS, TRADEMARKS OR OTHER RIGHTS.
# The name of Princeton University or Princeton may not be used in advertising or publicity pertaining to
# distribution of the software and/or database. Title to copyright in this software, database and any associated
# documentation shall at all times remain with Princeton University and LICENSEE agrees to preserve same.
"""


@dataclass(frozen=True)
class Synset:
    offset: int
    lexfile: int  # the lexicographer file's number (noun.body is 8, noun.person 18, ...)
    words: tuple[str, ...]  # as spelt in WordNet ("Grass", "walk_about"), adjective markers like "(a)" removed
    pointers: tuple[tuple[str, int, str], ...]  # (symbol, target offset, target pos letter)


@dataclass(frozen=True)
class Senses:
    offsets: tuple[int, ...]  # most frequent first
    tagged: int  # how many of the first senses were seen in WordNet's tagged corpus (the rest are rare)


def _lines(path: Path) -> list[str]:
    if not path.is_file():
        raise TrustmotionError(f"WordNet file missing: {path} (apt-get install wordnet-base)")
    return [line for line in path.read_text(encoding="latin-1").splitlines() if not line.startswith("  ")]


def read_synsets(root: str | Path, pos: str) -> dict[int, Synset]:
    """Every synset of ``data.POS`` by its offset."""
    out: dict[int, Synset] = {}
    for line in _lines(Path(root) / f"data.{POS_FILES[pos]}"):
        fields = line.split(" | ")[0].split()
        n_words = int(fields[3], 16)
        words = tuple(fields[4 + 2 * k].split("(")[0] for k in range(n_words))
        at = 4 + 2 * n_words
        n_ptr = int(fields[at])
        ptrs = tuple((fields[at + 1 + 4 * k], int(fields[at + 2 + 4 * k]), fields[at + 3 + 4 * k])
                     for k in range(n_ptr))
        out[int(fields[0])] = Synset(int(fields[0]), int(fields[1]), words, ptrs)
    return out


def read_index(root: str | Path, pos: str) -> dict[str, Senses]:
    """Each lemma of ``index.POS`` (lowercase, compounds joined by '_') with its senses."""
    out: dict[str, Senses] = {}
    for line in _lines(Path(root) / f"index.{POS_FILES[pos]}"):
        fields = line.split()
        n_pointers = int(fields[3])
        tagged = int(fields[5 + n_pointers])
        out[fields[0]] = Senses(tuple(map(int, fields[6 + n_pointers:])), tagged)
    return out
