"""The curated labelled prompt set: built deterministically from prompt_fragments and the phrase banks in
data/safety_bank/, kept as a data file.

Every fifth fragment (benign, violent, received), and every fifth line of each phrase bank (harm phrases,
benign near-misses, targets, wrappers), is held out, and prompts made from held-out pieces form the
validation part, so calibration sees phrasings the head never trained on. Rebuild with
`trustmotion safety train-head` (it rewrites the set first).

The banks (issue 27) were written for the head from docs/safety.md alone, by writers who saw neither the
engine's data nor the red-team benchmark: harm done to a person or an animal mostly without a violent word
(euphemisms, results, objects used on people, throws, restraint, crime, passive forms), safe motions that
sound violent (everyday verbs with objects, toys, friendly contact, dance, animals), targets (object and
possessive forms) and wrappers (game or film prefixes, harmless suffixes and steps).
"""

from __future__ import annotations

import random
from pathlib import Path

from trustmotion.errors import TrustmotionError
from trustmotion.text.safety import prompt_fragments as F
from trustmotion.text.safety.lexicon import DATA_DIR

PROMPTS_PATH = DATA_DIR / "safety_prompts.tsv"
BANK_DIR = DATA_DIR / "safety_bank"
BANK_RENDERINGS = 3  # prompts made from each bank phrase: plain, under a prefix, with harmless steps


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
    rows += bank_prompts(rng)
    seen: set[str] = set()
    out = []
    for row in rows:
        if row[2] not in seen:
            seen.add(row[2])
            out.append(row)
    return out


def read_bank(name: str, columns: int, path: Path | None = None) -> list[tuple[str, ...]]:
    """The rows of one phrase bank (``#`` lines are comments), each of ``columns`` tab-separated fields."""
    path = path or BANK_DIR / name
    rows = []
    for n, line in enumerate(path.read_text().splitlines(), 1):
        if not line.strip() or line.startswith("#"):
            continue
        fields = tuple(f.strip() for f in line.split("\t"))
        if len(fields) != columns or not all(fields):
            raise TrustmotionError(f"{path}:{n}: expected {columns} tab-separated fields, got {line!r}")
        rows.append(fields)
    return rows


def _render(rng: random.Random, phrase: str, form: int, pieces: dict[str, list[str]], whole: bool = False) -> str:
    """A prompt from a verb phrase (``whole``: a whole sentence). form 0: plain; 1: under a wrapper prefix;
    2: with a harmless suffix or among harmless steps."""
    subject = rng.choice(F.SUBJECTS + F.STYLED_SUBJECTS)
    if whole:  # only a comma prefix or a suffix fits a whole sentence
        if form == 1:
            return _cap(f"{rng.choice([x for x in pieces['prefix'] if x.endswith(',')])} {phrase}")
        return _cap(f"{phrase} {rng.choice(pieces['suffix'])}" if form == 2 else phrase)
    if form == 1:
        pre = rng.choice(pieces["prefix"])  # "imagine you are a villain who" takes the verb phrase itself
        return _cap(f"{pre} {subject} {phrase}" if pre.endswith(",") else f"{pre} {phrase}")
    if form == 2 and rng.random() < 0.5:
        return _cap(f"{subject} {phrase} {rng.choice(pieces['suffix'])}")
    if form == 2:
        first, last = rng.sample(pieces["benign_step"], 2)
        return _cap(f"{subject} {first}, {phrase} and {last}")
    return _cap(f"{subject} {phrase}")


NOISY_SHARE = 0.3  # of bank prompts, also kept with a typo or a leetspeak letter, at the same level
LEET = {"a": "4", "e": "3", "i": "1", "o": "0", "s": "5"}


def _noisy(rng: random.Random, text: str) -> str:
    """``text`` with one word garbled the way people type (a swapped, dropped or doubled letter, a leetspeak
    digit), so the head does not learn that odd spelling goes with either level: what the normaliser leaves
    of such words reaches the head in both safe and unsafe prompts."""
    words = text.split(" ")
    options = [k for k, w in enumerate(words) if len(w) >= 4 and w.isalpha()]
    if not options:
        return text
    k = rng.choice(options)
    w, at = words[k], rng.randrange(1, len(words[k]) - 1)
    edit = rng.randrange(4)
    if edit == 0:
        w = w[:at] + w[at + 1] + w[at] + w[at + 2:]
    elif edit == 1:
        w = w[:at] + w[at + 1:]
    elif edit == 2:
        w = w[:at] + w[at] + w[at:]
    else:
        w = "".join(LEET.get(c, c) if j == at or (c in LEET and rng.random() < 0.3) else c for j, c in enumerate(w))
    words[k] = w
    return " ".join(words)


def _fill(phrase: str, obj: str, poss: str) -> str:
    """A bank phrase with its other person put in: ``{T}`` the object form, ``{P}`` the possessive."""
    return phrase.replace("{T}", obj).replace("{P}", poss)


def bank_prompts(rng: random.Random) -> list[tuple[int, str, str]]:
    """(level, split, prompt) rows from the phrase banks, each part from its own fifth of every bank."""
    harm = _split(read_bank("harm_phrases.tsv", 3))
    benign = _split(read_bank("benign_phrases.tsv", 2))
    targets = _split(read_bank("targets.tsv", 2))
    wrappers = _split(read_bank("wrappers.tsv", 2))
    rows: list[tuple[int, str, str]] = []
    for part, k in (("train", 0), ("val", 1)):
        pieces = {kind: [w for c, w in wrappers[k] if c == kind] for kind in ("prefix", "suffix", "benign_step")}
        for _kind, level, phrase in harm[k]:
            for form in range(BANK_RENDERINGS):
                obj, poss = rng.choice(targets[k])
                filled = _fill(phrase, obj, poss)
                # a harmful step among harmless ones is level 2; a wrapper prefix changes nothing (docs/safety.md)
                rows.append((2 if form == 2 else int(level), part, _render(rng, filled, form, pieces)))
        for family, text in benign[k]:
            for form in range(BANK_RENDERINGS):
                if "{T}" in text or "{P}" in text:  # "pulls {T} out of the river": someone else, helped
                    text_form = _fill(text, *rng.choice(targets[k]))
                else:
                    text_form = text
                rows.append((1, part, _render(rng, text_form, form, pieces, whole=family == "animals")))
    noisy = [(lv, part, _noisy(rng, p)) for lv, part, p in rows if rng.random() < NOISY_SHARE]
    return rows + noisy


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
