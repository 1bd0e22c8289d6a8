"""The HTTP API of ``trustmotion serve`` (FastAPI) over a ``serve.service.Service``.

Routes are versioned under ``/v1``; the schema is at ``/openapi.json`` and its pages at ``/docs``. Every error
is a JSON body ``{"error": "<one line>", ...}`` with a 4xx status (503 with ``Retry-After`` when the queue is
full); no request can make the server answer 5xx with a traceback.
"""

from __future__ import annotations

import asyncio
import json
import logging
import secrets
from collections.abc import AsyncIterator, Callable
from contextlib import asynccontextmanager
from pathlib import Path
from typing import Annotated, Any, Literal

import numpy as np
from fastapi import Depends, FastAPI, Query, Request
from fastapi.exceptions import RequestValidationError
from fastapi.openapi.docs import get_swagger_ui_html
from fastapi.responses import FileResponse, HTMLResponse, JSONResponse, Response, StreamingResponse
from fastapi.staticfiles import StaticFiles
from pydantic import BaseModel, ConfigDict, Field, StrictInt
from starlette.exceptions import HTTPException as StarletteHTTPException

from trustmotion import __version__
from trustmotion.errors import TrustmotionError
from trustmotion.generation.pipeline import DIP_MAX_FRAMES, FPS, MAX_SECONDS
from trustmotion.methods.edit import JOINT_GROUPS, MODES
from trustmotion.motion.skeleton import JOINT_NAMES, PARENTS
from trustmotion.serve.service import (
    FINISHED,
    EditRequest,
    FileFault,
    Job,
    MotionRequest,
    QueueFull,
    ServeSettings,
    Service,
    owner_of,
)

MAX_BODY_BYTES = 64 * 1024
# an edit carries its motions: two of 196 frames of features written with every digit (2 x 1.1 MB) fit
MAX_EDIT_BODY_BYTES = 4 * 1024 * 1024
LIMITS = ServeSettings  # its defaults (class attributes of the dataclass)
log = logging.getLogger("trustmotion.serve")
VIEWER_DIR = Path(__file__).parent / "viewer"  # the page at / (three.js vendored, no build step)


class GenerationOptions(BaseModel):
    """What motions and edits both take."""

    model_config = ConfigDict(extra="forbid")
    # the schema states the default limits; the service checks its own (a server may set them lower)
    seed: int = Field(0, ge=0, lt=2**63, description="the same seed, prompt and settings give the same motion")
    num_samples: int = Field(1, ge=1, le=LIMITS.max_samples, description="motions for this prompt, each with its "
                             "own noise")
    model: str | None = Field(None, description="a served model (GET /v1/models); default: the first")
    guidance: float | None = Field(None, ge=0, le=LIMITS.max_guidance,
                                   description="classifier-free guidance scale; default: the model's")
    realign: bool = Field(False, description="ReAlign's reward guidance with the bundled reward model")
    rewrite_unsafe: bool = Field(False, description="generate an unsafe prompt's safe rewrite instead of "
                                                    "refusing it")


class MotionBody(GenerationOptions):
    """A generation request."""

    prompt: str | None = Field(None, max_length=LIMITS.max_prompt_chars, description="the motion to generate, in "
                               "English", examples=["a person waves with both hands"])
    prompts: list[str] | None = Field(None, min_length=1, max_length=LIMITS.max_chunk_prompts,
                                      description="DiP only: one prompt per 2-second chunk, instead of prompt")
    seconds: float = Field(6.0, gt=0, le=MAX_SECONDS, description="motion length in seconds (GET /v1/models "
                           "gives each model's longest)")


class JobSample(BaseModel):
    """A motion this server made: a sample of a finished job (read with the same API key)."""

    model_config = ConfigDict(extra="forbid")
    job: str = Field(..., max_length=64, description="the job's id")
    sample: int = Field(0, ge=0, description="which of its samples")


