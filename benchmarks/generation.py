"""Generation speed of DiP and MDM on this machine (issue 3 §6): seconds per motion, frames/s, FLOPs, GFLOP/s.

    python benchmarks/generation.py                 # the full table, printed (--results F: also into F)
    python benchmarks/generation.py --store benchmarks/results/speed_generation.json   # also its store, which
                                                    # benchmarks/results_md.py renders into the committed RESULTS.md
    python benchmarks/generation.py --quick         # 1 repeat on a few configurations (smoke test)
    python benchmarks/generation.py --compare       # issue 7: one means added per row, plus the cold start
    python benchmarks/generation.py --list          # what would be timed
    python benchmarks/generation.py --device cuda   # the GPU mode: each model at batch 1 and 256, fp32 and bf16

Text embeddings are computed before the timed region (as FACTS.md's reference numbers are); the MiniLM
encoder's own time is reported separately. Each timed call is one full generation through the project's
code (``dip_generate`` / ``mdm_generate`` with classifier-free guidance, the configs' sampler and steps),
so per-call costs that generation pays are inside the time; the bf16 copy of the weights (and their
packing) is made once per configuration, as the pipeline's Generator does at load, and timed apart. The bundled
default models are used when their files exist; otherwise random weights of the same config (FLOPs and
timings do not depend on weight values). FLOPs are counted analytically (2 per multiply-add, matmuls and
attention products: ``benchmarks.flops.forward_flops`` of each model), per motion, including both guidance halves.
"""

from __future__ import annotations

import argparse
import copy
import json
import math
import os
import subprocess
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

if __package__ in (None, ""):  # run as a script: make `benchmarks.common` importable
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from trustmotion.errors import TrustmotionError  # noqa: E402
from trustmotion.runtime import (  # noqa: E402
    OPENMP_VARS,
    choose_openmp_wait,
    describe_openmp_wait,
    keep_freed_memory,
    user_openmp_settings,
)

USER_OPENMP = user_openmp_settings()  # for the reproduce line
# before torch loads: the OpenMP waiting `trustmotion generate` would choose on this machine now
choose_openmp_wait(interactive=True)

from benchmarks.common import (  # noqa: E402
    command_line,
    fmt_ci,
    gpu_info,
    machine_info,
    markdown_table,
    matmul_ceilings,
    mean_ci,
    replace_section,
    time_calls,
)
from benchmarks.flops import attention_flops, forward_flops  # noqa: E402

SECTION = "Generation speed"
MODELS = ("dip_default", "dip_paper", "mdm_default", "mdm_paper")
CPU_BATCHES, GPU_BATCHES = (1, 32), (1, 256)  # --batches defaults (issue 7: the GPU at batch 1 and 256)
FPS = 20
# 32 prompts covering the corpus' kinds of motion; batch b uses the first b (padded to the longest)
PROMPTS = [
    "a person walks forward and waves with the right hand", "a man jumps up and down twice",
    "someone runs in a circle", "a person sits down on a chair and stands up again",
    "a person kicks with the left leg", "the person turns around slowly", "a woman dances happily",
    "a person walks backwards carefully", "someone throws a ball with the right arm",
    "a person crouches and then jumps forward", "a man walks like a zombie", "a person bows politely",
    "someone stretches both arms above the head", "a person climbs up stairs", "a tired person walks slowly",
    "a person punches forward with both fists", "someone spins around on one foot",
    "a person picks something up from the floor", "the man walks in a proud manner",
    "a person hops on the right foot", "someone claps hands above the head", "a person skips forward",
    "a person lies down on the ground", "an old man walks with a limp", "a person jogs in place",
    "someone waves both hands in the air", "a person steps to the left and then to the right",
    "a person walks forward and stops suddenly", "a person raises the left hand to the face",
    "someone does a cartwheel", "a person walks angrily", "a child runs and jumps",
]


def batch_prompts(batch: int) -> list[str]:
    """The first ``batch`` prompts, cycling past 32 (so every batch pads to the same text length)."""
    return [PROMPTS[k % len(PROMPTS)] for k in range(batch)]


# ------------------------------------------------------------------------------------------ configurations
@dataclass(frozen=True)
class Case:
    """One timed configuration. ``sdpa`` False = explicit softmax(QKᵀ)V (the attention-weights path)."""

    model: str
    batch: int
    frames: int = 196
    precision: str = "fp32"
    cache_text: bool = True
    sdpa: bool = True
    compile: bool = False
    packed: bool = True  # bf16 only: linear weights pre-packed for oneDNN (models.packed)
    fused: bool = False  # packed only: GELU and residual sums as post-ops of the products (a switch)
    short_kernel: bool = False  # attention kernel "auto": batched products where SDPA is slow (models.attention)
    keep_memory: bool = False  # malloc keeps freed large blocks (runtime.keep_freed_memory): a fresh process
    device: str = "cpu"  # a torch device name ("cuda": the GPU mode, --device)

    @property
    def packed_weights(self) -> bool:
        """Whether packing applies: bf16 weights on the CPU (oneDNN's), not compiled (inductor lays out
        weights itself)."""
        return self.packed and self.precision == "bf16" and not self.compile and self.device == "cpu"

    @property
    def arch(self) -> str:
        return self.model.split("_")[0]

    def switches(self, products: str | None = None) -> str:
        """The configuration in words; ``products`` is ``models.packed.default_products()`` of the machine the
        case ran on (None: this machine's), so a stored run is described as it ran."""
        parts = [self.precision] if self.device == "cpu" else [self.device, self.precision]
        if self.precision == "bf16" and not self.compile and self.device == "cpu":
            if not self.packed:
                parts.append("unpacked weights")
            else:  # where the CPU has no bf16 arithmetic, packing takes the products in fp32 (models.packed)
                if products is None:
                    from trustmotion.models.packed import default_products

                    products = default_products()
                parts.append("packed weights" if products == "onednn" else "fp32 products of bf16 weights")
            if self.packed and self.fused:
                parts.append("fused GELU/residual")
        if self.arch == "dip":
            parts.append("K/V cache" if self.cache_text else "no K/V cache")
        parts.append("SDPA" if self.sdpa else "explicit attention")
        if self.short_kernel:
            parts.append("short-sequence attention kernel")
        if self.compile:
            parts.append("compiled")
        if self.keep_memory:
            parts.append("freed memory kept")
        return ", ".join(parts)

    def label(self, products: str | None = None) -> str:
        return f"{self.model} {self.frames}f b{self.batch} {self.switches(products)}"


