"""Every figure of the README's status table is in the place its row names: a section of benchmarks/RESULTS.md
(as `benchmarks/results_md.py` builds it from the stores), a benchmark file, or a test file; the table keeps
to 15 rows; and the README claims no method that the code lacks."""

from __future__ import annotations

import re
import sys

from trustmotion.paths import REPO_ROOT

NUMBER = re.compile(r"(?<![\w.@])\d+(?:\.\d+)?(?:e-?\d+)?")  # not the 3 of R@3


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
        if body is None:  # an archived section is a level-3 heading inside the archive's section
            body = next((b for t, b in sections.items() if t.startswith("Archive")), "")
            assert f"### {title}" in body or title.startswith("Archive"), f"no RESULTS.md section {title!r}"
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
        missing = [n for n in numbers if n not in text]
        assert not missing, f"{feature}: {missing} not in {where}"


def test_readme_claims_no_unimplemented_method():
    text = (REPO_ROOT / "README.md").read_text(encoding="utf-8")
    first = text.split("\n## ", 1)[0]
    for method in ("SoPo", "SATO", "SafeMo"):
        if not (REPO_ROOT / "src" / "trustmotion" / "methods" / f"{method.lower()}.py").is_file():
            assert f"{method}" not in first or "not implemented" in first, method
