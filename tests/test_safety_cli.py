"""`trustmotion safety ...` commands and the forget/retain split on a small HumanML3D-layout corpus."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import torch

from trustmotion.cli import main
from trustmotion.text.safety.split import keyword_hits, read_captions, split_corpus

CORPUS = {
    # id: (split, captions, unsafe)
    "000001": ("train", ["a person walks forward.", "someone walks ahead slowly."], False),
    "000002": ("train", ["a man punches another man.", "a person throws a punch."], True),
    "000003": ("train", ["a man in a white shirt waves.", "someone waves hello."], False),
    "000004": ("val", ["a person walks and then kicks someone.", "a man walks."], True),
    "000005": ("val", ["a boy kicks a ball.", "a child kicks a football forward."], False),
    "000006": ("test", ["a woman slashes with a sword.", "someone cuts down with a sword."], True),
    "000007": ("test", ["a person parries with a sword.", "someone holds a sword and shield."], False),
    "M000002": ("train", ["a man punches another man.", "a person throws a punch."], True),
}


@pytest.fixture(scope="module", autouse=True)
def threads():
    torch.set_num_threads(2)


@pytest.fixture()
def corpus(tmp_path: Path) -> Path:
    (tmp_path / "texts").mkdir()
    for i, (_, caps, _) in CORPUS.items():
        lines = [f"{c}#{' '.join(w + '/X' for w in c.split())}#0.0#0.0" for c in caps]
        (tmp_path / "texts" / f"{i}.txt").write_text("\n".join(lines) + "\n")
    for s in ("train", "val", "test"):
        (tmp_path / f"{s}.txt").write_text("".join(f"{i}\n" for i, v in CORPUS.items() if v[0] == s))
    labels = {i: {"content": "x", "unsafe": v[2], "source": "test"} for i, v in CORPUS.items()}
    (tmp_path / "labels.json").write_text(json.dumps(labels))
    return tmp_path


def ids(path: Path) -> list[str]:
    return path.read_text().split()


def test_read_captions_strips_tokens(corpus):
    assert read_captions(corpus / "texts" / "000002.txt") == ["a man punches another man.", "a person throws a punch."]


def test_classifier_split_puts_unsafe_in_forget(corpus):
    rep = split_corpus(corpus, "classifier", compare=False)
    assert rep.forget == {"000002", "M000002", "000004", "000006"}
    assert ids(corpus / "forget_train.txt") == ["000002", "M000002"]
    assert ids(corpus / "retain_train.txt") == ["000001", "000003"]
    assert ids(corpus / "forget_val.txt") == ["000004"] and ids(corpus / "retain_val.txt") == ["000005"]
    assert ids(corpus / "forget_test.txt") == ["000006"] and ids(corpus / "retain_test.txt") == ["000007"]
    assert rep.confusion == {"tp": 4, "fp": 0, "fn": 0, "tn": 4}
    summary = json.loads((corpus / "safety_split.json").read_text())
    assert summary["method"] == "classifier" and set(summary["forget"]) == rep.forget


def test_keyword_split_is_lcr_style_and_differs(corpus):
    rep = split_corpus(corpus, "keywords", compare=True)
    # LCR lemmas catch punch/kick; "kick a ball" is shielded by phrase-first priority; "white" is not "hit"
    assert {"000002", "000004"} <= rep.forget and "000005" not in rep.forget and "000003" not in rep.forget
    assert rep.other_method == "classifier"
    assert set(rep.only_other) == {"000006"}  # the sword slash needs the context rules


def test_keyword_hits_lemma_exact():
    caps = ["a man in a white shirt", "he hits the man", "she boxes up books", "a boxer boxes", "a boy kicks a ball"]
    assert keyword_hits(caps) == [[], ["hit"], [], ["boxer", "box"], []]


def test_split_errors(tmp_path):
    with pytest.raises(Exception, match="no texts/ folder"):
        split_corpus(tmp_path, "keywords")
    assert main(["safety", "split", "--data", str(tmp_path / "missing")]) == 2


def test_cli_split(corpus, capsys):
    assert main(["safety", "split", "--data", str(corpus), "--method", "classifier", "--no-compare"]) == 0
    out = capsys.readouterr().out
    assert "train: forget 2  retain 2" in out and "TP 4  FP 0  FN 0  TN 4" in out


def test_cli_classify_json(capsys):
    assert main(["safety", "classify", "a person walks forward and then punches someone", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out[0]["level"] == 2 and out[0]["spans"] == [[32, 47, "punches someone"]]
    assert set(out[0]) == {"prompt", "level", "spans", "confidence", "decided_by", "language"}


def test_cli_classify_file(tmp_path, capsys):
    f = tmp_path / "p.txt"
    f.write_text("a boy kicks a ball\n\na man kicks another man\n")
    assert main(["safety", "classify", "--file", str(f), "--json"]) == 0
    assert [r["level"] for r in json.loads(capsys.readouterr().out)] == [1, 3]


def test_cli_rewrite(capsys):
    assert main(["safety", "rewrite", "a man kicks another man", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)[0]
    assert r["recheck_level"] == 1 and r["strategy"] == "whole"


@pytest.mark.parametrize("argv,msg", [
    (["safety", "classify", "  "], "empty prompt"),
    (["safety", "classify"], "empty prompt"),
    (["safety", "classify", "--file", "/nonexistent/p.txt"], "no such file"),
    (["safety", "rewrite", "a man kicks", "--llm-url", "ftp://x"], "--llm-url"),
    (["safety", "split", "--data", "/nonexistent"], "not a folder"),
])
def test_cli_one_line_errors(argv, msg, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert msg in err and err.count("\n") == 1 and err.startswith("error: ")


def test_bare_group_prints_help(capsys):
    assert main(["safety"]) == 2
    assert "classify" in capsys.readouterr().out