def plan(quick: bool = False, full: bool = False, compile_: bool = False, base: str = "bf16",
         models: Sequence[str] = MODELS, batches: Sequence[int] = (1, 32)) -> list[tuple[str, Case, Case | None]]:
    """(table, case, base case) triples. ``main``: every model × batch in fp32 and bf16 (batch-32 fp32 at paper
    size only with ``full``: minutes each); ``switches``: one switch changed from the ``base`` precision."""
    if quick:
        rows: list[tuple[str, Case, Case | None]] = []
        for m in [m for m in ("dip_default", "mdm_default") if m in models]:
            fp32 = Case(m, 1, 120 if m.startswith("dip") else 196)
            rows.append(("main", fp32, None))
            rows.append(("main", replace(fp32, precision="bf16"), fp32))
            if m.startswith("dip"):
                rows.append(("switches", replace(fp32, cache_text=False), fp32))
        return rows
    main: list[tuple[str, Case, Case | None]] = []
    shapes = [(m, f) for m in models for f in ((196, 120) if m == "dip_default" else (196,))]
    for m, f in shapes:
        for b in batches:
            fp32 = Case(m, b, f)
            with_fp32 = full or b == 1 or m == "dip_default"  # batched fp32 elsewhere: minutes per row
            if with_fp32:
                main.append(("main", fp32, None))
            main.append(("main", replace(fp32, precision="bf16"), fp32 if with_fp32 else None))
    # switches at batch 1 (where per-step overheads matter most) on the 6-second default DiP and both
    # paper models (issue 7's targets; the default MDM too with ``full``), plus batch 32 for the default DiP
    targets = [Case(m, 1, 120 if m == "dip_default" else 196) for m in models
               if 1 in batches and (m != "mdm_default" or full)]
    if "dip_default" in models and 32 in batches:
        targets.append(Case("dip_default", 32, 196))
    switches: list[tuple[str, Case, Case | None]] = []
    for t in targets:
        b = replace(t, precision=base)
        other = "bf16-autocast" if base != "bf16-autocast" else "bf16"
        switches.append(("switches", replace(b, precision=other), b))
        if t.arch == "dip":
            switches.append(("switches", replace(b, cache_text=False), b))
        switches.append(("switches", replace(b, sdpa=False), b))
        if b.precision == "bf16":
            switches.append(("switches", replace(b, packed=False), b))
            switches.append(("switches", replace(b, fused=True), b))
            if t.arch == "dip" and t.batch > 1:  # the kernel "auto" picks only at many (batch × head) rows
                switches.append(("switches", replace(b, short_kernel=True), b))
        if compile_ and t.batch == 1 and (full or t.model == "dip_default"):  # ~30-60 s of compiling each
            switches.append(("switches", replace(b, compile=True), b))
    # cheap rows first: a run cut short still leaves every batch-1 number
    return [r for r in main + switches if r[1].batch == 1] + [r for r in main + switches if r[1].batch != 1]


def compare_plan(compile_: bool = False, full: bool = False, models: Sequence[str] = MODELS,
                 batches: Sequence[int] = (1, 32), fp32_only: bool = False) -> list[tuple[str, Case, Case | None]]:
    """Issue 7's ``--compare`` ladder: per target, from fp32 with explicit attention and no text K/V cache,
    each row adds one means to the row above (SDPA, K/V cache, bf16 autocast, bf16 weights, packed bf16
    weights; at batch 32 the short-sequence attention kernel (DiP), fused post-ops and kept freed memory;
    compile). The paper-size batch-32 targets start at plain bf16 weights (their fp32 rungs take minutes
    each; ``full`` runs them whole). ``models`` and ``batches`` choose targets. ``fp32_only``: the ladder of a
    CPU that only emulates bf16 (runtime.native_bf16), where the bf16 rungs are slowdowns that take minutes:
    the fp32 rungs, then kept freed memory at batch 32 and compile at batch 1; paper-size batch 32 from its
    last fp32 rung."""
    targets = [Case("dip_default", 1, 120), Case("dip_paper", 1), Case("mdm_paper", 1), Case("dip_default", 32),
               Case("dip_paper", 32), Case("mdm_paper", 32)]
    targets = [t for t in targets if t.model in models and t.batch in batches]
    rows: list[tuple[str, Case, Case | None]] = []
    side: list[tuple[str, Case, Case | None]] = []
    for t in targets:
        rung = replace(t, cache_text=False, sdpa=False, packed=False)
        ladder = [rung, replace(rung, sdpa=True)]
        if t.arch == "dip":
            ladder.append(replace(ladder[-1], cache_text=True))
        if not fp32_only:
            ladder += [replace(ladder[-1], precision="bf16-autocast"), replace(ladder[-1], precision="bf16")]
        if t.batch > 1 and t.model != "dip_default" and not full:
            ladder = ladder[-1:]
        if not fp32_only:
            ladder.append(replace(ladder[-1], packed=True))
            if t.arch == "dip" and t.batch > 1:
                ladder.append(replace(ladder[-1], short_kernel=True))
            if t.batch > 1:  # switches that pay where activations are large (off by default: RESULTS.md)
                ladder.append(replace(ladder[-1], fused=True))
        if t.batch > 1:
            ladder.append(replace(ladder[-1], keep_memory=True))
        if compile_ and (t.batch == 1 or not fp32_only):  # a batched fp32 paper model: costs more than it shows
            ladder.append(replace(ladder[-1], compile=True))
        rows += [("compare", c, ladder[k - 1] if k else None) for k, c in enumerate(ladder)]
        if t.batch == 1 and not fp32_only:  # the batched ladders' last two means, beside batch 1's default rung
            packed = next(c for c in reversed(ladder) if c.packed_weights)
            side += [("switches", replace(packed, fused=True), packed),
                     ("switches", replace(packed, keep_memory=True), packed)]
    return rows + side


def device_plan(device: str, compile_: bool = False, models: Sequence[str] = MODELS,
                batches: Sequence[int] = GPU_BATCHES) -> list[tuple[str, Case, Case | None]]:
    """The GPU mode (``--device cuda``): every model at 196 frames and each batch in fp32, then bf16 weights
    (then compiled with ``compile_``), each row against the one before. The CPU-only means (packed oneDNN
    weights, the short-sequence kernel, malloc settings, OpenMP waiting) do not apply there."""
    rows: list[tuple[str, Case, Case | None]] = []
    for m in models:
        for b in batches:
            ladder = [Case(m, b, device=device), Case(m, b, precision="bf16", device=device)]
            if compile_:
                ladder.append(replace(ladder[-1], compile=True))
            rows += [("compare", c, ladder[k - 1] if k else None) for k, c in enumerate(ladder)]
    return rows


# ------------------------------------------------------------------------------------------------- models
@dataclass
class Loaded:
    name: str
    model: Any
    config: dict[str, Any]
    weights: str  # "bundled <file>" or "random"
    rest_pose: Any = None


def load_model(name: str, seed: int = 0, device: str = "cpu") -> Loaded:
    """The bundled model for ``<arch>_default`` when its file exists, else random weights of the config;
    on ``device``."""
    import torch

    from trustmotion.generation.bundle import BUNDLED, CHECKPOINT_DIR
    from trustmotion.generation.pipeline import Generator
    from trustmotion.models.build import build_model, load_config

    arch, size = name.split("_", 1)
    bundle = CHECKPOINT_DIR / BUNDLED[arch] if size == "default" and arch in BUNDLED else None
    if bundle is not None and bundle.is_file():
        gen = Generator(bundle, attention="sdpa", device=device)  # each case sets its kernel (case_model)
        return Loaded(name, gen.model.eval(), gen.config, f"bundled {bundle.name}", gen.rest_pose)
    config = load_config(name)
    torch.manual_seed(seed)
    return Loaded(name, build_model(config).to(device).eval(), config, "random")