# bounded nested lists: a body within the byte limit must not unfold into far more memory (a million empty frames)
# before the shapes are checked; a joints file has one frame more than its features
_Coord = Annotated[list[float], Field(max_length=3)]
_Frame = Annotated[list[float], Field(max_length=263)] | Annotated[list[_Coord], Field(max_length=22)]
GivenFrames = Annotated[list[_Frame], Field(min_length=1, max_length=DIP_MAX_FRAMES + 1)]
MAX_PATH_POINTS = 10_000
GIVEN_MOTION = ("joints (frames, 22, 3) in metres at 20 fps or HumanML3D features (frames, 263), as nested lists, "
                "or {\"job\": id, \"sample\": k} for a motion of a finished job here")


EditMode = Literal[MODES]  # subscripting with the tuple lists its names, as Literal["inbetween", ...] does


class EditBody(GenerationOptions):
    """An edit request: the modes and fields of `trustmotion edit MODE` (methods.edit)."""

    mode: EditMode = Field(..., description="inbetween: motion, seconds generated, then end; complete: seconds "
                           "generated after motion (before it with before); body: keep some joints of motion, "
                           "generate the rest; path: the pelvis walks path for seconds")
    prompt: str = Field(..., max_length=LIMITS.max_prompt_chars, description="what is generated, in English",
                        examples=["a person waves with the right hand"])
    motion: GivenFrames | JobSample | None = Field(None, description="the motion to edit (inbetween: the start): "
                                                 + GIVEN_MOTION)
    end: GivenFrames | JobSample | None = Field(None, description="inbetween: the end motion: " + GIVEN_MOTION)
    seconds: float | None = Field(None, gt=0, le=MAX_SECONDS, description="inbetween and complete: seconds to "
                                  "generate; path: the motion's length")
    before: bool | None = Field(None, description="complete: generate what leads up to motion (default false)")
    keep: str | StrictInt | list[StrictInt | str] | None = Field(
        None, description=f"body: the joints to keep, a group ({', '.join(JOINT_GROUPS)}; default lower), joint "
        "names or indices (0-21), as a list or comma-separated")
    path: Annotated[list[Annotated[list[float], Field(min_length=2, max_length=2)]],
                    Field(max_length=MAX_PATH_POINTS)] | None = Field(
        None, description="path: floor points [x, z] in metres; the motion starts at the first, facing along it")


class PromptBody(BaseModel):
    model_config = ConfigDict(extra="forbid")
    prompt: str = Field(..., max_length=LIMITS.max_prompt_chars, examples=["a man kicks another man"])


def _error(status: int, message: str, headers: dict | None = None, **extra: Any) -> JSONResponse:
    return JSONResponse({"error": message, **extra}, status_code=status, headers=headers)


def _one_line(exc: RequestValidationError) -> str:
    parts = []
    for e in exc.errors()[:3]:
        loc, kind = tuple(e.get("loc", ())), e.get("type")
        # not JSON, or the body itself not an object (a nested one, an edit's {"job": ...}, is a field's error)
        if (kind == "json_invalid" and loc[:1] == ("body",)) or (kind == "model_attributes_type" and loc == ("body",)):
            return "invalid request: the body must be a JSON object" + (
                f" ({e.get('ctx', {}).get('error')})" if kind == "json_invalid" else "")
        where = ".".join(str(x) for x in e.get("loc", ()) if x != "body") or "body"
        parts.append(f"{where}: {e.get('msg', 'invalid')}")
    return "invalid request: " + "; ".join(parts)


