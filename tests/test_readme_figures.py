"""Every figure of the README's status table is in the place its row names: a section of benchmarks/RESULTS.md
(as `benchmarks/results_md.py` builds it from the stores), a benchmark file, or a test file; the table keeps
to 15 rows; and the README claims no method that the code lacks."""

from __future__ import annotations

import re
import sys

from trustmotion.paths import REPO_ROOT

NUMBER = re.compile(r"(?<![\w.@])\d+(?:\.\d+)?(?:e-?\d+)?")  # not the 3 of R@3


def _has_number(text: str, number: str) -> bool:
    """``number`` as a whole number of ``text`` (0.55 is not in "0.555", 8.9 not in "8.924")."""
    return re.search(rf"(?<![\d.]){re.escape(number)}(?![\d])(?!\.\d)", text) is not None


def _status_rows() -> list[list[str]]:
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    block = text.split("## Status", 1)[1].split("\n## ", 1)[0]
    rows = [[c.strip() for c in ln.strip().strip("|").split("|")] for ln in block.splitlines() if ln.startswith("|")]
    assert rows[0] == ["feature", "figure", "where"]
    return rows[2:]


def _place_text(where: str) -> str | None:
    """The text a row's "where" names, or None for no place (a row that states a figure needs one)."""
    sys.path.insert(0, str(REPO_ROOT))
    from benchmarks.results_md import build, split_sections

    quoted = re.search(r'RESULTS\.md, "(.+)"', where)
    if quoted:
        _, sections = split_sections(build())
        title = quoted.group(1)
        body = sections.get(title)
        if body is None:  # an archived section is a level-3 heading inside the archive's section: only its part
            archive = next((b for t, b in sections.items() if t.startswith("Archive")), "")
            assert f"### {title}\n" in archive, f"no RESULTS.md section {title!r}"
            body = archive.split(f"### {title}\n", 1)[1].split("\n### ", 1)[0]
        return body
    path = re.search(r"`([\w/.-]+\.(?:py|md))`|\(([\w/.-]+\.md)\)", where)
    if path:
        return (REPO_ROOT / (path.group(1) or path.group(2))).read_text(encoding="utf-8")
    return None


def test_status_figures_are_in_the_places_their_rows_name():
    rows = _status_rows()
    assert 1 <= len(rows) <= 15
    for feature, figure, where in rows:
        numbers = NUMBER.findall(figure)
        text = _place_text(where)
        if not numbers:
            continue
        assert text is not None, f"{feature}: figures {numbers} but no place"
        missing = [n for n in numbers if not _has_number(text, n)]
        assert not missing, f"{feature}: {missing} not in {where}"


def test_readme_claims_no_unimplemented_method():
    """Every sentence or table row of the README that names a method the code lacks says it is not implemented."""
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    rows = [ln for ln in text.splitlines() if ln.startswith("|")]
    prose = "\n".join(ln for ln in text.splitlines() if not ln.startswith("|"))
    paragraphs = [" ".join(p.split()) for p in re.split(r"\n\s*\n", prose)]
    sentences = [s for p in paragraphs for s in re.split(r"(?<=[.;])\s+", p)]
    for method in ("SoPo", "SATO", "SafeMo"):
        if (REPO_ROOT / "src" / "trustmotion" / "methods" / f"{method.lower()}.py").is_file():
            continue
        for unit in [*sentences, *rows]:  # a table row is one unit: its status cell may say it
            if method in unit:
                assert "not implemented" in unit, f"the README names {method} without 'not implemented': {unit!r}"


def test_the_number_match_is_whole():
    assert _has_number("R@3 0.555 ± 0.009", "0.555") and not _has_number("R@3 0.555", "0.55")
    assert not _has_number("FID 8.924", "8.9") and _has_number("1e-5 m", "1e-5")
