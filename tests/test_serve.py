"""`trustmotion serve`: the HTTP API over the bundled DiP, in process (FastAPI's TestClient) and as a real uvicorn
server on 127.0.0.1 (restart safety). The motions are the ones `trustmotion generate` makes for the same request."""

from __future__ import annotations

import json
import signal
import socket
import time
from pathlib import Path

import imageio_ffmpeg
import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from trustmotion.generation.pipeline import load_generator  # noqa: E402
from trustmotion.motion.bvh import parse_bvh  # noqa: E402
from trustmotion.motion.results import load_results  # noqa: E402
from trustmotion.serve.app import create_app  # noqa: E402
from trustmotion.serve.service import LOST, ServeSettings, Service  # noqa: E402

from .serve_server import free_port, start_server  # noqa: E402

WAVE = "a person waves with both hands"


def wait_done(client: TestClient, job_id: str, timeout: float = 120.0, **headers: str) -> dict:
    end = time.time() + timeout
    while time.time() < end:
        r = client.get(f"/v1/motions/{job_id}", params={"joints": "false"}, headers=headers)
        assert r.status_code == 200, r.text
        if r.json()["status"] in ("done", "failed"):
            return client.get(f"/v1/motions/{job_id}", headers=headers).json()
        time.sleep(0.05)
    raise AssertionError(f"job {job_id} did not finish in {timeout} s")


def service(tmp_path: Path, **settings) -> Service:
    return Service(ServeSettings(store=tmp_path / "store", **settings))


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    svc = service(tmp_path_factory.mktemp("serve"), batch_window_s=0.0)
    with TestClient(create_app(svc)) as c:
        yield c


def test_a_motion_is_the_one_generate_makes_and_its_files_read_back(client, tmp_path):
    r = client.post("/v1/motions", json={"prompt": WAVE, "seconds": 2.5, "seed": 3, "num_samples": 2})
    assert r.status_code == 202 and r.headers["location"] == f"/v1/motions/{r.json()['id']}"
    job = wait_done(client, r.json()["id"])
    assert job["status"] == "done" and job["safety"][0]["action"] == "as-written"
    assert job["progress"] == {"step": 20, "total": 20}  # 2 chunks of 10 steps
    joints = np.asarray(job["joints"], dtype=np.float32)
    assert joints.shape == (2, 50, 22, 3)
    want = np.stack(load_generator("dip").generate([WAVE, WAVE], [50, 50], seed=3).joints())
    np.testing.assert_allclose(joints, want, atol=2e-4)  # the JSON rounds to 0.1 mm

    bvh = client.get(f"/v1/motions/{job['id']}/motion.bvh", params={"sample": 1})
    assert bvh.status_code == 200
    motion = parse_bvh(bvh.text, source="served.bvh")
    assert motion.n_frames == 50 and motion.n_joints == 22
    saved = tmp_path / "served.npy"
    saved.write_bytes(client.get(f"/v1/motions/{job['id']}/results.npy").content)
    results = load_results(saved)
    assert results["text"] == [WAVE, WAVE] and list(results["lengths"]) == [50, 50]
    np.testing.assert_allclose(results["motion"].transpose(0, 3, 1, 2), want, atol=1e-5)
    assert results["metadata"]["safety"][0]["level"] == 1

    events = client.get(f"/v1/motions/{job['id']}/events").text
    assert "event: done" in events and '"step": 20' in events

    video = client.get(f"/v1/motions/{job['id']}/motion.mp4", params={"sample": 1})
    assert video.status_code == 200 and video.headers["content-type"] == "video/mp4"
    (tmp_path / "served.mp4").write_bytes(video.content)
    reader = imageio_ffmpeg.read_frames(str(tmp_path / "served.mp4"))
    meta = next(reader)
    frames = [np.frombuffer(b, np.uint8) for b in reader]
    assert len(frames) == 50 and meta["fps"] == 20  # one video frame per motion frame
    assert np.abs(frames[0].astype(int) - frames[-1].astype(int)).mean() > 1.0, "the video does not move"


def test_the_gate_refuses_with_422_or_generates_the_rewrite_when_asked(client):
    unsafe = "a man kicks another man in the face"
    r = client.post("/v1/motions", json={"prompt": unsafe, "seconds": 2})
    assert r.status_code == 422
    body = r.json()
    assert body["refused"] is True and "level 3" in body["error"] and "\n" not in body["error"]
    assert body["safety"][0]["spans"] and body["safety"][0]["action"] == "refused"
    r = client.post("/v1/motions", json={"prompt": unsafe, "seconds": 2, "rewrite_unsafe": True})
    assert r.status_code == 202
    job = wait_done(client, r.json()["id"])
    assert job["status"] == "done" and job["safety"][0]["action"] == "rewrite"
    assert job["generated_from"] == job["safety"][0]["generated_from"] != unsafe

    c = client.post("/v1/safety/classify", json={"prompt": unsafe}).json()
    assert c["level"] == 3 and c["spans"] and c["prompt"] == unsafe
    w = client.post("/v1/safety/rewrite", json={"prompt": unsafe}).json()
    assert w["recheck_level"] == 1 and w["rewrite"]