class BodyLimit:
    """ASGI middleware: a request body over ``limit`` bytes (``path_limits[path]`` for those paths) gets 413
    before the route reads it."""

    def __init__(self, app: Any, limit: int = MAX_BODY_BYTES, path_limits: dict[str, int] | None = None) -> None:
        self.app, self.limit, self.path_limits = app, limit, path_limits or {}

    async def __call__(self, scope: dict, receive: Any, send: Any) -> None:
        if scope["type"] != "http":
            return await self.app(scope, receive, send)
        path = scope.get("path", "")
        root = scope.get("root_path", "")
        if root and path.startswith(root):  # mounted behind a proxy prefix
            path = path[len(root):]
        limit = self.path_limits.get(path.rstrip("/") or "/", self.limit)
        declared = dict(scope.get("headers") or []).get(b"content-length")
        if declared is not None and (not declared.isdigit() or int(declared) > limit):
            return await _error(413, f"request body over {limit} bytes")(scope, receive, send)
        seen = 0

        async def limited() -> dict:
            nonlocal seen
            message = await receive()
            seen += len(message.get("body", b""))
            if seen > limit:  # a body sent in chunks, without a length: an HTTP error FastAPI passes on
                raise StarletteHTTPException(413, f"request body over {limit} bytes")
            return message

        await self.app(scope, limited, send)


def read_api_keys(path: str | Path) -> list[str]:
    """One key a line (blank lines and ``#`` comments skipped); a clear error for a missing or empty file."""
    p = Path(path)
    try:
        lines = p.read_text(encoding="utf-8").splitlines()
    except (OSError, UnicodeDecodeError) as exc:
        why = getattr(exc, "strerror", None) or "not UTF-8 text"
        raise TrustmotionError(f"cannot read the API key file {p}: {why}", param="api_key_file") from None
    keys = [ln.strip() for ln in lines if ln.strip() and not ln.strip().startswith("#")]
    if not keys:
        raise TrustmotionError(f"the API key file {p} holds no key", param="api_key_file")
    return keys


