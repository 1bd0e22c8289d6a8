"""DiP: prefix handling, text masking and caching, null condition, rollout routing, analytic FLOPs."""

import pytest
import torch
from torch.utils.flop_counter import FlopCounterMode

from benchmarks.flops import attention_flops, forward_flops
from trustmotion.diffusion.samplers import make_sampler
from trustmotion.diffusion.schedule import cosine_schedule
from trustmotion.errors import TrustmotionError
from trustmotion.generation.rollout import chunk_prompts, dip_generate
from trustmotion.models.attention import set_record_attention
from trustmotion.models.build import as_denoiser
from trustmotion.models.dip import DiP
from trustmotion.train.synthetic import HashTextEncoder

torch.set_num_threads(1)  # the CI machine is shared: 1 thread avoids OpenMP stalls


def tiny(**kw):
    torch.manual_seed(0)
    return DiP(d_model=32, layers=2, heads=4, ff=64, **kw).eval()


def inputs(b=2, seed=0):
    g = torch.Generator().manual_seed(seed)
    token_mask = torch.arange(6)[None] < torch.tensor([6, 3][:b])[:, None]
    cond = {"prefix": torch.randn(b, 20, 263, generator=g), "tokens": torch.randn(b, 6, 384, generator=g),
            "token_mask": token_mask}
    return torch.randn(b, 40, 263, generator=g), torch.tensor([10, 900][:b]), cond


@torch.no_grad()
def test_output_covers_only_the_chunk_and_the_prefix_conditions_it():
    m = tiny()
    x, t, cond = inputs()
    y = m(x, t, cond)
    assert y.shape == (2, 40, 263)
    other = m(x, t, {**cond, "prefix": cond["prefix"] + 1.0})
    assert not torch.allclose(y, other, atol=1e-4)
    with pytest.raises(TrustmotionError):
        m(x[:, :30], t, cond)


@torch.no_grad()
def test_text_padding_is_masked_and_cache_is_exact():
    m = tiny()
    x, t, cond = inputs()
    y = m(x, t, cond)
    tok = cond["tokens"].clone()
    tok[1, 3:] = 50.0
    assert torch.allclose(y, m(x, t, {**cond, "tokens": tok}), atol=1e-5)
    prepared = m.prepare(cond)
    assert torch.allclose(y, m(x, t, prepared), atol=1e-6)
    for precision in ("bf16", "bf16-autocast"):
        got = as_denoiser(m, precision=precision)(x, t, cond)
        assert float((got - y).abs().max()) < 0.1 * float(y.abs().max())
    # the cached denoiser computes the text memory once per cond object
    den = as_denoiser(m, cache_text=True)
    calls = []
    original = m.text_memory
    m.text_memory = lambda c: (calls.append(1), original(c))[1]
    for _ in range(3):
        den(x, t, cond)
    assert len(calls) == 1
    as_denoiser(m, cache_text=False)(x, t, cond)
    assert len(calls) == 2


@torch.no_grad()
def test_null_condition_is_independent_of_the_caption():
    m = tiny()
    x, t, cond = inputs()
    unc = torch.ones(2, dtype=torch.bool)
    a = m(x, t, {**cond, "uncond": unc})
    b = m(x, t, {**cond, "tokens": torch.randn(2, 9, 384), "token_mask": torch.ones(2, 9, dtype=torch.bool),
                 "uncond": unc})
    assert torch.allclose(a, b, atol=1e-6)
    assert not torch.allclose(a, m(x, t, cond), atol=1e-4)


@torch.no_grad()
def test_sentence_slot_reads_the_pooled_embedding_and_not_the_null_condition():
    assert tiny().sentence is None and "sentence.weight" not in tiny().state_dict()  # bundles stay as they are
    m = tiny(sentence_token=True)
    x, t, cond = inputs()
    g = torch.Generator().manual_seed(5)
    pooled = torch.randn(2, 384, generator=g)
    y = m(x, t, {**cond, "pooled": pooled})
    assert not torch.allclose(y, m(x, t, {**cond, "pooled": pooled + 1.0}), atol=1e-4)
    assert torch.allclose(y, m(x, t, m.prepare({**cond, "pooled": pooled})), atol=1e-6)
    unc = torch.ones(2, dtype=torch.bool)
    a = m(x, t, {**cond, "pooled": pooled, "uncond": unc})
    b = m(x, t, {**cond, "tokens": torch.randn(2, 9, 384), "token_mask": torch.ones(2, 9, dtype=torch.bool),
                 "pooled": torch.randn(2, 384), "uncond": unc})
    assert torch.allclose(a, b, atol=1e-6)  # neither the words nor the sentence reach the null condition
    with pytest.raises(TrustmotionError, match="cond\\['pooled'\\]"):
        m(x, t, cond)
    # the rollout hands the sentence embedding over
    out = dip_generate(m, make_sampler("ddpm", cosine_schedule(100), 2), ["a person walks", "a person bows"], 45,
                       encode=HashTextEncoder(), guidance=2.0, generator=torch.Generator().manual_seed(0))
    assert out.shape == (2, 45, 263) and torch.isfinite(out).all()


