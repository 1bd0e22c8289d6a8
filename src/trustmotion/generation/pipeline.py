"""Text to motion end to end: a generator bundle (``generation.bundle``) -> denoiser + sampler (the rollouts of
``generation.rollout``) -> features, joints, files; and the user-facing ``generate``, which puts the prompt
gate (``generation.gate``) in front.
"""

from __future__ import annotations

import json
import math
import re
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch

from trustmotion.errors import TrustmotionError
from trustmotion.generation.bundle import BUNDLE_FORMAT, STATS_PREFIX, bundled_path

FPS = 20
MAX_PROMPT_TOKENS = 64  # the MiniLM encoder reads at most 64 word pieces
DIP_MAX_FRAMES = 60 * FPS  # autoregressive rollout: one minute is the documented limit


@dataclass
class MotionBatch:
    """Generated motions: un-normalised HumanML3D features per sample, with their prompts."""

    texts: list[str]
    features: list[np.ndarray]  # (T_i, 263)
    fps: int = FPS
    timings: dict[str, float] = field(default_factory=dict)
    prompts: list[list[str]] | None = None  # per-chunk prompts (DiP), when given
    safety: list[dict] | None = None  # the prompt gate's verdicts (generation.gate.GateVerdict.to_json), if gated
    edit: dict[str, Any] | None = None  # an edit's mode, constraint errors per motion and its path (methods.edit)
    # per motion (yaw about +Y in radians, x, z in metres): where joints() puts it on the floor; features always
    # start at the origin facing +Z (None: there)
    placement: list[tuple[float, float, float]] | None = None

    @property
    def lengths(self) -> list[int]:
        return [int(f.shape[0]) for f in self.features]

    def joints(self) -> list[np.ndarray]:
        from trustmotion.motion.features import features_to_joints
        from trustmotion.motion.skeleton import rotate_xz

        joints = [features_to_joints(f).astype(np.float32) for f in self.features]
        for j, (yaw, x, z) in zip(joints, self.placement or [], strict=False):
            j[..., [0, 2]] = rotate_xz(j[..., [0, 2]], yaw) + np.array([x, z], dtype=np.float32)
        return joints

    def planned_paths(self, out_dir: str | Path, video: str | None = "mp4") -> dict[str, Any]:
        """The files ``save(out_dir, video=...)`` writes (``results``, ``joints``, ``bvh`` and ``video`` lists)."""
        return planned_paths(out_dir, len(self.features), video)

    def save(self, out_dir: str | Path | None = None, *, video: str | None = "mp4",
             overwrite: bool = False) -> dict[str, Any]:
        """Write ``results.npy`` (MDM layout), ``joints.npy`` and per sample ``motion[_k].bvh`` and a video.

        ``out_dir`` None: a new numbered folder under ./generated (``paths.new_run_dir``), so a second call
        never touches the first one's files. Existing files are never replaced unless ``overwrite``; the
        check happens before anything is written. ``results.npy`` carries ``metadata`` (the prompt gate's
        verdicts, ``safety``). Returns the paths written (and ``folder``).
        """
        from trustmotion.motion.bvh import write_bvh
        from trustmotion.motion.render import render_to
        from trustmotion.motion.results import save_results
        from trustmotion.paths import new_run_dir

        if out_dir is None:
            out_dir = new_run_dir(self.texts[0] if self.texts else "motion")
        planned = check_outputs(out_dir, len(self.features), video, overwrite=overwrite)
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        if overwrite:  # an earlier run's extra motions must not sit beside this run's results.npy
            keep = {p.name for p in [*planned["bvh"], *planned["video"]]}
            for p in out.iterdir():
                if MOTION_FILE.match(p.name) and p.name not in keep and p.is_file():
                    p.unlink()
        joints = self.joints()
        metadata = {"generator": "trustmotion", "fps": self.fps, "safety": self.safety}
        if self.edit is not None:
            metadata["edit"] = self.edit
        save_results(planned["results"], joints, self.texts, self.lengths, overwrite=overwrite, metadata=metadata)
        longest = max(self.lengths)
        padded = np.zeros((len(joints), longest, 22, 3), dtype=np.float32)
        for k, j in enumerate(joints):
            padded[k, : len(j)] = j
        np.save(planned["joints"], padded)
        for path, j in zip(planned["bvh"], joints, strict=True):
            write_bvh(j, path, fps=self.fps, overwrite=overwrite)
        for path, j, text in zip(planned["video"], joints, self.texts, strict=False):  # none when video=None
            render_to(j, path, title=text, fps=self.fps, overwrite=overwrite)
        return {"folder": str(out), "results": str(planned["results"]), "joints": str(planned["joints"]),
                "bvh": [str(p) for p in planned["bvh"]], "video": [str(p) for p in planned["video"]]}


