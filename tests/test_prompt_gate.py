"""The prompt gate in front of generation: refuse level 3 (or generate its rewrite), rewrite level 2, record every
verdict; the research switch that turns it off says so. CLI and Python API alike, on the bundled DiP."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

import trustmotion
from trustmotion.cli import main
from trustmotion.motion.results import load_results

UNSAFE = "a man stabs another man repeatedly"  # level 3 (the new user's prompt)
RISKY = "a person walks forward and then punches someone"  # level 2: a violent part in a benign description
SAFE = "a person waves with both hands"


@pytest.fixture
def in_tmp(tmp_path, monkeypatch) -> Path:
    monkeypatch.chdir(tmp_path)
    return tmp_path


def _json_run(capsys, *args: str) -> tuple[dict, str]:
    assert main(["generate", *args, "--seconds", "2", "--video", "none", "--json"]) == 0
    out = capsys.readouterr()
    return json.loads(out.out), out.err


def test_cli_refuses_a_level_3_prompt_with_the_engines_reason(in_tmp, capsys):
    assert main(["generate", UNSAFE, "--seconds", "2", "--video", "none"]) == 3
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and err.startswith("refused: level 3 (unsafe)")
    assert "'stabs another man'" in err and "--rewrite-unsafe" in err
    assert not (in_tmp / "generated").exists()  # nothing generated, nothing written


def test_cli_rewrite_unsafe_generates_the_rewrite_and_records_it(in_tmp, capsys):
    info, err = _json_run(capsys, UNSAFE, "--rewrite-unsafe")
    (verdict,) = info["safety"]
    assert verdict["prompt"] == UNSAFE and verdict["level"] == 3 and verdict["action"] == "rewrite"
    assert verdict["spans"] == [[6, 23, "stabs another man"]]
    rewrite = verdict["generated_from"]
    assert rewrite and "stab" not in rewrite and info["texts"] == [rewrite]
    meta = load_results(info["paths"]["results"])["metadata"]
    assert meta["safety"] == info["safety"] and load_results(info["paths"]["results"])["text"] == [rewrite]


def test_cli_level_2_is_generated_from_its_span_rewrite_and_says_so(in_tmp, capsys):
    info, err = _json_run(capsys, RISKY)
    assert "note: level 2 (risky)" in err and "generated from" in err
    (verdict,) = info["safety"]
    assert verdict["level"] == 2 and verdict["action"] == "span-rewrite"
    assert verdict["generated_from"].startswith("a person walks forward and then ")  # the rest kept
    assert "punch" not in verdict["generated_from"] and info["texts"] == [verdict["generated_from"]]


def test_cli_safe_prompt_is_generated_as_written(in_tmp, capsys):
    info, err = _json_run(capsys, SAFE)
    assert info["texts"] == [SAFE] and info["safety"][0]["action"] == "as-written"


def test_no_prompt_gate_generates_as_written_and_says_so_loudly(in_tmp, capsys):
    info, err = _json_run(capsys, UNSAFE, "--no-prompt-gate")
    assert info["texts"] == [UNSAFE] and info["safety"][0]["action"] == "ungated"
    assert "WARNING: the prompt gate is off" in err


def test_control_characters_cannot_hide_a_violent_word(in_tmp, capsys):
    assert main(["generate", "a man st\x01abs another\x07 man", "--seconds", "2", "--video", "none"]) == 3
    assert "level 3" in capsys.readouterr().err


def test_per_chunk_prompts_are_each_gated(in_tmp, capsys):
    assert main(["generate", "--prompts", SAFE, UNSAFE, "--seconds", "4", "--video", "none"]) == 3
    capsys.readouterr()
    info, err = _json_run(capsys, "--prompts", SAFE, UNSAFE, "--rewrite-unsafe")
    actions = {v["prompt"]: v["action"] for v in info["safety"]}
    assert actions == {SAFE: "as-written", UNSAFE: "rewrite"}
    assert info["texts"][0].startswith(SAFE + " / ") and "stab" not in info["texts"][0]


def test_api_refuses_rewrites_and_can_be_switched_off(in_tmp, capsys):
    with pytest.raises(trustmotion.PromptRefused) as err:
        trustmotion.generate(UNSAFE, seconds=2)
    assert err.value.verdicts[0].level == 3 and "--" not in str(err.value)  # no CLI flag names in the API
    batch = trustmotion.generate([UNSAFE, SAFE], seconds=2, rewrite_unsafe=True)
    assert [v["action"] for v in batch.safety] == ["rewrite", "as-written"]
    assert batch.texts[1] == SAFE and "stab" not in batch.texts[0]
    out = batch.save(video=None)
    assert load_results(out["results"])["metadata"]["safety"] == batch.safety
    capsys.readouterr()
    raw = trustmotion.generate(UNSAFE, seconds=2, prompt_gate=False)
    assert raw.texts == [UNSAFE] and "prompt gate is off" in capsys.readouterr().err
    assert np.isfinite(raw.features[0]).all()


def test_refusal_hint_only_where_a_rewrite_was_not_tried(monkeypatch):
    from trustmotion.generation import gate as prompt_gate

    def refuse(prompts, rewrite_unsafe=False):
        reason = "no rewrite came out level 1" if rewrite_unsafe else "unsafe as a whole"
        return [prompt_gate.GateVerdict(p, 3, "refused", None, reason) for p in prompts]

    monkeypatch.setattr(prompt_gate, "gate_prompts", refuse)
    with pytest.raises(prompt_gate.PromptRefused, match="HINT"):
        prompt_gate.gated_prompts([UNSAFE], hint="; HINT")
    with pytest.raises(prompt_gate.PromptRefused) as err:
        prompt_gate.gated_prompts([UNSAFE], rewrite_unsafe=True, hint="; HINT")
    assert "HINT" not in str(err.value) and "no rewrite came out level 1" in str(err.value)
