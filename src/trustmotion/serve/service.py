"""The generation service behind ``trustmotion serve``, without HTTP: requests are checked and gated at once,
queued, and run by worker threads in dynamic batches; every job lives in a folder of the store so that a
restart keeps finished and queued jobs and says clearly which ones it lost (those it was generating).

- Dynamic batching: a worker takes the oldest queued job, waits up to ``batch_window_s`` for more, and runs every
  compatible queued job (same model, guidance, ReAlign switch and, for DiP, number of chunks) in one forward of
  at most ``max_batch_rows`` motions. Each job keeps its own seed (``Generator.generate`` with a list of seeds),
  so a motion does not depend on what it was batched with.
- Bounds: queued motions (``max_queue_rows``: beyond it ``QueueFull``, an HTTP 503), finished jobs kept
  (``keep_jobs``, ``keep_seconds``, ``keep_bytes``: the oldest go first); nothing else grows.
- Edits (``methods.edit``: in-betweening, completion, body parts, a root path) are jobs too (``submit_edit``):
  checked, gated and queued the same way, each run alone (its constraint is its own) by
  ``methods.edit.edit_from_constraint``, so that it is the motion ``edit_with`` makes for the same request.
- Store layout: ``<store>/jobs/<id>/job.json`` (status, request, verdicts, timings), ``joints.npy`` (N, T, 22, 3)
  float32 once done; an edit's given motions in ``given.npz`` (written before ``job.json``); ``results.npy``,
  ``motion_<k>.bvh`` and ``motion_<k>.mp4`` are made on request. Every file is written to a temporary name and
  renamed, so a reader never sees a part of one.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import os
import secrets
import shutil
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field, fields
from pathlib import Path
from typing import Any, Literal

import numpy as np

from trustmotion.errors import TrustmotionError
from trustmotion.generation.pipeline import FPS

log = logging.getLogger("trustmotion.serve")

FINISHED = ("done", "failed")
LOST = "the server stopped while generating this job; submit it again"
GIVEN_LOST = "the store has lost this edit's given motions (given.npz); submit it again"
GIVEN_FILE = "given.npz"  # an edit's given motions, as checked when it came in
JOB_ID_CHARS = set("0123456789abcdef")


class QueueFull(TrustmotionError):
    """Too many motions are waiting; ``retry_after`` seconds is an estimate of when there is room."""

    def __init__(self, retry_after: int) -> None:
        self.retry_after = retry_after
        super().__init__(f"the generation queue is full; retry in about {retry_after} s")


class FileFault(RuntimeError):
    """A finished job's file could not be made (a renderer or disk fault): the server's fault, not the request's."""


@dataclass
class ServeSettings:
    store: Path
    models: tuple[str, ...] = ("dip",)
    precision: str = "fp32"
    workers: int = 1
    batch_window_s: float = 0.05
    max_batch_rows: int = 16
    max_queue_rows: int = 64
    max_samples: int = 8
    max_prompt_chars: int = 1000
    max_chunk_prompts: int = 30
    max_guidance: float = 30.0
    keep_jobs: int = 512
    keep_seconds: float = 3600.0
    keep_bytes: int = 1 << 30
    text_cache_size: int = 4096  # prompts whose encodings the text encoder keeps

    def check(self) -> None:
        if self.workers < 1:
            raise TrustmotionError(f"workers must be at least 1, got {self.workers}", param="workers")
        if not 1 <= self.max_samples <= self.max_batch_rows <= self.max_queue_rows:
            raise TrustmotionError("need 1 <= max_samples <= max_batch_rows <= max_queue_rows")
        if not self.models:
            raise TrustmotionError("no model to serve", param="model")


@dataclass
class MotionRequest:
    """What a client asks for (the HTTP body, checked by ``Service.submit``)."""

    prompt: str | None = None
    prompts: list[str] | None = None  # DiP: one per 40-frame chunk
    seconds: float = 6.0
    seed: int = 0
    num_samples: int = 1
    model: str | None = None  # None: the first served model
    guidance: float | None = None  # None: the model's own
    realign: bool = False
    rewrite_unsafe: bool = False


