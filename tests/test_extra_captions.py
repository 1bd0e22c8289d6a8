"""Extra captions by content (issue 26 §3): the bank file, KIT-ML labelling, and how training draws from them."""

import json
from pathlib import Path

import numpy as np
import pytest
import torch

from tests.test_train_corpus import write_corpus
from trustmotion.cli import main as cli_main
from trustmotion.data.extra_captions import kit_caption_bank, read_extra_captions, write_extra_captions
from trustmotion.errors import TrustmotionError
from trustmotion.train.dataset import MotionWindows, TextBank
from trustmotion.train.loop import build_corpus_datasets
from trustmotion.train.synthetic import HashTextEncoder, statistics, synthetic_samples

torch.set_num_threads(1)


def test_bank_file_round_trip_and_errors(tmp_path: Path) -> None:
    bank = {"walk": ["A human walks forwards.", "someone strolls"], "bow": ["a man bows deeply"]}
    assert read_extra_captions(write_extra_captions(tmp_path / "b.tsv", bank)) == bank
    (tmp_path / "bad.tsv").write_text("walk a caption without a tab\n")
    with pytest.raises(TrustmotionError, match=r"bad.tsv:1: expected 'content<TAB>caption'"):
        read_extra_captions(tmp_path / "bad.tsv")
    (tmp_path / "empty.tsv").write_text("# nothing\n")
    with pytest.raises(TrustmotionError, match="holds no captions"):
        read_extra_captions(tmp_path / "empty.tsv")
    with pytest.raises(TrustmotionError, match="cannot read extra captions"):
        read_extra_captions(tmp_path / "missing.tsv")


def _windows(extra=None, prob=0.0):
    samples = synthetic_samples(3, length=64)
    mean, std = statistics(samples)
    return MotionWindows(samples, mean, std, mode="dip", text=TextBank(HashTextEncoder()), extra=extra,
                         extra_prob=prob)


def _draws(ds, n=400, seed=0):
    rng = np.random.default_rng(seed)
    return [ds.item(i % len(ds), rng) for i in range(n)]


def test_without_extras_the_draws_are_unchanged() -> None:
    # an empty bank or probability 0 adds no random draw: batches stay those of a run without the feature
    base = _draws(_windows())
    for ds in (_windows(extra=[[], [], []], prob=0.5), _windows(extra=[["x"], ["y"], ["z"]], prob=0.0)):
        other = _draws(ds)
        assert [b["caption"] for b in base] == [o["caption"] for o in other]
        assert all(np.array_equal(b["frames"], o["frames"]) for b, o in zip(base, other, strict=True))


def test_extras_are_drawn_at_their_probability_and_only_for_their_sample() -> None:
    ds = _windows(extra=[["first extra", "second extra"], [], ["third extra"]], prob=0.5)
    draws = _draws(ds, n=3000)
    own = {ds.items[k][0]: set(ds.items[k][2]) for k in range(3)}
    allowed = {ds.items[0][0]: {"first extra", "second extra"}, ds.items[1][0]: set(),
               ds.items[2][0]: {"third extra"}}
    for d in draws:
        assert d["caption"] in own[d["id"]] | allowed[d["id"]]
    share0 = np.mean([d["caption"] in allowed[ds.items[0][0]] for d in draws if d["id"] == ds.items[0][0]])
    assert 0.45 < share0 < 0.55  # 1000 draws at p = 0.5
    assert not any(d["caption"].endswith("extra") for d in draws if d["id"] == ds.items[1][0])
    assert "third extra" in ds.captions  # the text cache sees the extras too
    with pytest.raises(TrustmotionError, match="probability must be in"):
        _windows(extra=[[], [], []], prob=1.5)
    with pytest.raises(TrustmotionError, match="3 samples"):
        _windows(extra=[[]], prob=0.5)


def test_corpus_datasets_take_the_bank_by_content_label(tmp_path: Path) -> None:
    samples = write_corpus(tmp_path / "corpus")
    labels = {s.id: {"content": "walk" if k % 2 == 0 else "bow"} for k, s in enumerate(samples)}
    (tmp_path / "corpus" / "labels.json").write_text(json.dumps(labels))
    bank = write_extra_captions(tmp_path / "bank.tsv", {"walk": ["a human strolls ahead"]})
    config = {"model": {"arch": "dip", "d_model": 16, "layers": 1, "heads": 2, "ff": 32},
              "captions": {"extra": str(bank), "prob": 0.25}}
    train_set, val_set = build_corpus_datasets(config, tmp_path / "corpus", encode=HashTextEncoder())
    assert train_set.extra == [["a human strolls ahead"], [], ["a human strolls ahead"], []]
    assert train_set.extra_prob == 0.25 and val_set.extra == [[], []]  # val keeps the corpus' own captions
    other = write_extra_captions(tmp_path / "other.tsv", {"kick": ["a kick"]})
    with pytest.raises(TrustmotionError, match="no content of"):
        build_corpus_datasets({**config, "captions": {"extra": str(other)}}, tmp_path / "corpus",
                              encode=HashTextEncoder())


