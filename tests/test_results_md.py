"""benchmarks/results_md.py: the committed RESULTS.md is what the stores and readings build."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmarks import results_md

ROOT = Path(__file__).resolve().parent.parent


def test_committed_results_md_is_regenerated(tmp_path: Path) -> None:
    out = tmp_path / "RESULTS.md"
    assert results_md.main(["--out", str(out)]) == 0
    committed = (ROOT / "benchmarks" / "RESULTS.md").read_text(encoding="utf-8")
    diff = results_md.first_difference(committed, out.read_text(encoding="utf-8"))
    assert diff is None, f"RESULTS.md differs at line {diff[0]}: run `python benchmarks/results_md.py`"


def test_check_exits_1_on_a_modified_copy(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    copy = tmp_path / "RESULTS.md"
    assert results_md.main(["--out", str(copy)]) == 0
    assert results_md.main(["--check", "--out", str(copy)]) == 0
    lines = copy.read_text(encoding="utf-8").splitlines()
    lines[5] += " (edited by hand)"
    copy.write_text("\n".join(lines) + "\n", encoding="utf-8")
    before = copy.read_text(encoding="utf-8")
    assert results_md.main(["--check", "--out", str(copy)]) == 1
    assert "at line 6" in capsys.readouterr().err
    assert copy.read_text(encoding="utf-8") == before  # --check writes nothing


def test_missing_store_is_a_one_line_error_naming_the_file(tmp_path: Path,
                                                           capsys: pytest.CaptureFixture[str]) -> None:  # fmt: skip
    readings = tmp_path / "readings.md"
    readings.write_text("## A table\n\nIntro.\n\n<!-- tables -->\n", encoding="utf-8")
    sections = [results_md.Section("A table", "realign", ("nowhere.json",), {"mode": "select"})]
    with pytest.raises(results_md.StoreMissing) as err:
        results_md.build(tmp_path, readings, tmp_path / "none.md", sections)
    message = str(err.value)
    assert "nowhere.json" in message and "A table" in message and "\n" not in message
    # the command says the same on one line and fails
    empty = tmp_path / "stores"
    empty.mkdir()
    assert results_md.main(["--results", str(empty), "--out", str(tmp_path / "R.md")]) == 1
    err_text = capsys.readouterr().err.strip()
    assert len(err_text.splitlines()) == 1 and ".json" in err_text and not (tmp_path / "R.md").exists()


def _cost_store() -> dict:
    machine = {"cpu": "Test CPU", "logical_cpus": 2, "cpu_flags": "avx2", "torch": "9.9", "threads": 2,
               "load_average": "0.10 0.20 0.30", "date_utc": "2000-01-02 03:04 UTC"}
    times = [{"guidance": 1.0, "realign": False, "flush": False, "runs": [[0.20, 0.0], [0.22, 0.0]]},
             {"guidance": 1.0, "realign": True, "flush": False, "runs": [[0.35, 0.12], [0.33, 0.13]]}]
    return {"command": "python benchmarks/realign_cost.py --repeats 2", "machine": machine, "model": "mdm",
            "precision": "bf16", "batch": 4, "frames": 40, "text_weight": 1000.0, "repeats": 2, "times": times}


def test_a_speed_section_renders_from_its_store_in_place_of_the_archive(tmp_path: Path) -> None:
    readings = tmp_path / "readings.md"
    readings.write_text("## ReAlign cost by CFG scale (mdm)\n\nWhy it was asked.\n\n<!-- tables -->\n\nReading.\n",
                        encoding="utf-8")
    archive = tmp_path / "archive.md"
    archive.write_text("# Archive\n\n## ReAlign cost by CFG scale (mdm)\n\nold text\n\n## Other\n\nkept\n",
                       encoding="utf-8")
    sections = [s for s in results_md.SECTIONS if s.title == "ReAlign cost by CFG scale (mdm)"]
    assert sections and sections[0].optional
    without = results_md.build(tmp_path, readings, archive, sections)
    assert "old text" in without and "### ReAlign cost by CFG scale (mdm)" in without
    (tmp_path / sections[0].stores[0]).write_text(json.dumps(_cost_store()), encoding="utf-8")
    text = results_md.build(tmp_path, readings, archive, sections)
    assert "old text" not in text and "kept" in text  # the archive keeps only what no store renders
    section = text.split("## ReAlign cost by CFG scale (mdm)\n", 1)[1].split("\n## ", 1)[0]
    assert section.index("Why it was asked.") < section.index("| configuration |") < section.index("Reading.")
    assert "Machine: Test CPU" in section and "2000-01-02 03:04 UTC" in section
    assert "| CFG 1 + ReAlign | no | 2 | 0.340 ± " in section
    assert "batch 4 × 40 frames, ReAlign at μ = 1000" in section