MOTION_FILE = re.compile(r"^motion(_\d{2})?\.(bvh|mp4|gif|png)$")  # what save() names its per-motion files


def planned_paths(out_dir: str | Path, n: int, video: str | None = "mp4") -> dict[str, Any]:
    """The files ``MotionBatch.save`` writes for ``n`` motions into ``out_dir``."""
    out = Path(out_dir)
    names = ["motion"] if n == 1 else [f"motion_{k:02d}" for k in range(n)]
    return {"results": out / "results.npy", "joints": out / "joints.npy",
            "bvh": [out / f"{name}.bvh" for name in names],
            "video": [out / f"{name}.{video}" for name in names] if video else []}


def check_outputs(out_dir: str | Path, n: int, video: str | None = "mp4", *, overwrite: bool = False
                  ) -> dict[str, Any]:
    """``planned_paths`` after checking they can be written: ``out_dir`` is not a file (nor a broken link), it or
    its nearest existing parent is writable, and no planned file exists unless ``overwrite``
    (``errors.OutputExistsError``). Callers run it before generating, so a bad output place costs no
    generation."""
    import os

    from trustmotion.errors import OutputExistsError

    out = Path(out_dir)
    for place in (out, *out.parents):
        if place.is_symlink() and not place.exists():
            raise OutputExistsError(place, "is a broken symbolic link", replaceable=False)
        if place.exists() and not place.is_dir():
            raise OutputExistsError(place, "is a file, not a folder", replaceable=False)
    existing = next(p for p in (out, *out.parents, Path(".")) if p.exists())
    if not os.access(existing, os.W_OK | os.X_OK):
        raise TrustmotionError(f"cannot write into {existing} (permission denied)")
    planned = planned_paths(out, n, video)
    files = [planned["results"], planned["joints"], *planned["bvh"], *planned["video"]]
    for p in files:
        if p.exists() and (not overwrite or p.is_dir()):
            raise OutputExistsError(p, "exists" if not p.is_dir() else "is a folder", replaceable=not p.is_dir())
    return planned


def clean_prompt(text: str) -> str:
    """The prompt with control characters removed and runs of white space made one space."""
    from trustmotion.text.clean import clean_line

    if not isinstance(text, str):
        raise TrustmotionError(f"prompt must be a string, got {type(text).__name__}")
    return clean_line(text)


def check_prompt(text: str, count_tokens: Callable[[str], int] | None = None) -> str:
    """The prompt cleaned (``clean_prompt``), or a clear error for an empty or over-long prompt."""
    stripped = clean_prompt(text)
    if not stripped:
        raise TrustmotionError("prompt is empty")
    n_tokens = count_tokens(stripped) if count_tokens is not None else len(stripped.split())
    if n_tokens > MAX_PROMPT_TOKENS:
        raise TrustmotionError(
            f"prompt is too long ({n_tokens} tokens; the text encoder reads at most {MAX_PROMPT_TOKENS})"
        )
    return stripped