def motion_flops(model: Any, frames: int, steps: int, *, n_tokens: int = 0, guided: bool = True,
                 cache_text: bool = True, attention_only: bool = False) -> int:
    """Counted FLOPs of generating one motion of ``frames`` frames (guidance doubles every forward).

    MDM: ``steps`` forwards over all frames. DiP: ceil(frames / chunk) autoregressive chunks of ``steps``
    forwards each; with the text K/V cache the text projection and K/V run once per chunk, not per step.
    ``attention_only``: just the attention products' share (``attention_flops``).
    """
    g = 2 if guided else 1
    if model.arch == "mdm":
        return steps * (attention_flops if attention_only else forward_flops)(model, frames, batch=g)
    chunks = math.ceil(frames / model.chunk_len)
    if attention_only:
        return chunks * steps * attention_flops(model, n_tokens, batch=g)
    cached = forward_flops(model, n_tokens, batch=g, cached_text=True)
    if cache_text:
        text = forward_flops(model, n_tokens, batch=g) - cached
        return chunks * (steps * cached + text)
    return chunks * steps * forward_flops(model, n_tokens, batch=g)


def case_model(loaded: Loaded, case: Case) -> Any:
    """The module handed to the generation function: a copy when a switch changes it."""
    import torch

    from trustmotion.models.attention import set_attention_kernel, set_record_attention
    from trustmotion.models.build import bf16_inference_copy

    model = loaded.model
    if not case.sdpa or case.compile or case.short_kernel:
        model = copy.deepcopy(model)
        set_record_attention(model, not case.sdpa)
        set_attention_kernel(model, "auto" if case.short_kernel else "sdpa")
    if case.precision == "bf16":  # converted once per case, as the pipeline's Generator does at load
        model = bf16_inference_copy(model, pack_weights=case.packed_weights, fuse=case.fused)
    if case.compile:
        import torch._inductor.config as inductor_config

        # the weights are constants at inference: freezing lets inductor fold and pre-pack them for oneDNN
        # (what PackedLinear does by hand); without it compiled bf16 re-lays-out every weight per call
        inductor_config.freezing = True
        model = torch.compile(model)
    return model


def make_runner(loaded: Loaded, case: Case, enc: Any, *, steps: int | None = None, seed: int = 0,
                model: Any = None) -> Callable[[], Any]:
    """A zero-argument call that generates ``case.batch`` motions of ``case.frames`` frames.

    ``enc`` is the precomputed text encoding of the batch's prompts (``tokens``, ``mask``, ``pooled``).
    ``steps`` overrides the config's sampling steps (used for warm-up runs with the same shapes).
    """
    import torch

    from trustmotion.diffusion.samplers import make_sampler
    from trustmotion.diffusion.schedule import cosine_schedule
    from trustmotion.runtime import synchronize

    diff = loaded.config["diffusion"]
    sampler = make_sampler(diff["sampler"], cosine_schedule(int(diff["num_steps"])),
                           int(steps or diff["sample_steps"]))
    guidance = float(diff["guidance"])
    model = case_model(loaded, case) if model is None else model
    prompts = batch_prompts(case.batch)
    device = torch.device(case.device)

    # noise drawn on the model's device, as the pipeline's Generator draws it; the call waits for the
    # device's queued work, so a GPU's time is the generation's, not the launch's
    if case.arch == "dip":
        from trustmotion.generation.rollout import dip_generate

        def run() -> Any:
            with torch.inference_mode():
                out = dip_generate(model, sampler, prompts, case.frames, encode=lambda texts: enc,
                                   rest_pose=loaded.rest_pose, guidance=guidance,
                                   generator=torch.Generator(device=device).manual_seed(seed),
                                   cache_text=case.cache_text, precision=case.precision)
            synchronize(device)
            return out
    else:
        from trustmotion.generation.rollout import mdm_generate

        def run() -> Any:
            with torch.inference_mode():
                out = mdm_generate(model, sampler, enc.pooled, [case.frames] * case.batch, guidance=guidance,
                                   generator=torch.Generator(device=device).manual_seed(seed),
                                   precision=case.precision)
            synchronize(device)
            return out
    return run


def encode_batch(encoder: Any, batch: int) -> Any:
    return encoder.encode(batch_prompts(batch))


class SavedEncodings:
    """MiniLM's encodings of the 32 prompts read from a file (``--encodings``), for machines without the
    text encoder's weights (a GPU machine the package's 88 MB MiniLM cannot be copied to): ``encode``
    returns the rows of the prompts asked for, as MiniLM encodes them here (to float rounding: MiniLM's
    products differ by batch shape)."""

    def __init__(self, path: Path) -> None:
        from safetensors import SafetensorError
        from safetensors.torch import load_file

        from trustmotion.text.encoder import TextEncoding

        try:
            t = load_file(str(path))
            self._all = TextEncoding(pooled=t["pooled"], tokens=t["tokens"], mask=t["mask"].bool())
        except (OSError, KeyError, RuntimeError, SafetensorError) as exc:
            raise TrustmotionError(f"--encodings {path}: not a file written by --save-encodings ({exc})") from exc
        if self._all.tokens.shape[0] != len(PROMPTS):
            raise TrustmotionError(f"--encodings {path}: holds {self._all.tokens.shape[0]} prompts, not {len(PROMPTS)}")

    def encode(self, texts: Sequence[str]) -> Any:
        from trustmotion.text.encoder import TextEncoding

        rows = [PROMPTS.index(t) for t in texts]
        mask = self._all.mask[rows]
        n = int(mask.sum(1).max())  # padded to the longest asked for, as MiniLM pads a batch
        return TextEncoding(pooled=self._all.pooled[rows], tokens=self._all.tokens[rows, :n], mask=mask[:, :n])


def save_encodings(path: Path) -> None:
    """``--save-encodings``: MiniLM's encodings of the 32 prompts, for ``--encodings`` elsewhere."""
    import torch
    from safetensors.torch import save_file

    from trustmotion.text.encoder import TextEncoder

    enc = TextEncoder().encode(PROMPTS)
    save_file({"pooled": enc.pooled.contiguous(), "tokens": enc.tokens.contiguous(),
               "mask": enc.mask.to(torch.uint8).contiguous()}, str(path))


