"""benchmarks/content.py's report from a store: overall and per-content accuracy, and the confusion matrix."""

from __future__ import annotations

from benchmarks.content import report


def test_report_counts_what_the_store_holds():
    clips = [{"id": "a", "content": "walk", "top3": ["walk", "run", "bow"]},
             {"id": "b", "content": "walk", "top3": ["run", "walk", "bow"]},
             {"id": "c", "content": "bow", "top3": ["bow", "walk", "run"]},
             {"id": "d", "content": "bow", "top3": ["run", "walk", "kick"]}]  # fmt: skip
    text = report({"judge": "x/judge.safetensors", "labels": ["bow", "kick", "run", "walk"],
                   "splits": {"test": clips}})  # fmt: skip
    assert "| test | 4 | 50.0% | 75.0% |" in text
    assert "| walk | 2 | 50.0% | 100.0% | run ×1 |" in text and "| bow | 2 | 50.0% | 50.0% | run ×1 |" in text
    # rows: the clip's content (most clips first, then by name); columns: those, then contents only judged
    assert "| content | bow | walk | run |" in text
    assert "| bow | 1 | 0 | 1 |" in text and "| walk | 0 | 1 | 1 |" in text