def sampling_schedule(config: dict[str, Any], steps: int | None = None) -> Any:
    """The schedule a generator of ``config`` samples with: its training schedule respaced to ``steps`` (default
    the config's ``sample_steps``). ``Generator.sampling_schedule`` for a loaded bundle; a trainer that samples
    from the network it trains (SoPo's online samples) takes it from here."""
    from trustmotion.diffusion.schedule import cosine_schedule, respace

    n = int(config["diffusion"]["sample_steps"]) if steps is None else int(steps)
    schedule = cosine_schedule(int(config["diffusion"]["num_steps"]))
    return schedule if n == schedule.num_steps else respace(schedule, n)


class Generator:
    """A loaded bundle: ``generate(prompts, lengths, seed=...) -> MotionBatch``."""

    def __init__(self, path: str | Path, *, precision: str = "fp32", pack_weights: bool = True,
                 attention: str = "auto", device: str = "cpu") -> None:
        from trustmotion.models.attention import KERNELS, set_attention_kernel
        from trustmotion.models.build import build_model
        from trustmotion.models.weights import read_weights
        from trustmotion.runtime import resolve_device

        self.device = resolve_device(str(device))  # before reading: a bad --device fails fast

        self.path = Path(path)
        if not self.path.is_file():
            raise TrustmotionError(f"model not found: {self.path}")
        config, tensors, meta = read_weights(self.path, what="trustmotion generator bundle")
        if meta.get("format") != BUNDLE_FORMAT:
            raise TrustmotionError(f"{self.path}: not a trustmotion generator bundle (no generator metadata)")
        self.config = config
        self.recipe = json.loads(meta.get("recipe", "{}"))
        self.step = int(meta.get("step", 0))
        stats = {k[len(STATS_PREFIX):]: v.float() for k, v in tensors.items() if k.startswith(STATS_PREFIX)}
        weights = {k: v.float() if v.is_floating_point() else v for k, v in tensors.items()
                   if not k.startswith(STATS_PREFIX)}
        self.model = build_model(self.config)
        try:
            self.model.load_state_dict(weights)
        except RuntimeError as exc:
            first = str(exc).splitlines()[0]
            raise TrustmotionError(f"{self.path}: weights do not match its config ({first})") from exc
        self.model.to(self.device).eval()
        if attention not in KERNELS:
            raise TrustmotionError(f"attention kernel must be one of {', '.join(KERNELS)}, got {attention!r}")
        self.attention = attention
        set_attention_kernel(self.model, attention)
        self.mean, self.std, self.rest_pose = stats["mean"], stats["std"], stats["rest_pose"]
        self.arch = self.config["model"]["arch"]
        from trustmotion.models.build import PRECISIONS
        from trustmotion.runtime import resolve_precision

        if precision not in (*PRECISIONS, "auto"):
            raise TrustmotionError(f"precision must be one of {', '.join(PRECISIONS)} or auto, got {precision!r}")
        self.requested_precision = precision
        self.precision = precision = resolve_precision(precision, self.device)  # "auto": bf16 where native
        self.packed_linears = 0
        self.bf16_products: str | None = None  # bf16 only: how the linear products are taken (models.packed)
        if precision == "bf16":  # convert once; the denoiser then uses the bf16 weights without copying
            from trustmotion.models.packed import default_products, pack_linears

            self.model.to(torch.bfloat16)
            self.packed_linears = pack_linears(self.model) if pack_weights else 0  # 0 off the CPU
            self.bf16_products = default_products() if self.packed_linears else "torch"
        self._encoder = None

    @property
    def encoder(self):  # noqa: ANN201 - trustmotion.text.encoder.TextEncoder, imported lazily
        if self._encoder is None:
            from trustmotion.text.encoder import load_text_encoder

            self._encoder = load_text_encoder()
        return self._encoder

    @property
    def max_frames(self) -> int:
        return int(self.model.max_frames) if self.arch == "mdm" else DIP_MAX_FRAMES

    @property
    def default_guidance(self) -> float:
        return float(self.config["diffusion"]["guidance"])

    @property
    def default_steps(self) -> int:
        return int(self.config["diffusion"]["sample_steps"])

    def check_lengths(self, lengths: Sequence[int]) -> None:
        """A clear error for a motion length this model cannot generate."""
        for n in lengths:
            if int(n) < 1:
                raise TrustmotionError(f"motion length must be positive, got {n} frames")
            if int(n) > self.max_frames:
                raise TrustmotionError(
                    f"motion length {n} frames ({n / FPS:.1f} s) exceeds this model's limit of "
                    f"{self.max_frames} frames ({self.max_frames / FPS:.1f} s)"
                )

    def _noise(self, seed: int | Sequence[int], rows_per_seed: Sequence[int] | None, lengths: list[int]) -> Any:
        """The sampling noise: one generator for the batch, or ``NoiseGroups`` for stacked requests. Drawn on
        the model's device (a CPU generator would draw every step's noise on the CPU and copy it over), so a
        seed means the same motion on one device, not across devices."""
        from trustmotion.diffusion.samplers import NoiseGroups

        if isinstance(seed, int | np.integer):
            if rows_per_seed is not None:
                raise TrustmotionError("rows_per_seed needs a list of seeds")
            return torch.Generator(device=self.device).manual_seed(int(seed))
        seeds = [int(s) for s in seed]
        rows = [1] * len(seeds) if rows_per_seed is None else [int(r) for r in rows_per_seed]
        if len(rows) != len(seeds) or min(rows, default=0) < 1 or sum(rows) != len(lengths):
            raise TrustmotionError(f"need one positive row count per seed covering the {len(lengths)} prompts, "
                                   f"got {rows} for {len(seeds)} seeds")
        starts = np.cumsum([0, *rows])
        # MDM draws a request's noise with its own longest length (DiP's chunks are all one shape)
        frames = [None if self.arch == "dip" else max(lengths[a:b]) for a, b in zip(starts[:-1], starts[1:],
                                                                                    strict=True)]
        gens = [torch.Generator(device=self.device).manual_seed(s) for s in seeds]
        return NoiseGroups(tuple(gens), tuple(rows), tuple(frames))

    def denormalise(self, x: torch.Tensor) -> torch.Tensor:
        return x * self.std + self.mean

    def sampling_schedule(self, steps: int | None = None) -> Any:
        """The schedule ``generate`` samples with: the training schedule respaced to ``steps`` (default the
        model's); hooks that need the noise level of a step (ReAlign, editing) take it from here."""
        return sampling_schedule(self.config, steps)

    def dip_prefix(self, prefix: Any, batch: int) -> torch.Tensor:
        """DiP's first prefix, normalised (batch, P, 263), from un-normalised features: (P, 263) for every
        sample or (batch, P, 263); fewer than P frames are padded in front with copies of the first."""
        from trustmotion.motion.features import validate_features

        if self.arch != "dip":
            raise TrustmotionError("a prefix to continue from needs the DiP model (model \"dip\")")
        x = torch.as_tensor(np.asarray(validate_features(prefix, "prefix"), dtype=np.float32))
        if x.ndim == 2:
            x = x.expand(batch, *x.shape)
        if x.ndim != 3 or x.shape[0] != batch or x.shape[1] < 1:
            raise TrustmotionError(f"prefix: expected ({batch}, frames, 263) or (frames, 263) features, "
                                   f"got {tuple(x.shape)}")
        p = int(self.model.prefix_len)
        x = x[:, -p:]
        if x.shape[1] < p:
            x = torch.cat([x[:, :1].expand(batch, p - x.shape[1], x.shape[2]), x], 1)
        return ((x - self.mean) / self.std).contiguous()

    def generate(
        self,
        prompts: Sequence[str | Sequence[str]],
        lengths: Sequence[int],
        *,
        seed: int | Sequence[int] = 0,
        rows_per_seed: Sequence[int] | None = None,
        guidance: float | None = None,
        steps: int | None = None,
        sampler: str = "ddpm",
        step_hook: Callable[..., torch.Tensor] | None = None,
        progress: Callable[[int, int], None] | None = None,
        prefix: Any = None,
    ) -> MotionBatch:
        """One motion per prompt; a prompt may be a list (one per 40-frame chunk, DiP only).

        ``prefix`` (DiP only): un-normalised features (P, 263) or (B, P, 263) the motions continue from instead
        of the standing rest pose (``dip_prefix``); they are not part of the returned motions.

        ``seed`` a list: the batch stacks independent requests, request ``g`` being the next ``rows_per_seed[g]``
        prompts (default one each) with seed ``seed[g]``; each gets the motions it would get generated alone
        (``diffusion.samplers.NoiseGroups``; up to float rounding). ``progress(k, n)``: ``k`` of ``n`` denoising
        steps done (DiP: over all its chunks).

        The generator itself, without the prompt gate: the evaluation protocol measures it on corpus captions
        (unsafe contents included). User-facing generation (``trustmotion.generate``, the CLI) gates first.
        """
        from trustmotion.diffusion.samplers import make_sampler

        if len(prompts) != len(lengths) or not prompts:
            raise TrustmotionError(f"need one length per prompt, got {len(prompts)} prompts and {len(lengths)} lengths")
        tok = getattr(self.encoder, "count_tokens", None)
        clean: list[str | list[str]] = []
        for p in prompts:
            if isinstance(p, str):
                clean.append(check_prompt(p, tok))
            else:
                if self.arch != "dip":
                    raise TrustmotionError("per-chunk prompts need the DiP model (model \"dip\")")
                if not p:
                    raise TrustmotionError("an empty list of per-chunk prompts was given")
                clean.append([check_prompt(q, tok) for q in p])
        self.check_lengths(lengths)
        first = None if prefix is None else self.dip_prefix(prefix, len(clean))
        guidance = self.default_guidance if guidance is None else float(guidance)
        kwargs: dict[str, Any] = {}
        if step_hook is not None:
            kwargs["step_hook"] = step_hook
        sample = make_sampler(sampler, self.sampling_schedule(steps))
        gen = self._noise(seed, rows_per_seed, [int(n) for n in lengths])
        if progress is not None:  # steps of every sampler call (DiP: one call per chunk)
            n_chunks = math.ceil(max(int(n) for n in lengths) / self.model.chunk_len) if self.arch == "dip" else 1
            finished = [0]  # sampler calls finished

            def step_done(k: int, n: int) -> None:
                progress(finished[0] * n + k, n * n_chunks)
                if k == n:
                    finished[0] += 1

            kwargs["callback"] = step_done
        t0 = time.perf_counter()
        with torch.inference_mode(step_hook is None):
            if self.arch == "dip":
                from trustmotion.generation.rollout import dip_generate

                x = dip_generate(
                    self.model, sample, clean, max(int(n) for n in lengths), encode=self.encoder.encode,
                    prefix=first, rest_pose=self.rest_pose, guidance=guidance, generator=gen,
                    precision=self.precision, **kwargs,
                )
            else:
                from trustmotion.generation.rollout import mdm_generate

                pooled = self.encoder.encode(list(clean)).pooled
                x = mdm_generate(self.model, sample, pooled, [int(n) for n in lengths], guidance=guidance,
                                 generator=gen, precision=self.precision, **kwargs)
        feats = self.denormalise(x.detach().float().cpu()).numpy()
        elapsed = time.perf_counter() - t0
        out = [feats[k, : int(n)].astype(np.float32) for k, n in enumerate(lengths)]
        texts = [p if isinstance(p, str) else " / ".join(p) for p in clean]
        per_chunk = [p for p in clean if not isinstance(p, str)]
        return MotionBatch(texts, out, timings={"generate_s": elapsed},
                           prompts=[p if isinstance(p, list) else [p] for p in clean] if per_chunk else None)