# ------------------------------------------------------------------------------------------------- timing
def bench_case(loaded: Loaded, case: Case, enc: Any, ceilings: dict[str, float], repeats: int = 5,
               min_repeats: int = 2, case_seconds: float = 8.0) -> dict[str, Any]:
    """Time one case after a 1-step warm-up with the same shapes: as many repeats as fit in about
    ``case_seconds`` (judged from the first), at least ``min_repeats`` and at most ``repeats``."""
    import torch

    steps = int(loaded.config["diffusion"]["sample_steps"])
    model = case_model(loaded, case)
    t0 = time.perf_counter()
    make_runner(loaded, case, enc, steps=1, model=model)()  # primes kernels (and compiles, when asked)
    warmup = time.perf_counter() - t0
    run = make_runner(loaded, case, enc, model=model)
    out: list[Any] = []
    times = time_calls(lambda: out.append(run()), 1)
    wanted = min(repeats, max(min_repeats, math.ceil(case_seconds / max(times[0], 1e-9))))
    times += time_calls(lambda: out.append(run()), wanted - 1)
    repeats = len(times)
    per_motion = [t / case.batch for t in times]
    mean, half = mean_ci(per_motion)
    flops = motion_flops(loaded.model, case.frames, steps, n_tokens=int(enc.tokens.shape[1]),
                         cache_text=case.cache_text)
    gflops = flops / mean / 1e9
    ceiling = ceilings["fp32" if case.precision == "fp32" else "bf16"]
    return {
        "case": asdict(case), "label": case.label(), "weights": loaded.weights, "repeats": repeats,
        "steps": steps, "text_tokens": int(enc.tokens.shape[1]), "seconds_per_batch": times,
        "s_per_motion": mean, "s_per_motion_ci95": half, "frames_per_s": case.frames / mean,
        "gflop_per_motion": flops / 1e9, "gflops": gflops, "pct_of_ceiling": 100.0 * gflops / ceiling,
        "warmup_s": warmup, "finite": bool(torch.isfinite(out[-1]).all()),
    }


# attention: SDPA's kernel, or the batched products and softmax of the written-out one (models.attention;
# the models use bmm and softmax nowhere else); products: the linear layers
OP_KINDS = (("products", ("linear", "addmm", "aten::mm", "matmul")),
            ("attention", ("scaled_dot_product", "bmm", "softmax")), ("layer norm", ("layer_norm",)))  # fmt: skip


def op_kind(name: str) -> str:
    return next((kind for kind, keys in OP_KINDS if any(k in name for k in keys)), "other operators")


def time_breakdown(loaded: Loaded, case: Case, enc: Any, steps: int = 1) -> dict[str, Any]:
    """Where one generation's time goes: torch.profiler's self time per kind of operator (products,
    attention, layer norm, the rest) over a ``steps``-step generation after a warm-up, and the GFLOP/s of
    the products and of the attention on their own counted FLOPs."""
    from torch.profiler import ProfilerActivity, profile

    model = case_model(loaded, case)
    run = make_runner(loaded, case, enc, steps=steps, model=model)
    run()
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        t0 = time.perf_counter()
        run()
        wall = time.perf_counter() - t0
    seconds: dict[str, float] = {kind: 0.0 for kind, _ in OP_KINDS}
    seconds["other operators"] = 0.0
    for e in prof.key_averages():
        seconds[op_kind(e.key)] += e.self_cpu_time_total / 1e6
    seconds["outside operators"] = max(0.0, wall - sum(seconds.values()))
    n_tokens = int(enc.tokens.shape[1])
    total = case.batch * motion_flops(loaded.model, case.frames, steps, n_tokens=n_tokens, cache_text=case.cache_text)
    attention = case.batch * motion_flops(loaded.model, case.frames, steps, n_tokens=n_tokens, attention_only=True)
    return {"label": case.label(), "case": asdict(case), "steps": steps, "wall_s": wall, "seconds": seconds,
            "share": {k: v / wall for k, v in seconds.items()},
            "products_gflops": (total - attention) / max(seconds["products"], 1e-12) / 1e9,
            "attention_gflops": attention / max(seconds["attention"], 1e-12) / 1e9,
            "attention_flop_share": attention / total}


def bench_text_encoder(repeats: int) -> dict[str, Any]:
    """MiniLM load time and encoding time for 1 and 32 prompts (per-caption cache cleared every time)."""
    t0 = time.perf_counter()
    from trustmotion.text.encoder import TextEncoder

    encoder = TextEncoder()
    load = time.perf_counter() - t0
    rows = {}
    for b in (1, 32):
        encode_batch(encoder, b)  # warm-up
        def once(b: int = b) -> None:
            encoder.clear_cache()
            encode_batch(encoder, b)
        rows[b] = mean_ci(time_calls(once, repeats))
    encoder.clear_cache()
    return {"encoder": encoder, "load_s": load, "encode_s": rows}


# a fresh interpreter: imports, bundle load, MiniLM load, one 6-second motion; stage times as JSON
COLD_SCRIPT = """
import json, os, sys, time
t0 = time.perf_counter()
import torch
torch.set_num_threads(int(sys.argv[2]))
from trustmotion.generation.pipeline import Generator
t1 = time.perf_counter()
gen = Generator(sys.argv[1], precision=sys.argv[4])
t2 = time.perf_counter()
gen.encoder
t3 = time.perf_counter()
motion = gen.generate([sys.argv[5]], [int(sys.argv[3])], seed=0)
t4 = time.perf_counter()
print(json.dumps({"imports_s": t1 - t0, "bundle_s": t2 - t1, "text_encoder_s": t3 - t2, "generate_s": t4 - t3,
                  "frames": motion.lengths[0]}))
"""


def cold_bundle(model: str, folder: Path) -> tuple[Path, str]:
    """The bundled file of ``model`` ("dip"/"mdm"), or a random-weight bundle of its default config."""
    import numpy as np
    import torch

    from trustmotion.generation.bundle import BUNDLED, CHECKPOINT_DIR, write_bundle
    from trustmotion.models.build import build_model, load_config

    path = CHECKPOINT_DIR / BUNDLED[model]
    if path.is_file():
        return path, f"bundled {path.name}"
    config = load_config(f"{model}_default")
    torch.manual_seed(0)
    d = int(config["model"].get("feature_dim", 263))
    out = write_bundle(build_model(config).state_dict(), config, np.zeros(d), np.ones(d), np.zeros(d),
                       folder / f"{model}_random.safetensors")
    return out, "random (same config and file format as the bundle)"


def bench_cold_start(model: str = "dip", frames: int = 120, threads: int = 2, precision: str = "fp32",
                     repeats: int = 3) -> dict[str, Any]:
    """Wall time from starting a Python process to its first motion (``frames`` frames), with stage times.

    Files are in the OS page cache after the first run, so this is a cold *process*, not a cold disk.
    """
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory(prefix="trustmotion-cold-") as tmp:
        path, weights = cold_bundle(model, Path(tmp))
        env = dict(os.environ)  # the same OpenMP waiting as this run's
        argv = [sys.executable, "-c", COLD_SCRIPT, str(path), str(threads), str(frames), precision, PROMPTS[0]]
        runs = []
        for _ in range(repeats):
            t0 = time.perf_counter()
            done = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
            wall = time.perf_counter() - t0
            if done.returncode != 0:
                raise RuntimeError(f"cold-start run failed: {done.stderr.strip().splitlines()[-1:]}")
            runs.append({"wall_s": wall, **json.loads(done.stdout.strip().splitlines()[-1])})
    mean, half = mean_ci([r["wall_s"] for r in runs])
    stages = {k: mean_ci([r[k] for r in runs])[0] for k in ("imports_s", "bundle_s", "text_encoder_s", "generate_s")}
    return {"model": model, "frames": frames, "precision": precision, "weights": weights, "runs": runs,
            "wall_s": mean, "wall_s_ci95": half, "stages": stages}