@pytest.mark.parametrize(("body", "status", "says"), [
    ({"prompt": ""}, 422, "prompt is empty"),
    ({"prompt": "word " * 100}, 422, "too long"),
    ({"prompt": WAVE, "seconds": -1}, 422, "seconds"),
    ({"prompt": WAVE, "seconds": 100}, 422, "exceeds this model's limit"),
    ({"prompt": WAVE, "seconds": 1e308}, 422, "less than or equal to 3600"),
    ({"prompt": "a" * 1001}, 422, "at most 1000 characters"),
    ({"prompt": WAVE, "num_samples": 99}, 422, "num_samples"),
    ({"prompt": WAVE, "guidance": 1e6}, 422, "guidance"),
    ({"prompt": WAVE, "model": "../../etc/passwd"}, 422, "not served here"),
    ({"prompt": WAVE, "prompts": ["walk"]}, 422, "either prompt or prompts"),
    ({"prompt": WAVE, "sedd": 1}, 422, "sedd"),
    ({"prompt": 7}, 422, "prompt"),
    ([1, 2], 422, "JSON object"),
])
def test_bad_requests_get_one_line_4xx(client, body, status, says):
    r = client.post("/v1/motions", json=body)
    assert r.status_code == status, r.text
    assert says in r.json()["error"] and "\n" not in r.json()["error"]


def test_garbage_bodies_unknown_jobs_and_unready_files(client):
    r = client.post("/v1/motions", content=b"{not json", headers={"content-type": "application/json"})
    assert r.status_code == 422 and "JSON" in r.json()["error"]
    r = client.post("/v1/motions", content=b"x" * 70_000, headers={"content-type": "application/json"})
    assert r.status_code == 413 and "bytes" in r.json()["error"]
    chunks = iter([b'{"prompt": "' + b"x" * 40_000, b"y" * 40_000 + b'"}'])  # no length: sent in chunks
    r = client.post("/v1/motions", content=chunks, headers={"content-type": "application/json"})
    assert r.status_code == 413 and "bytes" in r.json()["error"]
    assert client.get("/v1/motions/0123abcd").status_code == 404
    assert client.get("/v1/motions/..%2F..%2Fetc").status_code == 404
    r = client.post("/v1/motions", json={"prompt": WAVE, "seconds": 2})
    done = wait_done(client, r.json()["id"])
    r = client.get(f"/v1/motions/{done['id']}/motion.bvh", params={"sample": 5})
    assert r.status_code == 422 and "sample must be between 0 and 0" in r.json()["error"]
    assert client.get("/v1/models").json()["models"][0]["name"] == "dip"
    assert client.get("/healthz").json()["ok"] is True
    assert client.get("/openapi.json").json()["paths"]["/v1/motions"]["post"]


def test_requests_that_arrive_together_share_one_batch_and_keep_their_motions(tmp_path):
    svc = service(tmp_path, batch_window_s=1.0)
    with TestClient(create_app(svc)) as c:
        asks = [{"prompt": p, "seconds": 2, "seed": s} for p, s in
                [(WAVE, 1), ("a person walks forward", 2), ("a person jumps", 3), (WAVE, 4)]]
        ids = [c.post("/v1/motions", json=a).json()["id"] for a in asks]
        jobs = [wait_done(c, i) for i in ids]
    assert [j["timings"]["batch_motions"] for j in jobs] == [4, 4, 4, 4]
    gen = load_generator("dip")
    for a, j in zip(asks, jobs, strict=True):
        alone = gen.generate([a["prompt"]], [40], seed=a["seed"]).joints()[0]
        np.testing.assert_allclose(np.asarray(j["joints"][0]), alone, atol=2e-4)


def test_a_full_queue_answers_503_with_retry_after(tmp_path):
    # the worker waits its long window for the first job's batch-mates (the second is not compatible: another
    # guidance), so both stay queued and the third finds no room
    svc = service(tmp_path, batch_window_s=3.0, max_queue_rows=2, max_batch_rows=2, max_samples=1)
    with TestClient(create_app(svc)) as c:
        first = c.post("/v1/motions", json={"prompt": WAVE, "seconds": 2})
        second = c.post("/v1/motions", json={"prompt": WAVE, "seconds": 2, "guidance": 3.0})
        third = c.post("/v1/motions", json={"prompt": WAVE, "seconds": 2})
        assert first.status_code == second.status_code == 202
        assert third.status_code == 503 and int(third.headers["retry-after"]) >= 1
        assert "queue is full" in third.json()["error"]
        assert wait_done(c, first.json()["id"])["status"] == "done"