def test_kit_bank_labels_real_captions_and_honours_exclusions(kit: Path) -> None:
    from benchmarks.wording import kit_texts

    first = kit_texts(kit)["00001_0"]  # KIT-ML's first caption, a walk of a train motion (read, not quoted)
    bank = kit_caption_bank(kit)
    texts = {t for v in bank.values() for t in v}
    assert first in bank["walk"]
    assert {"walk", "run", "walk-back", "kick"} <= set(bank)
    assert all(len(v) == len(set(v)) for v in bank.values()) and len(texts) == sum(len(v) for v in bank.values())
    test_ids = set((kit / "splits" / "test.txt").read_text().split())
    ann = json.loads((kit / "annotations.json").read_text())
    test_texts = {a["text"].strip() for k in test_ids if not k.startswith("M") for a in ann[k]["annotations"]}
    assert not (texts & test_texts) - {t for k in ann if k not in test_ids for t in
                                       (a["text"].strip() for a in ann[k]["annotations"])}
    without = kit_caption_bank(kit, exclude={"00001_0"})
    assert first not in without["walk"]
    without_text = kit_caption_bank(kit, exclude={first.lower().rstrip(".")})
    assert first not in without_text["walk"]


def test_with_several_a_caption_without_a_side_goes_to_every_content_it_accepts(kit: Path) -> None:
    from trustmotion.data.caption_rule import propose

    one, several = kit_caption_bank(kit), kit_caption_bank(kit, several=True)
    assert all(set(texts) <= set(several[c]) for c, texts in one.items())  # the single-content captions stay
    multi = {t: propose(t)[1] for texts in several.values() for t in texts if len(propose(t)[1]) > 1}
    assert multi, "the KIT-ML train captions have captions the rule gives several contents"
    for text, contents in multi.items():
        assert all(text in several[c] for c in contents), (text, contents)
    turns = {c for cs in multi.values() for c in cs if c.startswith("turn-")}
    assert turns == {"turn-left", "turn-right"} and not turns & set(one)  # turns on the spot had no caption before
    assert all(len(v) == len(set(v)) for v in several.values())


def test_cli_writes_a_bank_and_refuses_to_overwrite(kit: Path, tmp_path: Path, capsys) -> None:
    from benchmarks.wording import kit_texts

    first = kit_texts(kit)["00001_0"]
    out = tmp_path / "kit.tsv"
    ex = tmp_path / "ex.tsv"
    ex.write_text("id\tx\nkit-00001_0\tz\n")
    assert cli_main(["data", "kit-captions", "--kit", str(kit), "--exclude", str(ex), "--out", str(out)]) == 0
    bank = read_extra_captions(out)
    assert first not in bank["walk"] and "wrote" in capsys.readouterr().out
    assert cli_main(["data", "kit-captions", "--kit", str(kit), "--out", str(out)]) != 0
    assert "exists" in capsys.readouterr().err


def test_a_run_resumes_only_with_the_bank_it_was_trained_with(tmp_path: Path) -> None:
    from tests.test_train_loop import DIP_TINY
    from trustmotion.train.loop import TrainConfig, train

    samples = synthetic_samples(3, length=64)
    mean, std = statistics(samples)
    ds = MotionWindows(samples, mean, std, mode="dip", text=TextBank(HashTextEncoder()),
                       extra=[["x extra"], [], []], extra_prob=0.5)
    cfg = TrainConfig(steps=4, batch_size=2, lr=1e-3, warmup_steps=1, log_every=1, ckpt_every=2, progress=False)
    with_bank = {"model": DIP_TINY, "diffusion": {"num_steps": 100},
                 "captions": {"extra": "bank.tsv", "sha256": "ab" * 32, "prob": 0.5}}
    train(with_bank, ds, tmp_path / "run", cfg=TrainConfig(**{**cfg.__dict__, "steps": 2}))
    without = {k: v for k, v in with_bank.items() if k != "captions"}
    with pytest.raises(TrustmotionError, match="was trained with extra captions bank.tsv"):
        train(without, ds, tmp_path / "run", cfg=cfg)
    other = {**with_bank, "captions": {**with_bank["captions"], "sha256": "cd" * 32}}
    with pytest.raises(TrustmotionError, match="the same bank"):
        train(other, ds, tmp_path / "run", cfg=cfg)
    moved = {**with_bank, "captions": {**with_bank["captions"], "extra": "elsewhere/bank.tsv"}}
    assert train(moved, ds, tmp_path / "run", cfg=cfg)["step"] == 4  # the same bytes under another path