@torch.no_grad()
def test_word_dropout_rows_read_the_sentence_slot_alone_as_a_model_without_word_tokens_does():
    m = tiny(sentence_token=True)
    alone = tiny(sentence_token=True, word_tokens=False)
    alone.load_state_dict(m.state_dict())  # the same weights: only what the memory holds differs
    x, t, cond = inputs()
    cond = {**cond, "pooled": torch.randn(2, 384, generator=torch.Generator().manual_seed(5))}
    words = m(x, t, cond)
    off = m(x, t, {**cond, "words_off": torch.tensor([False, True])})
    assert torch.equal(off[0], words[0]) and not torch.allclose(off[1], words[1], atol=1e-4)
    sentence_only = alone(x, t, cond)
    assert torch.allclose(off[1], sentence_only[1], atol=1e-5)
    other_words = {**cond, "tokens": torch.randn(2, 6, 384)}
    assert torch.allclose(alone(x, t, other_words), sentence_only, atol=1e-6)  # the words are not read at all
    assert torch.allclose(alone(x, t, alone.prepare(cond)), sentence_only, atol=1e-6)
    unc = {**cond, "uncond": torch.ones(2, dtype=torch.bool)}
    assert torch.allclose(alone(x, t, unc), m(x, t, unc), atol=1e-5)  # one null condition for both
    with pytest.raises(TrustmotionError, match="needs the sentence slot"):
        tiny(word_tokens=False)


@torch.no_grad()
def test_timestep_token_is_attended():
    m = tiny()
    layers = set_record_attention(m, True)
    x, t, cond = inputs()
    m(x, t, cond)
    cross = layers[1].weights  # block 0: self, cross
    assert cross.shape == (2, 4, 60, 7)
    assert torch.all(cross[1, :, :, 4:] == 0) and torch.all(cross[..., 0] > 0)


def test_chunk_prompts():
    assert chunk_prompts(["a", ["b", "c"]], 3) == [["a", "b"], ["a", "c"], ["a", "c"]]
    with pytest.raises(TrustmotionError):
        chunk_prompts([[]], 1)


@torch.no_grad()
def test_rollout_routes_prompts_per_chunk_and_chains_prefixes():
    m = tiny()
    enc = HashTextEncoder()
    seen = []
    forward = m.forward

    def spy(x, t, cond):
        seen.append({"prefix": cond["prefix"][: x.shape[0] // 2].clone(),
                     "tokens": cond["tokens"][: x.shape[0] // 2].clone()})
        return forward(x, t, cond)

    m.forward = spy
    rest = torch.linspace(-1, 1, 263)
    sampler = make_sampler("ddim", cosine_schedule(1000), steps=2)
    prompts = [["walk forward", "wave with the right hand", "sit"], "jump"]
    out = dip_generate(m, sampler, prompts, 100, encode=enc, rest_pose=rest, guidance=3.0,
                       generator=torch.Generator().manual_seed(0))
    assert out.shape == (2, 100, 263)
    assert enc.calls == [["walk forward", "jump"], ["wave with the right hand", "jump"], ["sit", "jump"]]
    assert len(seen) == 3 * 2  # 3 chunks x 2 steps, CFG halves batched in one call
    assert torch.equal(seen[0]["prefix"], rest.expand(2, 20, 263))
    for c, texts in enumerate(list(enc.calls)):
        want = enc.encode(texts).tokens
        got = seen[2 * c]["tokens"]
        assert torch.equal(got, want[:, : got.shape[1]])
    # chunk 1 starts from the last 20 frames of chunk 0 (frames 20..39 of the output)
    assert torch.allclose(seen[2]["prefix"], out[:, 20:40])
    assert torch.allclose(seen[4]["prefix"], out[:, 60:80])
    with pytest.raises(TrustmotionError):
        dip_generate(m, sampler, ["x"], 0, encode=enc)


def test_rollout_with_given_prefix_and_length_not_a_multiple():
    m = tiny()
    sampler = make_sampler("ddpm", cosine_schedule(1000), steps=2)
    prefix = torch.randn(1, 20, 263)
    out = dip_generate(m, sampler, ["run"], 45, encode=HashTextEncoder(), prefix=prefix,
                       generator=torch.Generator().manual_seed(0))
    assert out.shape == (1, 45, 263) and torch.isfinite(out).all()
    with pytest.raises(TrustmotionError):
        dip_generate(m, sampler, ["run"], 45, encode=HashTextEncoder(), prefix=torch.zeros(1, 10, 263))


def test_analytic_flops_match_torch_counter():
    m = DiP(d_model=64, layers=2, heads=4, ff=128).eval()
    set_record_attention(m, True)
    x, t, cond = inputs(b=1)
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        m(x, t, cond)
    counted = counter.get_total_flops()
    assert abs(forward_flops(m, 6) - counted) / counted < 0.01, (forward_flops(m, 6), counted)
    by_op = counter.get_flop_counts()["Global"]  # the attention products are the batched matmuls here
    assert attention_flops(m, 6) == sum(v for op, v in by_op.items() if "bmm" in str(op)) > 0
    prepared = m.prepare(cond)
    counter = FlopCounterMode(display=False)
    with counter, torch.no_grad():
        m(x, t, prepared)
    counted = counter.get_total_flops()
    assert abs(forward_flops(m, 6, cached_text=True) - counted) / counted < 0.01