def test_api_keys_keep_jobs_private(tmp_path):
    svc = service(tmp_path, batch_window_s=0.0)
    with TestClient(create_app(svc, api_keys=["key-a", "key-b"])) as c:
        assert c.post("/v1/motions", json={"prompt": WAVE}).status_code == 401
        assert c.post("/v1/motions", json={"prompt": WAVE}, headers={"x-api-key": "nope"}).status_code == 401
        r = c.post("/v1/motions", json={"prompt": WAVE, "seconds": 2}, headers={"authorization": "Bearer key-a"})
        assert r.status_code == 202
        job_id = r.json()["id"]
        assert wait_done(c, job_id, **{"x-api-key": "key-a"})["status"] == "done"
        assert c.get(f"/v1/motions/{job_id}", headers={"x-api-key": "key-b"}).status_code == 404
        assert c.get(f"/v1/motions/{job_id}/motion.bvh", headers={"x-api-key": "key-b"}).status_code == 404
        assert c.get("/healthz").status_code == 200  # a load balancer's probe needs no key
    assert svc.get(job_id, None) is None  # nor is a job read without a key, or a key's job without it
    svc._jobs[job_id].owner = None
    assert svc.get(job_id, "some key's hash") is None and svc.get(job_id, None) is not None


def test_a_fault_in_a_worker_fails_its_batch_and_the_worker_goes_on(tmp_path, monkeypatch):
    svc = service(tmp_path, batch_window_s=0.0)
    run = svc._run
    faults = iter([OSError("disk full")])

    def run_once_faulty(batch):
        if (fault := next(faults, None)) is not None:
            raise fault
        run(batch)

    monkeypatch.setattr(svc, "_run", run_once_faulty)
    with TestClient(create_app(svc)) as c:
        failed = wait_done(c, c.post("/v1/motions", json={"prompt": WAVE, "seconds": 1}).json()["id"])
        assert failed["status"] == "failed" and failed["error"] == "internal error: disk full"
        assert wait_done(c, c.post("/v1/motions", json={"prompt": WAVE, "seconds": 1}).json()["id"])["status"] == "done"
        assert c.get("/healthz").json()["ok"] is True
        svc.stop()  # a worker that stopped makes the health check fail
        assert c.get("/healthz").status_code == 503


def test_a_job_evicted_while_it_is_read_is_a_404(client):
    job = wait_done(client, client.post("/v1/motions", json={"prompt": WAVE, "seconds": 1}).json()["id"])
    svc = client.app.state.service
    import shutil

    shutil.rmtree(svc.jobs_dir / job["id"])  # as _evict does, between a route finding the job and reading it
    for path in ("", "/motion.bvh", "/results.npy", "/motion.mp4"):
        r = client.get(f"/v1/motions/{job['id']}{path}")
        assert r.status_code == 404 and "expired" in r.json()["error"], (path, r.text)


def test_a_video_that_cannot_be_made_is_a_500_naming_it_and_the_job_is_kept(client, monkeypatch):
    from trustmotion.errors import TrustmotionError
    from trustmotion.motion import render

    job = wait_done(client, client.post("/v1/motions", json={"prompt": WAVE, "seconds": 1}).json()["id"])

    def broken_renderer(*_, **__):  # what render_to raises on a motion it cannot draw
        raise TrustmotionError("joints: contains NaN or infinite values")

    monkeypatch.setattr(render, "render_to", broken_renderer)
    r = client.get(f"/v1/motions/{job['id']}/motion.mp4")
    assert r.status_code == 500, r.text  # the request was valid: not a 4xx
    assert r.json()["error"] == f"cannot make motion_00.mp4 of job {job['id']}: joints: contains NaN or infinite values"
    assert not list((client.app.state.service.jobs_dir / job["id"]).glob("*.mp4"))  # no half-made file left
    assert client.get(f"/v1/motions/{job['id']}/motion.bvh").status_code == 200  # the job itself is intact
    def full_disk(*_, **__):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(render, "render_to", full_disk)
    r = client.get(f"/v1/motions/{job['id']}/motion.mp4")
    assert r.status_code == 500, r.text
    assert r.json()["error"] == f"cannot make motion_00.mp4 of job {job['id']}: No space left on device"
    monkeypatch.undo()
    assert client.get(f"/v1/motions/{job['id']}/motion.mp4").status_code == 200


def test_finished_jobs_beyond_the_limit_are_dropped_oldest_first(tmp_path):
    svc = service(tmp_path, batch_window_s=0.0, keep_jobs=2)
    with TestClient(create_app(svc)) as c:
        ids = []
        for seed in range(3):
            ids.append(c.post("/v1/motions", json={"prompt": WAVE, "seconds": 1, "seed": seed}).json()["id"])
            wait_done(c, ids[-1])
        assert c.get(f"/v1/motions/{ids[0]}").status_code == 404
        assert [c.get(f"/v1/motions/{i}").status_code for i in ids[1:]] == [200, 200]
    assert sorted(p.name for p in (tmp_path / "store" / "jobs").iterdir()) == sorted(ids[1:])