def test_paraphrases_cover_every_corpus_content_with_the_sides_kept(tmp_path: Path, capsys) -> None:
    from trustmotion.data.captions import load_phrase_bank
    from trustmotion.data.extra_captions import paraphrase_bank

    corpus_contents = set(load_phrase_bank("bandai")["contents"]) | {
        e["content"] for e in load_phrase_bank("extras").values()}
    bank = paraphrase_bank(per_content=50)
    assert set(bank) <= corpus_contents, set(bank) - corpus_contents  # a misspelt content would train nothing
    # long dances: only in the full corpus build; standing idle has no other wording worth training
    assert corpus_contents - set(bank) <= {"dance-long", "idle"}
    for content, captions in bank.items():
        assert len(captions) == 50 and len({c.lower() for c in captions}) == 50, content
        words = {w.strip(".,").lower() for c in captions for w in c.split()}
        if "left" in content:
            assert "left" in words and "right" not in words, content
        if "right" in content:
            assert "right" in words and "left" not in words, content
    # every candidate once: each -right twin is its -left content mirrored, caption for caption
    from trustmotion.data.captions import swap_left_right

    whole = paraphrase_bank(per_content=10**6)
    for left in (c for c in whole if c.endswith("-left") or "-left-" in c):
        assert {swap_left_right(c) for c in whole[left.replace("left", "right")]} == set(whole[left]), left
    assert "A human is sidestepping to the left." in whole["walk-left"]  # the frames vary the construction
    assert "A person performs a cartwheel." in whole["cartwheel"]
    assert paraphrase_bank(per_content=50) == bank
    assert paraphrase_bank(per_content=50, seed=1) != bank
    with pytest.raises(TrustmotionError, match="at least 1"):
        paraphrase_bank(per_content=0)

    out = tmp_path / "para.tsv"
    assert cli_main(["data", "paraphrases", "--per-content", "20", "--out", str(out)]) == 0
    assert read_extra_captions(out) == paraphrase_bank(per_content=20)
    assert "wrote" in capsys.readouterr().out
    assert cli_main(["data", "paraphrases", "--out", str(out)]) != 0
    assert "exists" in capsys.readouterr().err


@pytest.mark.parametrize(("forms", "message"), [
    ("{does: does a cartwheel}", "must be a list"),  # a scalar would be read letter by letter
    ("{dose: [does a cartwheel]}", "no frames for form 'dose'"),
    ("{}", "needs phrases"),
])
def test_a_malformed_paraphrase_file_is_an_error_naming_the_content(tmp_path: Path, monkeypatch, forms: str,
                                                                   message: str) -> None:
    from trustmotion.data import captions

    (tmp_path / "paraphrases.yaml").write_text(
        f"subjects: [a person]\nframes:\n  does: ['{{s}} {{does}}.']\ncontents:\n  cartwheel: {forms}\n")
    monkeypatch.setattr(captions, "PHRASE_DIR", tmp_path)
    captions.load_phrase_bank.cache_clear()
    try:
        with pytest.raises(TrustmotionError, match=f"cartwheel.*{message}|{message}.*cartwheel"):
            captions.load_phrase_bank("paraphrases")
    finally:
        captions.load_phrase_bank.cache_clear()


def test_benchmark_prompts_are_kept_out_of_the_paraphrases(kit: Path, tmp_path: Path, capsys) -> None:
    from benchmarks.wording import load_prompts
    from trustmotion.data.caption_rule import normalise
    from trustmotion.data.extra_captions import paraphrase_bank

    prompts, out_of_corpus = load_prompts(kit)
    asked = {normalise(p["prompt"]) for p in prompts + out_of_corpus}
    assert len(asked) > 600

    def texts(bank: dict[str, list[str]]) -> set[str]:
        return {normalise(t) for v in bank.values() for t in v}

    assert asked & texts(paraphrase_bank())  # short generic phrases meet some prompts...
    assert not asked & texts(paraphrase_bank(exclude=asked))  # ...which exclusion keeps out
    out = tmp_path / "para.tsv"
    files = ["benchmarks/wording/prompts.tsv", "benchmarks/wording/out_of_corpus.tsv"]
    assert cli_main(["data", "paraphrases", "--exclude", *files, "--out", str(out)]) != 0
    assert "--kit" in capsys.readouterr().err and not out.exists()  # KIT-ML prompts are seg_ids to resolve
    assert cli_main(["data", "paraphrases", "--kit", str(kit), "--exclude", *files, "--out", str(out)]) == 0
    assert not asked & texts(read_extra_captions(out))
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "annotations.json").write_text('{"00001": {}}')
    assert cli_main(["data", "paraphrases", "--kit", str(bad), "--exclude", *files, "--out", str(tmp_path / "b.tsv"),
                     ]) != 0
    assert "annotations.json: expected" in capsys.readouterr().err