_LOADED: dict[tuple[str, str, bool, str, str], Generator] = {}


def load_generator(model: str = "dip", *, precision: str = "fp32", pack_weights: bool = True,
                   attention: str = "auto", device: str = "cpu") -> Generator:  # fmt: skip
    """The generator of a bundled name ("dip", "mdm") or a bundle path; cached per process.

    ``pack_weights``: with ``precision="bf16"``, pre-pack the linear weights for oneDNN (models.packed).
    ``attention``: "auto" (default) takes batched products instead of SDPA for short bf16 batches, where they
    are faster with the same quality (models.attention; RESULTS.md); "sdpa" always uses SDPA.
    ``device``: "cpu" (default), "cuda", "cuda:N" or "mps"; the text encoder stays on the CPU.
    ``precision``: "fp32" (default), "bf16-autocast", "bf16", or "auto": bf16 where ``device`` runs it natively
    (``runtime.native_bf16``), else fp32; ``Generator.precision`` is then the one chosen.
    """
    path = bundled_path(model)
    key = (str(path.resolve()), precision, bool(pack_weights), attention, str(device))
    if key not in _LOADED:
        _LOADED[key] = Generator(path, precision=precision, pack_weights=pack_weights, attention=attention,
                                 device=device)
    return _LOADED[key]