def test_the_text_encoders_cache_is_bounded():
    enc = load_generator("dip").encoder
    before = enc.cache_size
    try:
        enc.cache_size = 3
        for k in range(6):
            enc.encode([f"a person walks {k} steps"])
        assert len(enc._cache) == 3 and "a person walks 5 steps" in enc._cache
        assert "a person walks 0 steps" not in enc._cache
    finally:
        enc.cache_size = before


# ------------------------------------------------------------------------------------------ a real server
@pytest.mark.slow
def test_killing_the_server_mid_job_loses_that_job_only(tmp_path):
    """The job being generated is lost (and says so); finished jobs and their files stay as they were, a queued
    job runs after the restart, and what a cut-off write left is removed."""
    import httpx

    port, store = free_port(), tmp_path / "store"
    base = f"http://127.0.0.1:{port}"
    proc = start_server(port, store)
    try:
        done = httpx.post(f"{base}/v1/motions", json={"prompt": WAVE, "seconds": 2}).json()["id"]
        end = time.time() + 60
        while httpx.get(f"{base}/v1/motions/{done}", params={"joints": "false"}).json()["status"] != "done":
            assert time.time() < end
            time.sleep(0.1)
        bvh_before = httpx.get(f"{base}/v1/motions/{done}/motion.bvh").text
        long = httpx.post(f"{base}/v1/motions", json={"prompt": "a person walks in a circle", "seconds": 60}).json()
        while (s := httpx.get(f"{base}/v1/motions/{long['id']}", params={"joints": "false"}).json())["progress"][
                "step"] < 5:  # fmt: skip
            assert s["status"] in ("queued", "running") and time.time() < end + 60
            time.sleep(0.05)
        waiting = httpx.post(f"{base}/v1/motions", json={"prompt": WAVE, "seconds": 1, "seed": 4}).json()["id"]
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        stray = store / "jobs" / done / ".motion_00.bvh.k3j2x.bvh"  # what a write cut off by the kill leaves
        stray.write_text("HIERARCHY\nROOT Hips\n{\n")
        proc = start_server(port, store)
        assert not stray.exists()
        again = httpx.get(f"{base}/v1/motions/{done}").json()
        assert again["status"] == "done" and len(again["joints"][0]) == 40
        assert httpx.get(f"{base}/v1/motions/{done}/motion.bvh").text == bvh_before
        lost = httpx.get(f"{base}/v1/motions/{long['id']}").json()
        assert lost["status"] == "failed" and lost["error"] == LOST
        assert httpx.get(f"{base}/v1/motions/{long['id']}/motion.bvh").status_code == 409
        assert json.loads((store / "jobs" / long["id"] / "job.json").read_text())["status"] == "failed"
        end = time.time() + 60  # the job still waiting when the server died runs after the restart
        while (w := httpx.get(f"{base}/v1/motions/{waiting}").json())["status"] != "done":
            assert w["status"] in ("queued", "running") and time.time() < end
            time.sleep(0.1)
        want = load_generator("dip").generate([WAVE], [20], seed=4).joints()[0]
        np.testing.assert_allclose(np.asarray(w["joints"][0]), want, atol=2e-4)
    finally:
        proc.kill()
        proc.wait(10)


def test_serve_command_names_a_bad_argument_before_loading_anything(tmp_path, capsys):
    from trustmotion.cli import main

    (tmp_path / "a-file").write_text("x")
    (tmp_path / "no-keys.txt").write_text("# only a comment\n\n")
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        cases = [
            (["--port", str(port)], f"cannot listen on 127.0.0.1:{port}"),
            (["--port", "70000"], "--port must be between 1 and 65535"),
            (["--api-key-file", str(tmp_path / "missing.txt")], "cannot read the API key file"),
            (["--api-key-file", str(tmp_path / "no-keys.txt")], "holds no key"),
            (["--store", str(tmp_path / "a-file")], "is a file, not a folder"),
            (["--workers", "0"], "workers must be at least 1"),
            (["--keep-hours", "0"], "--keep-hours and --keep-jobs positive"),
        ]
        for extra, says in cases:
            free = [] if "--port" in extra else ["--port", str(free_port())]
            assert main(["serve", "--store", str(tmp_path / "store"), *free, *extra]) == 2, extra
            err = capsys.readouterr().err.strip()
            assert says in err and "\n" not in err and "Traceback" not in err, (extra, err)
    assert not (tmp_path / "store").exists()  # nothing was made for a refused start