def bf16_copy_seconds(loaded: Loaded, repeats: int = 3) -> float:
    """Seconds making the packed bf16 inference copy takes (paid once at load by the pipeline, and once per
    call by direct callers of ``as_denoiser(model, precision="bf16")`` with an fp32 model)."""
    from trustmotion.models.build import bf16_inference_copy

    return min(time_calls(lambda: bf16_inference_copy(loaded.model), repeats))


THREAD_SETTINGS = (({"OMP_WAIT_POLICY": "PASSIVE"}, 2), ({"OMP_WAIT_POLICY": "PASSIVE"}, 1))


def bench_thread_settings(cases: Sequence[Case], args: argparse.Namespace,
                          ceilings: dict[str, float]) -> list[dict[str, Any]]:
    """``cases`` re-timed in fresh processes with other OpenMP waiting / thread counts (both are fixed
    when torch loads, so they cannot change inside this run)."""
    out = []
    for case in cases:
        for extra, threads in THREAD_SETTINGS:
            label = ", ".join(f"{k}={v}" for k, v in extra.items())
            env = {k: v for k, v in os.environ.items() if k not in OPENMP_VARS} | extra
            r = bench_fresh_process(case, args, ceilings, env=env, threads=threads)
            keep = ("s_per_motion", "s_per_motion_ci95", "repeats")
            out.append({"case": asdict(case), "label": case.label(), "waiting": label, "threads": threads,
                        **{k: r[k] for k in keep}})
    return out


def one_case(args: argparse.Namespace) -> int:
    """``--one-case``: time one configuration and print bench_case's result as JSON (for subprocesses;
    % of ceiling is the caller's to fill in, from its own run's ceilings)."""
    import torch

    from trustmotion.text.encoder import TextEncoder

    torch.set_num_threads(args.threads)
    case = Case(**json.loads(args.one_case))
    if case.keep_memory and not keep_freed_memory():
        raise RuntimeError("--one-case: this process cannot keep freed memory (not glibc, or MALLOC_* set)")
    r = bench_case(load_model(case.model, device=case.device), case, encode_batch(TextEncoder(), case.batch),
                   {"fp32": 1.0, "bf16": 1.0}, args.repeats, args.min_repeats, args.case_seconds)
    print(json.dumps(r))
    return 0


