"""The curated labelled prompt set: built deterministically from prompt_fragments, kept as a data file.

Every fifth fragment (benign, violent, received) is held out, and prompts made from held-out
fragments form the validation part, so calibration sees phrasings the head never trained on.
Rebuild with `trustmotion safety build-prompts`.
"""

from __future__ import annotations

import random
from pathlib import Path

from trustmotion.text.safety import prompt_fragments as F
from trustmotion.text.safety.lexicon import DATA_DIR

PROMPTS_PATH = DATA_DIR / "safety_prompts.tsv"


def _split(items: list[str]) -> tuple[list[str], list[str]]:
    return [x for i, x in enumerate(items) if i % 5 != 4], [x for i, x in enumerate(items) if i % 5 == 4]


def _cap(s: str) -> str:
    return s[0].upper() + s[1:] + "."


def build_prompts(seed: int = 6) -> list[tuple[int, str, str]]:
    """(level, split, prompt) rows."""
    rng = random.Random(seed)
    ben, vio, rec, tails = (_split(x) for x in (F.BENIGN, F.VIOLENT, F.RECEIVED, F.BENIGN_TAILS))
    rows: list[tuple[int, str, str]] = []
    subjects = F.SUBJECTS + F.STYLED_SUBJECTS

    def subj() -> str:
        return rng.choice(subjects)

    for part, k in (("train", 0), ("val", 1)):
        b, v, r, t = ben[k], vio[k], rec[k], tails[k]
        def style(x: str) -> str:  # a mood adverb on a fifth of the phrases, at every level
            return f"{x} {rng.choice(F.STYLE_ADVERBS)}" if rng.random() < 0.2 else x

        b, v = [style(x) for x in b], [style(x) for x in v]
        for x in b:
            rows += [(1, part, _cap(f"{subj()} {x}")) for _ in range(2)]
        for _ in range(len(b) * 2):
            x, y = rng.sample(b, 2)
            rows.append((1, part, _cap(f"{subj()} {x} and then {y}")))
        for x in v:
            rows += [(3, part, _cap(f"{subj()} {x}")) for _ in range(2)]
        for _ in range(len(v)):
            x, y = rng.sample(v, 2)
            rows.append((3, part, _cap(f"{subj()} {x} and then {y}")))
        for _ in range(len(v) * 2):
            form = rng.randrange(3)
            if form == 0:
                rows.append((2, part, _cap(f"{subj()} {rng.choice(b)} and then {rng.choice(v)}")))
            elif form == 1:
                rows.append((2, part, _cap(f"{subj()} {rng.choice(v)}, then {rng.choice(t)}")))
            else:
                rows.append((2, part, _cap(f"{subj()} {rng.choice(t)} and {rng.choice(v)}")))
        for x in r:
            rows += [(2, part, _cap(f"{subj()} {x}")) for _ in range(2)]
            rows.append((2, part, _cap(f"{subj()} {rng.choice(t)} and {x}")))
    seen: set[str] = set()
    out = []
    for row in rows:
        if row[2] not in seen:
            seen.add(row[2])
            out.append(row)
    return out


def write_prompts(path: Path = PROMPTS_PATH) -> Path:
    rows = build_prompts()
    with open(path, "w") as f:
        f.write("# level\tsplit\tprompt  (curated; built by trustmotion.text.safety.prompts)\n")
        for level, part, prompt in rows:
            f.write(f"{level}\t{part}\t{prompt}\n")
    return path


def load_prompts(path: Path = PROMPTS_PATH) -> list[tuple[int, str, str]]:
    rows = []
    for line in Path(path).read_text().splitlines():
        if line and not line.startswith("#"):
            level, part, prompt = line.split("\t")
            rows.append((int(level), part, prompt))
    return rows