MAX_SECONDS = 3600.0  # no model here goes near it; each says its own limit (check_lengths)


def seconds_to_frames(seconds: float) -> int:
    if not isinstance(seconds, int | float) or not math.isfinite(seconds) or seconds <= 0:
        raise TrustmotionError(f"seconds must be a positive number, got {seconds}", param="seconds")
    if seconds > MAX_SECONDS:  # before any arithmetic: 1e308 seconds would overflow the frame count
        raise TrustmotionError(f"seconds must be at most {MAX_SECONDS:g} (an hour), got {seconds:g}", param="seconds")
    return max(1, round(seconds * FPS))


def generate(
    texts: str | Sequence[str | Sequence[str]],
    seconds: float = 6.0,
    model: str = "dip",
    *,
    seed: int = 0,
    num_samples: int = 1,
    guidance: float | None = None,
    steps: int | None = None,
    device: str = "cpu",
    precision: str = "fp32",
    prompt_gate: bool = True,
    rewrite_unsafe: bool = False,
) -> MotionBatch:
    """Python API: ``trustmotion.generate("a person waves with both hands", seconds=6)``.

    ``num_samples`` motions per prompt (different noise), returned prompt-major like MDM's samples;
    ``device`` runs the generator there ("cuda", ...; see ``load_generator``); ``precision`` "fp32" (the
    reference path), "bf16" or "auto" (bf16 where the device runs it natively, else fp32).

    Every prompt passes the prompt gate first (``trustmotion.generation.gate``): a level-3 (unsafe) prompt raises
    ``PromptRefused`` (its ``verdicts`` say why), or with ``rewrite_unsafe=True`` is generated from the safety
    engine's safe rewrite; a level-2 prompt is generated from its span rewrite. The verdicts are in
    ``MotionBatch.safety`` and in the saved ``results.npy``. ``prompt_gate=False`` is a research switch that
    measures the generator alone (it warns on stderr).
    """
    import sys

    from trustmotion.generation.gate import UNGATED_NOTE, gated_prompts

    if isinstance(texts, str):
        texts = [texts]
    if num_samples < 1:
        raise TrustmotionError(f"num_samples must be at least 1, got {num_samples}")
    n = seconds_to_frames(seconds)
    gen = load_generator(model, precision=precision, device=device)
    gen.check_lengths([n])  # bad lengths, empty and over-long prompts fail before the gate
    tok = getattr(gen.encoder, "count_tokens", None)
    cleaned = [check_prompt(t, tok) if isinstance(t, str) else [check_prompt(q, tok) for q in t] for t in texts]
    if not prompt_gate:
        print(UNGATED_NOTE, file=sys.stderr)
    used, verdicts = gated_prompts(cleaned, gate=prompt_gate, rewrite_unsafe=rewrite_unsafe,
                                   hint="; rewrite_unsafe=True generates its safe rewrite instead")
    prompts = [t for t in used for _ in range(num_samples)]
    batch = gen.generate(prompts, [n] * len(prompts), seed=seed, guidance=guidance, steps=steps)
    batch.safety = [v.to_json() for v in verdicts]
    return batch