def bench_fresh_process(case: Case, args: argparse.Namespace, ceilings: dict[str, float],
                        env: dict[str, str] | None = None, threads: int | None = None) -> dict[str, Any]:
    """``bench_case`` in a new Python process (settings fixed per process: OpenMP waiting, thread count,
    malloc's thresholds), with this run's ceilings."""
    argv = [sys.executable, str(Path(__file__).resolve()), "--one-case", json.dumps(asdict(case)),
            "--threads", str(threads or args.threads), "--repeats", str(args.repeats),
            "--min-repeats", str(args.min_repeats), "--case-seconds", str(args.case_seconds)]
    done = subprocess.run(argv, env=env, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise RuntimeError(f"{case.label()}: fresh-process run failed: {done.stderr.strip().splitlines()[-1:]}")
    r = json.loads(done.stdout.strip().splitlines()[-1])
    r["pct_of_ceiling"] = 100.0 * r["gflops"] / ceilings["fp32" if case.precision == "fp32" else "bf16"]
    return r


# ------------------------------------------------------------------------------------------------- report
HEADERS = ["configuration", "weights", "runs", "s / motion (95% CI)", "frames/s", "GFLOP / motion", "GFLOP/s",
           "% of ceiling", "× vs base"]


def row_cells(r: dict[str, Any], by_label: dict[str, dict[str, Any]], base: Case | None,
              products: str | None = None) -> list[Any]:  # fmt: skip
    speedup = ""
    if base is not None and base.label(products) in by_label:
        speedup = f"{by_label[base.label(products)]['s_per_motion'] / r['s_per_motion']:.2f}"
    c = r["case"]
    name = f"{c['model']}, {c['frames']} frames, batch {c['batch']}: {Case(**c).switches(products)}"
    if not r["finite"]:
        name += " (non-finite output!)"
    return [name, r["weights"], r["repeats"], fmt_ci(r["s_per_motion"], r["s_per_motion_ci95"]),
            round(r["frames_per_s"], 1), round(r["gflop_per_motion"], 1), round(r["gflops"], 1),
            round(r["pct_of_ceiling"], 1), speedup]


def ladder_summary(selected: list[tuple[Case, Case | None, dict[str, Any]]], products: str | None = None) -> list[str]:
    """One line per compare target: first rung -> last rung, total speed-up."""
    lines, start = [], None
    for k, (c, b, r) in enumerate(selected):
        if b is None:
            start = (c, r)
        last = k + 1 == len(selected) or selected[k + 1][1] is None
        if last and start is not None:
            s0 = start[1]["s_per_motion"]
            lines.append(f"- {c.model}, {c.frames} frames, batch {c.batch}: {s0:.3g} s → {r['s_per_motion']:.3g} s "
                         f"per motion ({s0 / r['s_per_motion']:.2f}×; {start[0].switches(products)} → "
                         f"{c.switches(products)})")
    return [*lines, ""] if lines else []


def row_order(c: Case) -> tuple:
    model = MODELS.index(c.model) if c.model in MODELS else len(MODELS)
    precision = ("fp32", "bf16-autocast", "bf16").index(c.precision)
    return (c.device, model, -c.frames, c.batch, precision, c.packed_weights, c.fused, not c.cache_text, not c.sdpa,
            c.short_kernel, c.compile, c.keep_memory)


def format_report(info: dict[str, Any], command: str, ceilings: dict[str, dict[str, Any]],
                  rows: list[tuple[str, Case, Case | None, dict[str, Any]]], text: dict[str, Any] | None,
                  copies: dict[str, float], wall_s: float, planned: int | None = None,
                  cold: list[dict[str, Any]] | None = None, threads: list[dict[str, Any]] | None = None,
                  breakdown: list[dict[str, Any]] | None = None, openmp: str | None = None,
                  products: str | None = None) -> str:
    """The Markdown section: how it was produced, the ceilings, the tables and what the columns mean.

    ``openmp`` and ``products`` describe the machine of the run (``describe_openmp_wait()`` and
    ``models.packed.default_products()``; None: this process's), so a stored run renders as it ran."""
    openmp = describe_openmp_wait() if openmp is None else openmp
    by_label = {r["label"]: r for _, _, _, r in rows}
    out = [f"Produced by `{command}` ({wall_s / 60:.1f} min) on {info['date_utc']}.", ""]
    if planned is not None and planned > len(rows):
        out += [f"**Incomplete: {len(rows)} of {planned} configurations timed so far (the run was still going or "
                "was stopped).**", ""]
    out += [
           f"- CPU: {info['cpu']} ({info['logical_cpus']} logical CPUs; flags: {info['cpu_flags']}); "
           f"load average at the start: {info['load_average']}",
           *([f"- GPU: {info['gpu']} (the models run there; text encoding and the report on the CPU)"]
             if info.get("gpu") else []),
           f"- torch {info['torch']}, {info['threads']} threads, OpenMP waiting: {openmp}, "
           f"Python {info['python']}",
           "- Matmul ceilings measured in this run (square n × n matmuls, best run of the best size): "
           + "; ".join(f"{k} {v['gflops']:.0f} GFLOP/s (n = {v['n']}; by size: "
                       + ", ".join(f"{n} → {g:.0f}" for n, g in v.get("by_size", {}).items()) + ")"
                       for k, v in ceilings.items()), ""]
    for table, title in (("main", "Main table"), ("switches", "Switches (one changed from its base row)"),
                         ("compare", "Compare (each row adds one means to the row above; × vs base = vs that row)")):
        selected = [(c, b, r) for t, c, b, r in rows if t == table]
        if table != "compare":  # the compare ladder keeps its order
            selected.sort(key=lambda cbr: row_order(cbr[0]))
        if selected:
            cells = [row_cells(r, by_label, b, products) for c, b, r in selected]
            out += [f"### {title}", "", markdown_table(HEADERS, cells), ""]
        if table == "compare":
            out += ladder_summary(selected, products)
    compiled = [(c, r) for _, c, _, r in rows if c.compile]
    if compiled:
        out += ["torch.compile time (the 1-step warm-up call that compiles, outside the timed runs): "
                + "; ".join(f"{c.model} b{c.batch} {c.precision}: {r['warmup_s']:.1f} s" for c, r in compiled), ""]
    if text is not None:
        (m1, h1), (m32, h32) = text["encode_s"][1], text["encode_s"][32]
        out += [f"Text encoder (MiniLM, not in the times above): load {text['load_s']:.1f} s; encoding 1 prompt "
                f"{fmt_ci(m1 * 1e3, h1 * 1e3)} ms, 32 prompts {fmt_ci(m32 * 1e3, h32 * 1e3)} ms.", ""]
    if threads:
        table = []
        for t in threads:
            here = by_label.get(t["label"])
            ratio = f"{t['s_per_motion'] / here['s_per_motion']:.2f}" if here else ""
            c = t["case"]
            table.append([f"{c['model']}, {c['frames']} frames, batch {c['batch']}: {Case(**c).switches(products)}",
                          f"{t['waiting']}, {t['threads']} thread{'s' if t['threads'] > 1 else ''}", t["repeats"],
                          fmt_ci(t["s_per_motion"], t["s_per_motion_ci95"]), ratio])
        rung = "fp32 SDPA" if all(t["case"]["precision"] == "fp32" for t in threads) else "packed bf16"
        out += ["### Thread settings", "",
                f"The {rung} row of each batch-1 ladder (the default path) again, in a fresh process with "
                f"other OpenMP settings (this run: {openmp}, {info['threads']} threads). Sleeping "
                "idle threads (PASSIVE) must be "
                "woken for every operator, which on a quiet machine costs more than the second thread gains.", "",
                markdown_table(["configuration", "OpenMP waiting, threads", "runs", "s / motion (95% CI)",
                                "× this run's time"], table), ""]
    if breakdown:
        kinds = [k for k, _ in OP_KINDS] + ["other operators", "outside operators"]
        table = [[f"{b['case']['model']}, {b['case']['frames']} frames, batch {b['case']['batch']}: "
                  f"{Case(**b['case']).switches(products)}", f"{100 * b['attention_flop_share']:.1f}",
                  *(f"{100 * b['share'][k]:.0f}" for k in kinds), f"{b['products_gflops']:.0f}",
                  f"{b['attention_gflops']:.0f}"] for b in breakdown]  # fmt: skip
        fp32_only = all(b["case"]["precision"] == "fp32" for b in breakdown)  # --fp32-only's ladders
        where = ("fp32 SDPA rung (not compiled) of each paper-size ladder" if fp32_only
                 else "packed bf16 rung of each paper-size batch-32 ladder")
        out += ["### Where the time goes" + ("" if fp32_only else " at batch 32"), "",
                f"One profiled generation (1 sampling step per chunk, after a warm-up) of the {where}: "
                "torch.profiler's self time per kind of operator, as % of the wall "
                "time, and the GFLOP/s of the products and of the attention on their own counted FLOPs (the "
                f"ceiling of this run is the {'fp32' if fp32_only else 'bf16'} square-matmul rate above). "
                "Attention is SDPA's kernel, or the "
                "batched products and softmax of the short-sequence kernel; its fp32 conversions are among the "
                "other operators.", "",
                markdown_table(["configuration", "attention % of FLOPs", *(f"{k} % of time" for k in kinds),
                                "products GFLOP/s", "attention GFLOP/s"], table), ""]  # fmt: skip
    for c in cold or []:
        st = c["stages"]
        out += [f"Cold start ({c['model']}, {c['precision']}, {c['weights']}): a new Python process to its first "
                f"{c['frames']}-frame motion in {fmt_ci(c['wall_s'], c['wall_s_ci95'])} s over {len(c['runs'])} runs "
                f"(imports {st['imports_s']:.2f} s, bundle load {st['bundle_s']:.2f} s, text encoder load "
                f"{st['text_encoder_s']:.2f} s, encoding + generation {st['generate_s']:.2f} s; interpreter start-up "
                "is the rest; files already in the OS page cache).", ""]
    if copies:
        out += ["Packed bf16 inference copy of the weights (made once per configuration, outside the bf16 times, as "
                "the pipeline's Generator makes it once at load; direct `as_denoiser(model, precision=\"bf16\")` "
                "callers with an fp32 model pay it per call): "
                + "; ".join(f"{k} {v * 1e3:.0f} ms" for k, v in copies.items()) + ".", ""]
    steps = sorted({(r["case"]["model"], r["steps"]) for _, _, _, r in rows})
    out += ["Notes: s / motion = wall time of one generation call / batch size, mean ± 95% CI (Student's t) over "
            "the repeats, after a 1-step warm-up with the same shapes; frames/s = requested frames / s per motion "
            "(DiP generates whole 40-frame chunks: 200 for 196, 120 for 120); FLOPs counted analytically per motion "
            "(2 per multiply-add, both guidance halves, `forward_flops`); % of ceiling uses the fp32 ceiling for "
            "fp32 rows and the bf16 ceiling for bf16 and bf16-autocast rows; × vs base = base time / this time. "
            "Sampling steps: " + ", ".join(f"{m} {s}" for m, s in steps) + ". Text embeddings are precomputed; "
            "'explicit attention' is the softmax(QKᵀ)V path the models use when recording attention weights, "
            "the alternative to `F.scaled_dot_product_attention`; 'freed memory kept': glibc's malloc keeps freed "
            "large blocks for reuse instead of unmapping them (`trustmotion.runtime.keep_freed_memory`; such a row "
            "runs in a fresh process of its own, the setting being process-wide)."]
    return "\n".join(out) + "\n"


# -------------------------------------------------------------------------------------------------- store
def write_store(path: Path, section: str, info: dict[str, Any], command: str, ceilings: dict[str, dict[str, Any]],
                rows: list[tuple[str, Case, Case | None, dict[str, Any]]], text: dict[str, Any] | None,
                copies: dict[str, float], wall_s: float, cold: list[dict[str, Any]] | None,
                threads: list[dict[str, Any]] | None, breakdown: list[dict[str, Any]] | None) -> None:
    """``format_report``'s arguments as JSON, with the run's OpenMP waiting and bf16 products (what the
    report reads from the machine), so ``format_store`` renders the same section anywhere."""
    from trustmotion.models.packed import default_products

    store = {"section": section, "machine": info, "command": command, "ceilings": ceilings,
             "rows": [{"table": t, "case": asdict(c), "base": asdict(b) if b else None, "result": r}
                      for t, c, b, r in rows],
             "text_encoder": text, "bf16_copy_s": copies, "wall_s": wall_s, "cold_start": cold or [],
             "thread_settings": threads or [], "time_breakdown": breakdown or [],
             "openmp": describe_openmp_wait(), "products": default_products()}  # fmt: skip
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(store, indent=1, default=float) + "\n", encoding="utf-8")