@dataclass
class EditRequest:
    """An edit a client asks for (``methods.edit.build_constraint``'s inputs; checked by ``Service.submit_edit``).
    ``motion`` and ``end``: joints (T, 22, 3) in metres at 20 fps or features (T, 263), as nested lists or arrays,
    or ``{"job": id, "sample": k}``, a sample of a finished job of the same owner. Fields a mode does not use
    stay None (``before`` and ``keep`` default to False and "lower" where used)."""

    mode: str
    prompt: str
    motion: Any = None
    end: Any = None
    seconds: float | None = None
    before: bool | None = None
    keep: str | int | list[int | str] | None = None
    path: list[list[float]] | None = None  # floor points [x, z] in metres
    seed: int = 0
    num_samples: int = 1
    model: str | None = None
    guidance: float | None = None
    realign: bool = False
    rewrite_unsafe: bool = False


@dataclass
class Job:
    id: str
    request: dict
    owner: str | None
    model: str
    frames: int
    prompt_used: str | list[str]  # what the generator gets, after the gate
    safety: list[dict]
    created: float
    status: str = "queued"
    step: int = 0
    total_steps: int = 0
    error: str | None = None
    started: float | None = None
    finished: float | None = None
    timings: dict[str, float] = field(default_factory=dict)
    texts: list[str] = field(default_factory=list)
    bytes: int = 0  # what its folder holds, counted as files are written (eviction reads it, not the disk)
    kind: str = "motion"  # or "edit" (absent from the records of older stores: motions)
    edit: dict | None = None  # once an edit is done: its mode, constraint errors per sample and path

    @property
    def rows(self) -> int:
        return int(self.request["num_samples"])

    def public(self) -> dict[str, Any]:
        """The job as a client sees it (no owner)."""
        out = {"id": self.id, "status": self.status, "model": self.model, "frames": self.frames,
               "seconds": self.frames / FPS, "num_samples": self.rows, "request": self.request,
               "generated_from": self.prompt_used, "safety": self.safety,
               "progress": {"step": self.step, "total": self.total_steps}, "created": self.created,
               "timings": self.timings, "kind": self.kind}
        if self.error is not None:
            out["error"] = self.error
        if self.edit is not None:
            out["edit"] = self.edit
        return out

    def record(self) -> dict[str, Any]:
        return asdict(self)


def owner_of(api_key: str | None) -> str | None:
    """What a job stores of its owner's key (a hash, never the key)."""
    return None if api_key is None else hashlib.sha256(api_key.encode()).hexdigest()[:32]


def _atomic_write(path: Path, write: Callable[[Path], Any]) -> Path:
    """``write(tmp)`` into a temporary file beside ``path``, then rename it into place."""
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=path.suffix)
    os.close(fd)
    try:
        write(Path(tmp))
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return path


def _write_json(path: Path, obj: dict) -> None:
    from trustmotion.models.weights import atomic_write_text

    atomic_write_text(path, json.dumps(obj))