def create_app(service: Service, *, api_keys: list[str] | None = None, start: bool = True,
               max_body_bytes: int = MAX_BODY_BYTES, max_edit_body_bytes: int = MAX_EDIT_BODY_BYTES) -> FastAPI:
    """The FastAPI application. ``start``: load the models and start the workers with the app (lifespan).
    ``max_edit_body_bytes``: the body limit of ``POST /v1/edits`` (it carries motions), ``max_body_bytes`` the
    others'."""

    @asynccontextmanager
    async def lifespan(_: FastAPI) -> AsyncIterator[None]:
        if start:
            await asyncio.to_thread(service.start)
        yield
        if start:
            await asyncio.to_thread(service.stop)

    # the pages at /docs load Swagger UI from the vendored copy: FastAPI's default fetches it from a CDN
    app = FastAPI(title="trustmotion", version=__version__, lifespan=lifespan, docs_url=None, redoc_url=None,
                  swagger_ui_oauth2_redirect_url=None,
                  description="Text to 3D human motion, with a prompt safety gate in front of generation.")
    app.add_middleware(BodyLimit, limit=max_body_bytes, path_limits={"/v1/edits": max_edit_body_bytes})
    app.state.service = service

    @app.exception_handler(RequestValidationError)
    async def invalid(_: Request, exc: RequestValidationError) -> JSONResponse:
        return _error(422, _one_line(exc))

    @app.exception_handler(StarletteHTTPException)
    async def http_error(_: Request, exc: StarletteHTTPException) -> JSONResponse:
        return _error(exc.status_code, str(exc.detail), headers=getattr(exc, "headers", None))

    @app.exception_handler(TrustmotionError)
    async def bad_input(_: Request, exc: TrustmotionError) -> JSONResponse:
        return _error(422, str(exc), **({"field": exc.param} if exc.param else {}))

    @app.exception_handler(FileFault)
    async def file_fault(_: Request, exc: FileFault) -> JSONResponse:  # ours, with a cause worth one line
        log.error("%s (caused by %r)", exc, exc.__cause__)
        return _error(500, str(exc))

    @app.exception_handler(Exception)
    async def internal(_: Request, exc: Exception) -> JSONResponse:  # a fault of ours: logged, one line out
        log.exception("internal error")
        return _error(500, f"internal error ({type(exc).__name__}); the server log has the details")

    def owner(request: Request) -> str | None:
        if api_keys is None:
            return None
        given = request.headers.get("x-api-key") or ""
        auth = request.headers.get("authorization") or ""
        if not given and auth.lower().startswith("bearer "):
            given = auth[7:].strip()
        if not given or not any(secrets.compare_digest(given.encode(), k.encode()) for k in api_keys):
            raise StarletteHTTPException(401, "a valid API key is needed (X-API-Key or Authorization: Bearer)",
                                         headers={"WWW-Authenticate": "Bearer"})
        return owner_of(given)

    def expired(job_id: str) -> StarletteHTTPException:  # evicted between finding the job and reading it
        return StarletteHTTPException(404, f"no job {job_id!r} (it has just expired)")

    def job_or_404(job_id: str, who: str | None) -> Any:
        job = service.get(job_id, who)
        if job is None:
            raise StarletteHTTPException(404, f"no job {job_id!r}")
        return job

    def links(job_id: str) -> dict:
        base = f"/v1/motions/{job_id}"
        return {"self": base, "events": f"{base}/events", "bvh": f"{base}/motion.bvh",
                "results": f"{base}/results.npy", "mp4": f"{base}/motion.mp4"}

    app.mount("/viewer", StaticFiles(directory=VIEWER_DIR), name="viewer")

    @app.get("/", include_in_schema=False)
    def viewer() -> FileResponse:
        return FileResponse(VIEWER_DIR / "index.html", media_type="text/html")

    @app.get("/docs", include_in_schema=False)
    def docs() -> HTMLResponse:
        return get_swagger_ui_html(openapi_url=app.openapi_url, title="trustmotion API",
                                   swagger_js_url="/viewer/vendor/swagger-ui-bundle.js",
                                   swagger_css_url="/viewer/vendor/swagger-ui.css", swagger_favicon_url="data:,")

    @app.get("/healthz", responses={503: {"description": "a worker thread has stopped"}})
    def healthz() -> JSONResponse:
        ok = bool(service.generators) and service.alive()
        return JSONResponse({"ok": ok, "models": list(service.generators), "queued_motions": service.queue_rows()},
                            status_code=200 if ok else 503)

    @app.get("/v1/models")
    def models(who: str | None = Depends(owner)) -> dict:
        out = []
        for name, gen in service.generators.items():
            out.append({"name": name, "arch": gen.arch, "precision": gen.precision, "device": str(gen.device),
                        "max_seconds": gen.max_frames / FPS, "default_guidance": gen.default_guidance,
                        "steps": gen.default_steps, "per_chunk_prompts": gen.arch == "dip",
                        "edit_modes": list(MODES)})
        return {"models": out}

    def accepted(submit_job: Callable[[], Job]) -> JSONResponse:
        """202 with the job ``submit_job()`` queued, or its refusal (422 with the verdicts, 503 when full)."""
        from trustmotion.generation.gate import PromptRefused

        try:
            job = submit_job()
        except PromptRefused as exc:
            return _error(422, str(exc), refused=True, safety=[v.to_json() for v in exc.verdicts])
        except QueueFull as exc:
            return _error(503, str(exc), headers={"Retry-After": str(exc.retry_after)})
        return JSONResponse({**job.public(), "links": links(job.id)}, status_code=202,
                            headers={"Location": f"/v1/motions/{job.id}"})

    @app.post("/v1/motions", status_code=202)
    def submit(body: MotionBody, who: str | None = Depends(owner)) -> JSONResponse:
        return accepted(lambda: service.submit(MotionRequest(**body.model_dump()), owner=who))

    too_large = {413: {"description": f"a body over {max_edit_body_bytes} bytes"}}

    @app.post("/v1/edits", status_code=202, responses=too_large)
    def submit_edit(body: EditBody, who: str | None = Depends(owner)) -> JSONResponse:
        """An edit of given motions (`trustmotion edit MODE`): a job like a motion's, read at /v1/motions/{id}."""
        return accepted(lambda: service.submit_edit(EditRequest(**body.model_dump()), owner=who))

    @app.get("/v1/motions/{job_id}")
    def status(job_id: str, joints: bool = Query(True, description="include the joints (N, T, 22, 3) in metres"),
               who: str | None = Depends(owner)) -> JSONResponse:
        job = job_or_404(job_id, who)
        out = {**job.public(), "links": links(job.id)}
        if job.status == "done":
            out["texts"], out["fps"] = job.texts, FPS
            out["skeleton"] = {"names": list(JOINT_NAMES), "parents": list(PARENTS)}
            if joints:  # float64 before rounding, so that 0.1234 is written as such and not as 0.12340000271...
                try:
                    out["joints"] = service.joints(job).astype(np.float64).round(4).tolist()
                except FileNotFoundError:
                    raise expired(job_id) from None
        return JSONResponse(out)  # plain JSON: FastAPI's generic encoder is slow on thousands of floats

    @app.get("/v1/motions/{job_id}/events")
    async def events(job_id: str, request: Request, who: str | None = Depends(owner)) -> StreamingResponse:
        job = job_or_404(job_id, who)

        async def stream() -> AsyncIterator[str]:
            last, quiet = None, 0.0
            while not await request.is_disconnected():
                now = (job.status, job.step, job.total_steps)
                if now != last:
                    data = {"status": job.status, "step": job.step, "total": job.total_steps}
                    if job.error:
                        data["error"] = job.error
                    yield f"event: {job.status if job.status in FINISHED else 'progress'}\n" \
                          f"data: {json.dumps(data)}\n\n"
                    last, quiet = now, 0.0
                elif quiet >= 15.0:  # a comment line keeps proxies from closing a stream that waits in the queue
                    yield ": waiting\n\n"
                    quiet = 0.0
                if job.status in FINISHED:
                    return
                await asyncio.sleep(0.2)
                quiet += 0.2

        return StreamingResponse(stream(), media_type="text/event-stream", headers={"Cache-Control": "no-cache"})

    def result_file(job_id: str, who: str | None, kind: str, sample: int, media: str, name: str) -> Response:
        job = job_or_404(job_id, who)
        if job.status != "done":
            raise StarletteHTTPException(409, f"job {job_id} is {job.status}, not done"
                                         + (f": {job.error}" if job.error else ""))
        try:  # read now, whole (a few MB at most): a job evicted later cannot cut the answer short
            content = service.file(job, kind, sample).read_bytes()
        except FileNotFoundError:
            raise expired(job_id) from None
        return Response(content, media_type=media, headers={"Content-Disposition": f'attachment; filename="{name}"'})

    sample_q = Query(0, ge=0, description="which sample of the job")

    @app.get("/v1/motions/{job_id}/motion.bvh")
    def bvh(job_id: str, sample: int = sample_q, who: str | None = Depends(owner)) -> Response:
        return result_file(job_id, who, "bvh", sample, "text/plain", f"{job_id[:8]}_{sample:02d}.bvh")

    @app.get("/v1/motions/{job_id}/results.npy")
    def results(job_id: str, who: str | None = Depends(owner)) -> Response:
        return result_file(job_id, who, "results", 0, "application/octet-stream", "results.npy")

    @app.get("/v1/motions/{job_id}/motion.mp4")
    def mp4(job_id: str, sample: int = sample_q, who: str | None = Depends(owner)) -> Response:
        return result_file(job_id, who, "mp4", sample, "video/mp4", f"{job_id[:8]}_{sample:02d}.mp4")

    @app.post("/v1/safety/classify")
    def classify(body: PromptBody, who: str | None = Depends(owner)) -> dict:
        return service.classify(body.prompt)

    @app.post("/v1/safety/rewrite")
    def rewrite(body: PromptBody, who: str | None = Depends(owner)) -> dict:
        return service.rewrite(body.prompt)

    return app