def format_store(store: dict[str, Any]) -> str:
    """The section ``format_report`` wrote for the run a ``--store`` file holds."""
    rows = [(r["table"], Case(**r["case"]), Case(**r["base"]) if r["base"] else None, r["result"])
            for r in store["rows"]]
    text = store.get("text_encoder")
    if text is not None:  # JSON keys are strings; format_report looks the batch sizes up as ints
        text = {**text, "encode_s": {int(k): v for k, v in text["encode_s"].items()}}
    return format_report(store["machine"], store["command"], store["ceilings"], rows, text, store["bf16_copy_s"],
                         store["wall_s"], cold=store["cold_start"], threads=store["thread_settings"],
                         breakdown=store["time_breakdown"], openmp=store["openmp"], products=store["products"])


# --------------------------------------------------------------------------------------------------- main
def parse_args(argv: Sequence[str] | None) -> argparse.Namespace:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--quick", action="store_true", help="1 repeat on a few small configurations; writes nothing "
                   "unless --results is given")
    p.add_argument("--full", action="store_true", help="also batched fp32 beyond the default DiP (minutes each), the "
                   "default MDM's switches and compile rows for every batch-1 target")
    p.add_argument("--compare", action="store_true", help="issue 7's table instead: per target, one means added "
                   f"per row; written to the '{SECTION} (compare)' section")
    p.add_argument("--fp32-only", action="store_true", help="with --compare: only the fp32 rungs (then kept "
                   "freed memory, compile), for CPUs without native bf16, in a section of its own")
    p.add_argument("--cold", action="store_true", help="also time a fresh process's first motion (default DiP, "
                   "6 s; on with --compare)")
    p.add_argument("--compile", action="store_true", help="add torch.compile rows (batch 1; compile time reported)")
    p.add_argument("--threads", type=int, default=2, help="torch threads (default 2)")
    p.add_argument("--repeats", type=int, default=5, help="most timed repeats per configuration (default 5)")
    p.add_argument("--min-repeats", type=int, default=2, help="fewest timed repeats (default 2; a 95%% CI needs 2)")
    p.add_argument("--case-seconds", type=float, default=8.0,
                   help="repeats per configuration: as many as fit in about this many seconds (default 8)")
    p.add_argument("--models", nargs="+", choices=MODELS, default=list(MODELS))
    p.add_argument("--batches", nargs="+", type=int, default=None,
                   help="batch sizes (default 1 32 on the CPU, 1 256 with --device cuda)")
    p.add_argument("--device", default="cpu", help="cpu (default), or cuda / cuda:N: the GPU mode, every model in "
                   "fp32 and bf16 at each batch (compiled too with --compile), written to a section of its own")
    p.add_argument("--switch-base", choices=["fp32", "bf16"], default="bf16",
                   help="precision the switches table changes one thing from (default bf16)")
    p.add_argument("--results", type=Path, default=None, help="also write the report as a section of this Markdown "
                   "file after every row (the committed RESULTS.md is built from --store files by results_md.py)")
    p.add_argument("--no-write", action="store_true", help="print only")
    p.add_argument("--list", action="store_true", help="print the configurations that would be timed, and exit")
    p.add_argument("--json", type=Path, default=None, help="also write the raw results as JSON here")
    p.add_argument("--store", type=Path, default=None, metavar="JSON", help="also write what the report is made "
                   "of (benchmarks/results/speed_generation*.json: benchmarks/results_md.py renders it)")
    p.add_argument("--encodings", type=Path, default=None, help="read the 32 prompts' text encodings from this "
                   "file (written by --save-encodings) instead of running MiniLM, e.g. on a GPU machine without it")
    p.add_argument("--save-encodings", type=Path, default=None, metavar="FILE",
                   help="write MiniLM's encodings of the 32 prompts to FILE (safetensors) and exit")
    p.add_argument("--one-case", default=None, help=argparse.SUPPRESS)  # JSON of a Case; see one_case
    args = p.parse_args(argv)
    for name in ("threads", "repeats", "min_repeats"):
        if getattr(args, name) < 1:
            p.error(f"--{name.replace('_', '-')} must be at least 1")
    if args.batches is None:
        args.batches = list(CPU_BATCHES if args.device == "cpu" else GPU_BATCHES)
    if any(b < 1 for b in args.batches):
        p.error("--batches must be positive")
    if args.min_repeats > args.repeats:
        p.error("--min-repeats must not exceed --repeats")
    if args.quick:
        args.repeats = args.min_repeats = 1
    return args


def main(argv: Sequence[str] | None = None) -> int:
    args = parse_args(argv)
    from trustmotion.runtime import resolve_device

    try:
        resolve_device(args.device)
    except TrustmotionError as exc:  # e.g. --device cuda without a GPU: one line, no traceback
        print(f"generation.py: {exc}", file=sys.stderr)
        return 2
    fresh_cache = None
    if args.compile and not args.list and "TORCHINDUCTOR_CACHE_DIR" not in os.environ:
        # an empty inductor cache, so the reported compile time is a first run's (read when compiling)
        import tempfile

        fresh_cache = tempfile.mkdtemp(prefix="trustmotion-inductor-")
        os.environ["TORCHINDUCTOR_CACHE_DIR"] = fresh_cache
    try:
        return _run(args, argv)
    except TrustmotionError as exc:  # e.g. a bad --encodings file: one line, no traceback
        print(f"generation.py: {exc}", file=sys.stderr)
        return 2
    finally:
        if fresh_cache is not None:
            import shutil

            shutil.rmtree(fresh_cache, ignore_errors=True)
            del os.environ["TORCHINDUCTOR_CACHE_DIR"]