class Service:
    """Loaded generators, the job store and the workers. ``start()`` loads and starts; ``stop()`` stops."""

    def __init__(self, settings: ServeSettings, *, load: Callable[[str, str], Any] | None = None) -> None:
        settings.check()
        self.settings = settings
        self.jobs_dir = Path(settings.store) / "jobs"
        self._load = load
        self.generators: dict[str, Any] = {}
        self._jobs: dict[str, Job] = {}
        self._queue: list[Job] = []
        self._cond = threading.Condition()
        self._gate_lock = threading.Lock()  # the safety engine's models are not shared between threads
        self._realign: Any = None
        self._realign_lock = threading.Lock()
        self._file_locks: dict[str, threading.Lock] = {}  # one per job: a render blocks only its own job
        self._threads: list[threading.Thread] = []
        self._stopping = False
        self.last_batch_s = 1.0

    # ------------------------------------------------------------------ life cycle
    def load(self) -> None:
        """Load the models and read the store (``start`` does it too); without workers nothing is generated."""
        from trustmotion.generation.pipeline import load_generator

        if self.generators:
            return
        load = self._load or (lambda name, precision: load_generator(name, precision=precision))
        for name in self.settings.models:
            self.generators[name] = load(name, self.settings.precision)
        for gen in self.generators.values():  # the text encoder loads now, not on the first request
            gen.encoder.cache_size = self.settings.text_cache_size
        self.jobs_dir.mkdir(parents=True, exist_ok=True)
        self._recover()

    def start(self) -> None:
        self.load()
        self._stopping = False
        self._threads = []
        for k in range(self.settings.workers):
            t = threading.Thread(target=self._work, name=f"trustmotion-worker-{k}", daemon=True)
            t.start()
            self._threads.append(t)

    def stop(self, timeout: float = 5.0) -> None:
        with self._cond:
            self._stopping = True
            self._cond.notify_all()
        for t in self._threads:  # kept: a stopped service is not alive()
            t.join(timeout)

    def _recover(self) -> None:
        """Read the store: finished jobs are kept, queued ones are queued again, and the ones a stopped server
        was generating (or whose result is missing) are marked lost."""
        for folder in sorted(self.jobs_dir.iterdir()):
            meta = folder / "job.json"
            for stray in folder.glob(".*"):  # temporary files of a write that was cut off
                stray.unlink(missing_ok=True)
            try:
                job = Job(**json.loads(meta.read_text()))
            except (OSError, ValueError, TypeError):
                log.warning("store: %s has no readable job.json; removed", folder.name)
                shutil.rmtree(folder, ignore_errors=True)
                continue
            job.bytes = sum(f.stat().st_size for f in folder.iterdir() if f.is_file())
            lost = None
            if job.status == "queued" and job.kind == "edit" and not (folder / GIVEN_FILE).is_file():
                lost = GIVEN_LOST
            elif job.status == "queued" and job.model in self.generators:  # not started: it runs after all
                self._queue.append(job)
            elif job.status not in FINISHED or (job.status == "done" and not (folder / "joints.npy").is_file()):
                lost = LOST
            if lost is not None:
                job.status, job.error, job.finished = "failed", lost, time.time()
                _write_json(meta, job.record())
            self._jobs[job.id] = job
        self._queue.sort(key=lambda j: j.created)
        self._evict()

    # ------------------------------------------------------------------ requests
    def check_request(self, req: MotionRequest) -> tuple[str, Any, int, str | list[str]]:
        """(model name, generator, frames, cleaned prompt) or a clear error naming the field at fault."""
        from trustmotion.generation.pipeline import seconds_to_frames

        name, gen = self._checked_options(req)
        if (req.prompt is None) == (req.prompts is None):
            raise TrustmotionError("give either prompt or prompts (one per 2-second chunk, DiP only)",
                                   param="prompt")
        frames = seconds_to_frames(req.seconds)
        gen.check_lengths([frames])
        return name, gen, frames, self._checked_prompts(gen, name, req.prompt, req.prompts)

    def _checked_options(self, req: MotionRequest | EditRequest) -> tuple[str, Any]:
        """The model (name, generator) after checking the options motions and edits share."""
        s = self.settings
        name = req.model or s.models[0]
        if name not in self.generators:
            raise TrustmotionError(f"model {name!r} is not served here (served: {', '.join(self.generators)})",
                                   param="model")
        if not 1 <= req.num_samples <= s.max_samples:
            raise TrustmotionError(f"num_samples must be between 1 and {s.max_samples}, got {req.num_samples}",
                                   param="num_samples")
        if req.guidance is not None and not (math.isfinite(req.guidance) and 0 <= req.guidance <= s.max_guidance):
            raise TrustmotionError(f"guidance must be between 0 and {s.max_guidance:g}, got {req.guidance}",
                                   param="guidance")
        return name, self.generators[name]

    def _checked_prompts(self, gen: Any, name: str, prompt: str | None,
                         prompts: list[str] | None) -> str | list[str]:  # fmt: skip
        """The cleaned ``prompt``, or ``prompts`` (DiP's per-chunk ones), within the service's limits."""
        from trustmotion.generation.pipeline import check_prompt

        s = self.settings
        given = [prompt] if prompt is not None else list(prompts or [])
        if prompts is not None and not 1 <= len(given) <= s.max_chunk_prompts:
            raise TrustmotionError(f"prompts must hold 1 to {s.max_chunk_prompts} prompts, got {len(given)}",
                                   param="prompts")
        if prompts is not None and gen.arch != "dip":
            raise TrustmotionError(f"per-chunk prompts need a DiP model; {name!r} is {gen.arch}", param="prompts")
        for p in given:
            if len(p) > s.max_prompt_chars:
                raise TrustmotionError(f"prompt is too long ({len(p)} characters; at most {s.max_prompt_chars})",
                                       param="prompt")
        tok = getattr(gen.encoder, "count_tokens", None)
        cleaned = [check_prompt(p, tok) for p in given]
        return cleaned[0] if prompt is not None else cleaned

    def check_edit(self, req: EditRequest, owner: str | None = None) -> tuple[str, int, str, dict, dict]:
        """(model name, frames, cleaned prompt, the request as stored, the given motions as arrays) or a clear
        error naming the field at fault. A job's sample is read now: the edit keeps it if that job expires."""
        from trustmotion.methods.edit import MODE_NEEDS, MODE_OPTIONS, build_constraint

        name, gen = self._checked_options(req)
        if not isinstance(req.prompt, str):
            raise TrustmotionError("an edit needs a prompt (one text)", param="prompt")
        if req.mode in MODE_NEEDS:  # what the CLI's subcommand for the mode would not take either
            for k in ("motion", "end", "seconds", "before", "keep", "path"):
                if getattr(req, k) is not None and k not in MODE_NEEDS[req.mode] + MODE_OPTIONS[req.mode]:
                    raise TrustmotionError(f"{k} is not used by edit mode {req.mode!r}", param=k)
        given = {k: self._given_motion(getattr(req, k), k, owner) for k in ("motion", "end")
                 if getattr(req, k) is not None}
        keep = req.keep if req.keep is not None else "lower"
        constraint, _ = build_constraint(req.mode, gen, motion=given.get("motion"), end=given.get("end"),
                                         seconds=req.seconds, keep=keep, path=req.path, before=bool(req.before))
        gen.check_lengths([constraint.frames])
        if constraint.mask.all():
            raise TrustmotionError("keep: every joint is kept; nothing is left to generate", param="keep")
        prompt = str(self._checked_prompts(gen, name, req.prompt, None))
        request = {f.name: getattr(req, f.name) for f in fields(req)} | {"model": name}  # no copy of the motions
        for k, arr in given.items():  # the motion itself is in given.npz; the request says what it was
            ref = getattr(req, k)
            request[k] = {**({"job": ref["job"], "sample": ref.get("sample", 0)} if isinstance(ref, dict) else {}),
                          "shape": list(arr.shape)}
        if req.path is not None:
            request["path"] = np.asarray(req.path, dtype=np.float64).tolist()
        if req.mode == "body":
            request["keep"] = keep
        if req.mode == "complete":
            request["before"] = bool(req.before)
        return name, constraint.frames, prompt, request, given

    def _given_motion(self, value: Any, name: str, owner: str | None) -> np.ndarray:
        """A given motion as an array: the array given, or ``{"job": id, "sample": k}``, that job's sample
        (a finished job of the same owner; another's is no job, as for GET)."""
        if not isinstance(value, dict):
            try:
                return np.asarray(value, dtype=np.float64)
            except (TypeError, ValueError):
                raise TrustmotionError(f"{name}: not a numeric array of features or joints", param=name) from None
        job_id, sample = value.get("job"), value.get("sample", 0)
        if not isinstance(job_id, str) or set(value) - {"job", "sample"}:
            raise TrustmotionError(f"{name}: expected an array or {{\"job\": id, \"sample\": k}}", param=name)
        job = self.get(job_id, owner)
        if job is None:
            raise TrustmotionError(f"{name}: no job {job_id!r}", param=name)
        if job.status != "done":
            raise TrustmotionError(f"{name}: job {job_id} is {job.status}, not done", param=name)
        if not isinstance(sample, int) or isinstance(sample, bool) or not 0 <= sample < job.rows:
            raise TrustmotionError(f"{name}: sample must be between 0 and {job.rows - 1}, got {sample!r}",
                                   param=name)
        try:
            return self.joints(job)[sample]
        except FileNotFoundError:
            raise TrustmotionError(f"{name}: job {job_id} has just expired", param=name) from None

    def gate(self, prompt: str | list[str], rewrite_unsafe: bool) -> tuple[str | list[str], list[dict]]:
        """The safety gate, as ``trustmotion generate`` applies it; raises ``PromptRefused``."""
        from trustmotion.generation.gate import PromptRefused, gated_prompts

        with self._gate_lock:
            try:
                (used,), verdicts = gated_prompts([prompt], rewrite_unsafe=rewrite_unsafe,
                                                  hint="; ask with rewrite_unsafe=true to generate its safe rewrite")
            except PromptRefused as exc:
                for v in exc.verdicts:
                    log.info("safety: refused level=%s by=%s prompt=%r", v.level, v.decided_by, v.prompt[:200])
                raise
        for v in verdicts:
            log.info("safety: %s level=%s by=%s prompt=%r", v.action, v.level, v.decided_by, v.prompt[:200])
        return used, [v.to_json() for v in verdicts]

    def classify(self, prompt: str) -> dict:
        """The engine's verdict, as ``trustmotion safety classify --json`` prints it."""
        from trustmotion.text.safety.engine import classify_many

        with self._gate_lock:
            (c,) = classify_many([_clean(prompt)])
        return c.brief()

    def rewrite(self, prompt: str) -> dict:
        """The engine's safe rewrite, as ``trustmotion safety rewrite --json`` prints it."""
        from trustmotion.text.safety.rewriter import rewrite

        with self._gate_lock:
            return rewrite(_clean(prompt)).to_json()

    def submit(self, req: MotionRequest, owner: str | None = None) -> Job:
        """Check, gate and queue a request; the job is returned at once (``QueueFull``, ``PromptRefused`` and
        ``TrustmotionError`` for what cannot be queued)."""
        name, _, frames, prompt = self.check_request(req)
        return self._enqueue(req, {**asdict(req), "model": name}, owner, frames, prompt)

    def submit_edit(self, req: EditRequest, owner: str | None = None) -> Job:
        """``submit`` for an edit: its given motions are stored with it, so that it survives a restart."""
        name, frames, prompt, request, given = self.check_edit(req, owner)
        return self._enqueue(req, request, owner, frames, prompt, given=given)

    def _enqueue(self, req: MotionRequest | EditRequest, request: dict, owner: str | None, frames: int,
                 prompt: str | list[str], given: dict[str, np.ndarray] | None = None) -> Job:  # fmt: skip
        """Gate and queue a checked request as a new job (an edit when ``given`` holds its motions)."""
        if req.realign:
            self.realign()  # a missing reward model fails the request, not the worker
        with self._cond:  # refuse early, before the gate's work, when there is no room
            self._check_room(req.num_samples)
        used, safety = self.gate(prompt, req.rewrite_unsafe)
        job = Job(id=secrets.token_hex(16), request=request, owner=owner, model=request["model"], frames=frames,
                  prompt_used=used, safety=safety, created=time.time(), kind="motion" if given is None else "edit")
        folder = self.jobs_dir / job.id
        with self._cond:
            self._check_room(req.num_samples)
            folder.mkdir(parents=True)
            try:
                if given is not None:  # before job.json: a job in the store always has its motions
                    saved = _atomic_write(folder / GIVEN_FILE, lambda p: np.savez(p, **given))
                    job.bytes += saved.stat().st_size
                _write_json(folder / "job.json", job.record())
            except OSError:
                shutil.rmtree(folder, ignore_errors=True)
                raise
            self._jobs[job.id] = job
            self._queue.append(job)
            self._cond.notify_all()
        return job

    def _queued_rows(self) -> int:
        return sum(j.rows for j in self._queue)

    def _check_room(self, rows: int) -> None:
        queued = self._queued_rows()
        if queued + rows > self.settings.max_queue_rows:
            batches = math.ceil(queued / self.settings.max_batch_rows) / self.settings.workers
            raise QueueFull(max(1, math.ceil(batches * self.last_batch_s)))

    def get(self, job_id: str, owner: str | None = None) -> Job | None:
        """The job, or None when there is none (or it is another key's)."""
        job = self._jobs.get(job_id) if set(job_id) <= JOB_ID_CHARS else None
        if job is None or job.owner != owner:  # a job made without a key is not any key's
            return None
        return job

    def queue_rows(self) -> int:
        with self._cond:
            return self._queued_rows()

    def realign(self) -> Any:
        """The ReAlign guide factory (the bundled reward model), loaded on first use."""
        with self._realign_lock:
            if self._realign is None:
                from trustmotion.methods.realign import ReAlign

                self._realign = ReAlign.from_files()
            return self._realign

    # ------------------------------------------------------------------ workers
    @staticmethod
    def batch_key(job: Job, gen: Any) -> tuple:
        if job.kind == "edit":  # an edit runs alone
            return "edit", job.id
        chunks = math.ceil(job.frames / gen.model.chunk_len) if gen.arch == "dip" else 0
        return job.model, job.request["guidance"], bool(job.request["realign"]), chunks

    def _next_batch(self) -> list[Job] | None:
        s = self.settings
        with self._cond:
            while not self._queue and not self._stopping:
                self._cond.wait(1.0)
                self._evict()
            if self._stopping:
                return None
            first = self._queue[0]
            key = self.batch_key(first, self.generators[first.model])

            def compatible() -> list[Job]:
                picked, rows = [], 0
                for j in self._queue:
                    if self.batch_key(j, self.generators[j.model]) == key and rows + j.rows <= s.max_batch_rows:
                        picked.append(j)
                        rows += j.rows
                return picked

            deadline = first.created + s.batch_window_s
            while first.kind != "edit" and (left := deadline - time.time()) > 0 \
                    and sum(j.rows for j in compatible()) < s.max_batch_rows:  # fmt: skip
                self._cond.wait(left)
                if first not in self._queue:  # another worker took it
                    return []
            batch = compatible()
            for j in batch:
                self._queue.remove(j)
                j.status, j.started = "running", time.time()
            return batch

    def alive(self) -> bool:
        """Whether every worker thread started is still running (``/healthz`` says so)."""
        return all(t.is_alive() for t in self._threads)

    def _work(self) -> None:
        while True:
            batch = self._next_batch()
            if batch is None:
                return
            try:
                if batch:
                    self._run(batch)
            except Exception as exc:  # noqa: BLE001 - a fault of ours fails its batch, never the worker
                log.exception("worker: batch of %d job(s) failed", len(batch))
                for j in batch:
                    if j.status not in FINISHED:
                        self._finish(j, error=f"internal error: {exc}".splitlines()[0])

    def _run(self, batch: list[Job]) -> None:
        for j in batch:
            self._save(j)
        gen = self.generators[batch[0].model]
        prompts = [j.prompt_used for j in batch for _ in range(j.rows)]
        lengths = [j.frames for j in batch for _ in range(j.rows)]

        def progress(k: int, n: int) -> None:
            for j in batch:
                j.step, j.total_steps = k, n

        t0 = time.perf_counter()
        try:
            if batch[0].kind == "edit":
                (job,) = batch
                out = self._edit(job, gen, progress)
            else:
                hook = None
                if batch[0].request["realign"]:
                    hook = self.realign().hook(gen, prompts, lengths)
                out = gen.generate(prompts, lengths, seed=[j.request["seed"] for j in batch],
                                   rows_per_seed=[j.rows for j in batch], guidance=batch[0].request["guidance"],
                                   step_hook=hook, progress=progress)
            joints = out.joints()
        except Exception as exc:  # noqa: BLE001 - a failed batch fails its jobs, never the worker
            log.exception("batch of %d job(s) failed", len(batch))
            for j in batch:
                self._finish(j, error=f"generation failed: {exc}".splitlines()[0])
            return
        elapsed = time.perf_counter() - t0
        self.last_batch_s = elapsed
        start = 0
        for j in batch:
            rows = joints[start: start + j.rows]
            texts = out.texts[start: start + j.rows]
            start += j.rows
            j.timings = {"queued_s": round(j.started - j.created, 3), "generate_s": round(elapsed, 3),
                         "batch_motions": len(prompts)}
            try:
                arr = np.stack(rows).astype(np.float32)
                saved = _atomic_write(self.jobs_dir / j.id / "joints.npy", lambda p, a=arr: np.save(p, a))
                j.bytes += saved.stat().st_size
                j.texts = texts
                j.edit = out.edit  # None for motions; an edit runs alone, so the batch's is its own
                self._finish(j)
            except OSError as exc:
                self._finish(j, error=f"could not store the result: {exc}")

    def _edit(self, job: Job, gen: Any, progress: Callable[[int, int], None]) -> Any:
        """Generate an edit job (a ``MotionBatch``) from its stored request and given motions."""
        from trustmotion.methods.edit import build_constraint, edit_from_constraint

        r = job.request
        with np.load(self.jobs_dir / job.id / GIVEN_FILE, allow_pickle=False) as saved:
            given = {k: saved[k] for k in saved.files}
        constraint, placement = build_constraint(r["mode"], gen, motion=given.get("motion"), end=given.get("end"),
                                                 seconds=r["seconds"], keep=r["keep"], path=r["path"],
                                                 before=bool(r["before"]))
        return edit_from_constraint(gen, r["mode"], job.prompt_used, constraint, placement, path=r["path"],
                                    seed=r["seed"], num_samples=job.rows, guidance=r["guidance"],
                                    realign=self.realign() if r["realign"] else None, progress=progress)

    def _finish(self, job: Job, error: str | None = None) -> None:
        job.status = "failed" if error else "done"
        job.error, job.finished = error, time.time()
        if error is None:
            job.step = job.total_steps
        self._save(job)
        with self._cond:
            self._evict()

    def _save(self, job: Job) -> None:
        """Write the job's record; a failure is logged (the job lives on in memory), never raised."""
        try:
            _write_json(self.jobs_dir / job.id / "job.json", job.record())
        except OSError:
            log.exception("could not write job %s", job.id)

    def _evict(self) -> None:
        """Drop finished jobs past the keeping limits, oldest first (with the lock held, or before the workers
        start). A reader of an evicted job's files gets 404 (the routes catch the missing file)."""
        s, now = self.settings, time.time()
        finished = sorted((j for j in self._jobs.values() if j.status in FINISHED),
                          key=lambda j: j.finished or j.created)
        total = sum(j.bytes for j in finished)
        for k, j in enumerate(finished):
            over = len(finished) - k > s.keep_jobs or total > s.keep_bytes
            if over or now - (j.finished or j.created) > s.keep_seconds:
                total -= j.bytes
                del self._jobs[j.id]
                self._file_locks.pop(j.id, None)
                shutil.rmtree(self.jobs_dir / j.id, ignore_errors=True)

    # ------------------------------------------------------------------ results
    def joints(self, job: Job) -> np.ndarray:
        return np.load(self.jobs_dir / job.id / "joints.npy", allow_pickle=False)

    def file(self, job: Job, kind: Literal["results", "bvh", "mp4"], sample: int = 0) -> Path:
        """The job's ``results.npy`` or a sample's ``bvh``/``mp4``, made on first request and kept
        (``FileNotFoundError`` once the job has been evicted; ``FileFault`` where making it failed)."""
        if not 0 <= sample < job.rows:
            raise TrustmotionError(f"sample must be between 0 and {job.rows - 1}, got {sample}", param="sample")
        folder = self.jobs_dir / job.id
        names = {"results": "results.npy", "bvh": f"motion_{sample:02d}.bvh", "mp4": f"motion_{sample:02d}.mp4"}
        path = folder / names[kind]
        with self._cond:
            if job.id not in self._jobs:
                raise FileNotFoundError(folder)
            lock = self._file_locks.setdefault(job.id, threading.Lock())
        with lock:  # one rendering of a job's file at a time; a second request then finds it made
            if path.is_file():
                return path
            try:
                self._make(job, kind, sample, path)
            except (TrustmotionError, OSError) as exc:  # the request was valid; what failed is ours to fix
                if isinstance(exc, FileNotFoundError) and not folder.is_dir():
                    raise  # evicted while it was being made: a 404, as for any expired job
                why = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
                raise FileFault(f"cannot make {names[kind]} of job {job.id}: {why}") from exc
            job.bytes += path.stat().st_size
            self._save(job)
        return path

    def _make(self, job: Job, kind: str, sample: int, path: Path) -> None:
        from trustmotion.motion.bvh import write_bvh
        from trustmotion.motion.render import render_to
        from trustmotion.motion.results import save_results

        joints = self.joints(job)
        if kind == "results":
            meta = {"generator": "trustmotion", "fps": FPS, "safety": job.safety, "job": job.id}
            if job.edit is not None:
                meta["edit"] = job.edit
            _atomic_write(path, lambda p: save_results(p, list(joints), job.texts, overwrite=True, metadata=meta))
        elif kind == "bvh":
            _atomic_write(path, lambda p: write_bvh(joints[sample], p, fps=FPS, overwrite=True))
        else:
            _atomic_write(path, lambda p: render_to(joints[sample], p, title=job.texts[sample], fps=FPS,
                                                    overwrite=True))


def _clean(prompt: str) -> str:
    from trustmotion.generation.pipeline import clean_prompt

    out = clean_prompt(prompt)
    if not out:
        raise TrustmotionError("prompt is empty", param="prompt")
    return out