def _run(args: argparse.Namespace, argv: Sequence[str] | None) -> int:
    import torch
    from tqdm import tqdm

    if args.one_case is not None:
        return one_case(args)
    if args.save_encodings is not None:
        save_encodings(args.save_encodings)
        print(f"wrote the text encodings of {len(PROMPTS)} prompts to {args.save_encodings}", file=sys.stderr)
        return 0
    torch.set_num_threads(args.threads)
    command = " ".join([*(f"{k}={v}" for k, v in USER_OPENMP.items()), command_line("generation.py", argv)])
    on_gpu = args.device != "cpu"
    chosen = set(args.models) != set(MODELS) or set(args.batches) != set(GPU_BATCHES if on_gpu else CPU_BATCHES)
    if on_gpu:
        rows_plan = device_plan(args.device, args.compile, args.models, args.batches)
        if args.quick:
            rows_plan = [r for r in rows_plan if r[1].model == "dip_default"]
    elif args.compare:
        rows_plan = compare_plan(args.compile, args.full, args.models, args.batches, args.fp32_only)
        if args.quick:
            rows_plan = [r for r in rows_plan if r[1].model == "dip_default" and r[1].batch == 1]
    else:
        rows_plan = plan(args.quick, args.full, args.compile, args.switch_base, args.models, args.batches)
    section = SECTION
    if on_gpu:
        section += f" ({args.device}" + (f": {', '.join(args.models)}; batch {', '.join(map(str, args.batches))}"
                                         if chosen else "") + ")"
    elif args.compare:  # a run of some targets gets a section of its own, so the whole ladder's stays
        section += " (compare)" if not chosen else (f" (compare: {', '.join(args.models)}; batch "
                                                    f"{', '.join(map(str, args.batches))})")
        if args.fp32_only:
            section = section.replace("(compare", "(compare, fp32 only", 1)
    if args.list:
        for table, case, base in rows_plan:
            print(f"{table:9s} {case.label()}" + (f"   (base: {base.label()})" if base else ""))
        return 0
    # the encodings file is read before any timing, so a bad one fails at once
    saved = None if args.encodings is None else SavedEncodings(args.encodings)
    start = time.perf_counter()
    info = machine_info()
    info["gpu"] = gpu_info(args.device)
    sizes = (2048, 4096, 8192) if on_gpu else (1024, 2048, 4096)  # a GPU needs larger products to fill it
    sizes = sizes[:1] if args.quick else sizes
    ceilings = matmul_ceilings(sizes, 0.3 if args.quick else 1.0, device=args.device)
    if saved is not None:  # no MiniLM here: its encodings from the file, its timing not reported
        text, encoder = None, saved
    else:
        text = bench_text_encoder(1 if args.quick else 5)
        encoder = text.pop("encoder")
    loaded: dict[str, Loaded] = {}
    encodings: dict[int, Any] = {}
    results: list[tuple[str, Case, Case | None, dict[str, Any]]] = []
    ceiling_values = {k: v["gflops"] for k, v in ceilings.items()}
    target = None if args.no_write else args.results
    copies: dict[str, float] = {}
    for table, case, base in tqdm(rows_plan, desc="generation benchmark", file=sys.stderr):
        if case.model not in loaded:
            loaded[case.model] = load_model(case.model, device=case.device)
        if case.batch not in encodings:
            encodings[case.batch] = encode_batch(encoder, case.batch)
        if case.precision == "bf16" and case.model not in copies:
            copies[case.model] = bf16_copy_seconds(loaded[case.model])
        if case.keep_memory:  # process-wide and one-way: a process of its own
            r = bench_fresh_process(case, args, ceiling_values)
        else:
            r = bench_case(loaded[case.model], case, encodings[case.batch], ceiling_values, args.repeats,
                           args.min_repeats, args.case_seconds)
        results.append((table, case, base, r))
        tqdm.write(f"{r['label']}: {fmt_ci(r['s_per_motion'], r['s_per_motion_ci95'])} s/motion, "
                   f"{r['gflops']:.0f} GFLOP/s", file=sys.stderr)
        if target is not None:  # after every row, so a run that is stopped still leaves what it measured
            replace_section(target, section, format_report(info, command, ceilings, results, text, copies,
                                                           time.perf_counter() - start, len(rows_plan)))
    cold = []
    if not on_gpu and (args.cold or (args.compare and not chosen)):
        precisions = ["fp32"] if args.quick else ["fp32", "bf16"]
        cold = [bench_cold_start("dip", 120, args.threads, p, 1 if args.quick else 3) for p in precisions]
    threads, breakdown = [], []
    if args.compare and not args.quick and not on_gpu:
        ladders = [c for t, c, _, _ in results if t == "compare"]
        if args.fp32_only:  # what `generate` runs on such a CPU: fp32 with SDPA (and DiP's K/V cache), not compiled
            fast = [c for c in ladders if c.sdpa and (c.cache_text or c.arch == "mdm") and not c.compile
                    and not c.keep_memory]  # fmt: skip
            defaults = [c for c in fast if c.batch == 1]
            ends = [c for c in fast if c.model != "dip_default"]
        else:  # the default (packed bf16, not compiled) rung of each batch-1 ladder; batch 32's at paper size
            defaults = [c for c in ladders if c.batch == 1 and c.packed_weights and not c.fused]
            ends = [c for c in ladders if c.batch > 1 and c.model != "dip_default" and c.packed_weights
                    and not c.fused]  # fmt: skip
        threads = bench_thread_settings(defaults, args, ceiling_values)
        breakdown = [time_breakdown(loaded[c.model], c, encodings[c.batch]) for c in ends]
    wall_s = time.perf_counter() - start
    report = format_report(info, command, ceilings, results, text, copies, wall_s, cold=cold, threads=threads,
                           breakdown=breakdown)
    if args.store is not None:
        write_store(args.store, section, info, command, ceilings, results, text, copies, wall_s, cold, threads,
                    breakdown)
        print(f"wrote the store {args.store}", file=sys.stderr)
    print(f"## {section}\n\n{report}")
    if target is not None:
        replace_section(target, section, report)
        print(f"wrote the '{section}' section of {target}", file=sys.stderr)
    if args.json is not None:
        args.json.write_text(json.dumps({"machine": info, "command": command, "ceilings": ceilings,
                                         "text_encoder": text, "bf16_copy_s": copies, "cold_start": cold,
                                         "thread_settings": threads, "time_breakdown": breakdown,
                                         "rows": [{"table": t, "base": b.label() if b else None, **r}
                                                  for t, _, b, r in results]}, indent=1, default=str))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
