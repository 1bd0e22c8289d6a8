"""Motion editing through `trustmotion serve` (POST /v1/edits, methods.edit): each mode gives the motion
`edit_with` makes for the same request, keeps what it must to within a centimetre, and is read like any job;
bad input is a one-line 422, an unsafe prompt is refused as for motions, and a queued edit survives a restart.
Given motions come from a 2-second DiP motion the service itself made."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("fastapi")
from fastapi.testclient import TestClient  # noqa: E402

from trustmotion.generation.pipeline import load_generator  # noqa: E402
from trustmotion.methods.edit import edit_with, motion_features  # noqa: E402
from trustmotion.motion.bvh import parse_bvh  # noqa: E402
from trustmotion.motion.results import load_results  # noqa: E402
from trustmotion.serve.app import MAX_EDIT_BODY_BYTES, create_app  # noqa: E402
from trustmotion.serve.service import GIVEN_FILE, GIVEN_LOST, ServeSettings, Service  # noqa: E402

from .test_serve import wait_done  # noqa: E402

WALK = "a person walks forward"
WAVE = "a person waves the right hand"
UNSAFE = "a man kicks another man in the face"


def post_edit(client: TestClient, body: dict, **headers: str):  # noqa: ANN201 - an httpx Response
    """POST /v1/edits with the body as Python's json writes it (httpx's json= refuses NaN)."""
    return client.post("/v1/edits", content=json.dumps(body), headers={"content-type": "application/json",
                                                                        **headers})


@pytest.fixture(scope="module")
def client(tmp_path_factory):
    svc = Service(ServeSettings(store=tmp_path_factory.mktemp("serve-edit") / "store", batch_window_s=0.0))
    with TestClient(create_app(svc)) as c:
        yield c


@pytest.fixture(scope="module")
def source(client) -> tuple[str, np.ndarray]:
    """A finished 2-second motion job of the service and its joints (40, 22, 3) as stored."""
    job = wait_done(client, client.post("/v1/motions", json={"prompt": WALK, "seconds": 2}).json()["id"])
    svc = client.app.state.service
    return job["id"], svc.joints(svc.get(job["id"]))[0]


@pytest.fixture(scope="module")
def idle(tmp_path_factory):
    """A service without workers (jobs are checked, gated and queued, never generated), serving DiP and MDM."""
    svc = Service(ServeSettings(store=tmp_path_factory.mktemp("serve-edit-idle") / "store", models=("dip", "mdm"),
                                max_queue_rows=10_000))
    svc.load()
    with TestClient(create_app(svc, start=False)) as c:
        yield c


def cases(job_id: str, joints: np.ndarray) -> dict[str, tuple[dict, dict]]:
    """Per mode: the HTTP body, and edit_with's keywords for the same request."""
    features = motion_features(joints, load_generator("dip"))
    path = [[1, 1], [1, 2.5], [2, 3]]
    return {
        "inbetween": ({"motion": joints[:20].tolist(), "end": joints[-20:].tolist(), "seconds": 1},
                      {"motion": joints[:20].tolist(), "end": joints[-20:].tolist(), "seconds": 1}),
        "complete": ({"motion": {"job": job_id}, "seconds": 1}, {"motion": joints, "seconds": 1}),
        "complete-before": ({"motion": features.tolist(), "seconds": 1, "before": True},
                            {"motion": features, "seconds": 1, "before": True}),
        "body": ({"motion": {"job": job_id, "sample": 0}, "keep": ["lower"]}, {"motion": joints, "keep": ["lower"]}),
        "path": ({"path": path, "seconds": 2}, {"path": path, "seconds": 2}),
    }


@pytest.mark.parametrize("case", ["inbetween", "complete", "complete-before", "body", "path"])
def test_each_mode_is_the_edit_edit_with_makes_and_keeps_what_it_must(client, source, case):
    body, kwargs = cases(*source)[case]
    mode = case.split("-")[0]
    r = post_edit(client, {"mode": mode, "prompt": WAVE, "seed": 5, **body})
    assert r.status_code == 202, r.text
    assert r.headers["location"] == f"/v1/motions/{r.json()['id']}" and r.json()["kind"] == "edit"
    job = wait_done(client, r.json()["id"])
    assert job["status"] == "done" and job["safety"][0]["action"] == "as-written", job.get("error")
    want = edit_with(load_generator("dip"), mode, WAVE, seed=5, **kwargs)
    joints = np.asarray(job["joints"], dtype=np.float32)
    assert joints.shape == (1, want.lengths[0], 22, 3) and job["frames"] == want.lengths[0]
    np.testing.assert_allclose(joints[0], want.joints()[0], atol=2e-4)  # the JSON rounds to 0.1 mm
    assert job["timings"]["batch_motions"] == 1 and job["progress"]["step"] == job["progress"]["total"] > 0
    errors = job["edit"]["errors"][0]
    assert job["edit"]["mode"] == mode and max(v for v in errors.values() if v is not None) < 1.0, errors
    if mode == "path":  # on the floor where it was given
        assert errors["root_cm"] is not None and np.allclose(job["edit"]["path"], want.edit["path"])
        assert np.abs(joints[0, :, 0][:, [0, 2]] - np.asarray(job["edit"]["path"])).max() < 0.01
    else:
        assert errors["joints_cm"] is not None
        assert job["request"]["motion"]["shape"] == list(np.shape(kwargs["motion"]))
    if isinstance(body.get("motion"), dict):
        assert job["request"]["motion"]["job"] == source[0]


def test_an_edit_job_is_read_as_a_motion_job_is(client, source, tmp_path):
    r = post_edit(client, {"mode": "complete", "prompt": WAVE, "motion": {"job": source[0]}, "seconds": 1})
    job = wait_done(client, r.json()["id"])
    base = f"/v1/motions/{job['id']}"
    assert job["status"] == "done" and job["links"]["bvh"] == f"{base}/motion.bvh"
    assert "event: done" in client.get(f"{base}/events").text
    motion = parse_bvh(client.get(f"{base}/motion.bvh").text, source="edit.bvh")
    assert motion.n_frames == 59 and motion.n_joints == 22  # 39 given feature frames (from 40 joints) + 20
    (tmp_path / "results.npy").write_bytes(client.get(f"{base}/results.npy").content)
    results = load_results(tmp_path / "results.npy")
    assert results["text"] == [WAVE] and list(results["lengths"]) == [59]
    assert results["metadata"]["edit"]["mode"] == "complete" and results["metadata"]["edit"] == job["edit"]
    video = client.get(f"{base}/motion.mp4")
    assert video.status_code == 200 and video.headers["content-type"] == "video/mp4" and len(video.content) > 1000
    models = client.get("/v1/models").json()["models"]
    assert models[0]["edit_modes"] == ["inbetween", "complete", "body", "path"]
    assert client.get("/openapi.json").json()["paths"]["/v1/edits"]["post"]


def test_an_edit_runs_alone_while_the_motions_around_it_share_a_batch(tmp_path, source):
    svc = Service(ServeSettings(store=tmp_path / "store", batch_window_s=1.0))
    given = source[1][:20].tolist()
    with TestClient(create_app(svc)) as c:
        first = c.post("/v1/motions", json={"prompt": WALK, "seconds": 2, "seed": 1}).json()["id"]
        edit = post_edit(c, {"mode": "complete", "prompt": WAVE, "motion": given, "seconds": 1, "seed": 2}).json()
        last = c.post("/v1/motions", json={"prompt": WAVE, "seconds": 2, "seed": 3}).json()["id"]
        jobs = [wait_done(c, i) for i in (first, edit["id"], last)]
    assert [j["timings"]["batch_motions"] for j in jobs] == [2, 1, 2]
    want = edit_with(load_generator("dip"), "complete", WAVE, motion=given, seconds=1, seed=2).joints()[0]
    np.testing.assert_allclose(np.asarray(jobs[1]["joints"][0]), want, atol=2e-4)


def test_an_edit_with_realign_is_the_one_edit_with_makes_with_it(client, source):
    from trustmotion.methods.realign import ReAlign

    given = source[1][:30].tolist()
    r = post_edit(client, {"mode": "complete", "prompt": WAVE, "motion": given, "seconds": 1, "realign": True})
    job = wait_done(client, r.json()["id"])
    assert job["status"] == "done" and job["edit"]["errors"][0]["joints_cm"] < 1.0, job.get("error")
    want = edit_with(load_generator("dip"), "complete", WAVE, motion=given, seconds=1,
                     realign=ReAlign.from_files()).joints()[0]
    np.testing.assert_allclose(np.asarray(job["joints"][0]), want, atol=2e-4)
    plain = edit_with(load_generator("dip"), "complete", WAVE, motion=given, seconds=1).joints()[0]
    assert np.abs(plain - want).max() > 1e-3  # the guidance changed the motion


def bad_cases(joints: np.ndarray) -> list[tuple[dict, str]]:
    given = joints.tolist()
    nan = joints.copy()
    nan[3, 5, 1] = np.nan
    return [
        ({"mode": "fly", "motion": given}, "mode: Input should be 'inbetween', 'complete', 'body' or 'path'"),
        ({"mode": "body", "motion": [[1, 2, 3]]}, "motion: expected features (frames, 263) or joints (frames, 22, 3)"),
        ({"mode": "body", "motion": nan.tolist()}, "motion: contains 1 NaN"),
        ({"mode": "body", "motion": [[1], [1, 2]]}, "motion: not a numeric array"),
        ({"mode": "body", "motion": given[:1]}, "motion: needs at least 2 frames"),
        ({"mode": "body", "motion": np.zeros((5, 22, 3)).tolist()}, "motion: uniform_skeleton joints: first frame "
                                                                     "has zero leg length"),
        ({"mode": "inbetween", "motion": given, "end": nan.tolist(), "seconds": 1}, "end: contains 1 NaN"),
        ({"mode": "inbetween", "motion": given, "seconds": 1}, "edit mode 'inbetween' needs end"),
        ({"mode": "complete", "motion": given}, "edit mode 'complete' needs seconds"),
        ({"mode": "body"}, "edit mode 'body' needs motion"),
        ({"mode": "path", "seconds": 2}, "edit mode 'path' needs path"),
        ({"mode": "complete", "motion": given, "end": given, "seconds": 1}, "end is not used by edit mode 'complete'"),
        ({"mode": "body", "motion": given, "seconds": 3}, "seconds is not used by edit mode 'body'"),
        ({"mode": "body", "motion": given, "keep": "tail"}, "unknown joint or group 'tail'"),
        ({"mode": "body", "motion": given, "keep": [30]}, "joint index 30 is out of range"),
        ({"mode": "body", "motion": given, "keep": "lower,upper"}, "every joint is kept; nothing is left to generate"),
        ({"mode": "path", "path": [[0, 0], [300, 0]], "seconds": 2}, "faster than 12 m/s"),
        ({"mode": "path", "path": [[0, 0]], "seconds": 2}, "at least two [x, z] points"),
        ({"mode": "path", "path": [[0, 0, 0], [1, 1, 1]], "seconds": 2}, "path.0: List should have at most 2 items"),
        ({"mode": "complete", "motion": given, "seconds": 9, "model": "mdm"}, "exceeds this model's limit of 196"),
        ({"mode": "complete", "motion": given, "seconds": 60}, "exceeds this model's limit of 1200"),
        ({"mode": "complete", "motion": given, "seconds": 1e308}, "seconds: Input should be less than or equal"),
        ({"mode": "body", "motion": {"job": "0123abcd"}}, "motion: no job '0123abcd'"),
        ({"mode": "body", "motion": {"job": "../../etc"}}, "motion: no job '../../etc'"),
        ({"mode": "body", "motion": {"job": "0123abcd", "frames": 3}}, "Extra inputs are not permitted"),
        ({"mode": "body", "motion": given, "num_samples": 99}, "num_samples"),
        ({"mode": "body", "motion": given, "prompt": ""}, "prompt is empty"),
        ({"mode": "body", "motion": given, "prompt": None}, "prompt: Input should be a valid string"),
        ({"mode": "body", "motion": given, "keep": ["\u00b2"]}, "unknown joint or group"),  # a digit int() refuses
        ({"mode": "body", "motion": [[]] * 30_000}, "motion"),  # bounded before it unfolds: no 170 MB of lists
        ({"mode": "path", "path": [[0, 0]] * 10_001, "seconds": 2}, "path"),
    ]


def test_bad_edits_are_one_line_422s_naming_the_field(idle, source):
    for body, says in bad_cases(source[1]):
        r = post_edit(idle, {"prompt": WAVE, **body})
        assert r.status_code == 422, (body.get("mode"), says, r.text[:300])
        error = r.json()["error"]
        assert says in error and "\n" not in error, (says, error)
    assert idle.app.state.service.queue_rows() == 0  # none was queued


def test_a_given_job_must_be_done_and_the_callers(client, source, tmp_path):
    r = post_edit(client, {"mode": "body", "prompt": WAVE, "motion": {"job": source[0], "sample": 1}})
    assert r.status_code == 422 and r.json()["error"] == "motion: sample must be between 0 and 0, got 1"
    svc = Service(ServeSettings(store=tmp_path / "store"))
    svc.load()
    with TestClient(create_app(svc, api_keys=["key-a", "key-b"], start=False)) as c:
        queued = c.post("/v1/motions", json={"prompt": WALK, "seconds": 2}, headers={"x-api-key": "key-a"}).json()
        ask = {"mode": "body", "prompt": WAVE, "motion": {"job": queued["id"]}}
        r = post_edit(c, ask, **{"x-api-key": "key-a"})
        assert r.status_code == 422 and r.json() == {"error": f"motion: job {queued['id']} is queued, not done",
                                                     "field": "motion"}
        r = post_edit(c, ask, **{"x-api-key": "key-b"})  # another key's job is no job, as for GET
        assert r.status_code == 422 and r.json()["error"] == f"motion: no job {queued['id']!r}"
        assert post_edit(c, ask).status_code == 401


def test_an_unsafe_prompt_is_refused_or_its_rewrite_edited(idle, source):
    body = {"mode": "complete", "motion": source[1].tolist(), "seconds": 1}
    r = post_edit(idle, {"prompt": UNSAFE, **body})
    assert r.status_code == 422, r.text
    refused = r.json()
    assert refused["refused"] is True and "level 3" in refused["error"] and "\n" not in refused["error"]
    assert refused["safety"][0]["action"] == "refused" and refused["safety"][0]["spans"]
    r = post_edit(idle, {"prompt": UNSAFE, "rewrite_unsafe": True, **body})
    assert r.status_code == 202 and r.json()["status"] == "queued"
    assert r.json()["safety"][0]["action"] in ("rewrite", "span-rewrite")
    assert r.json()["generated_from"] == r.json()["safety"][0]["generated_from"] != UNSAFE


def test_the_body_limit_fits_two_196_frame_motions_of_features(idle, source):
    gen = load_generator("dip")
    features = motion_features(np.concatenate([source[1]] * 5)[:197], gen)  # 196 frames
    body = json.dumps({"mode": "inbetween", "prompt": WAVE, "motion": features.tolist(), "end": features.tolist(),
                       "seconds": 1})  # every digit of each float32: about 20 bytes a number
    assert features.shape == (196, 263) and 2_000_000 < len(body) < MAX_EDIT_BODY_BYTES
    r = idle.post("/v1/edits", content=body, headers={"content-type": "application/json"})
    assert r.status_code == 202 and r.json()["frames"] == 196 + 20 + 196
    r = idle.post("/v1/edits", content=b" " * (MAX_EDIT_BODY_BYTES + 1), headers={"content-type": "application/json"})
    assert r.status_code == 413 and r.json()["error"] == f"request body over {MAX_EDIT_BODY_BYTES} bytes"
    r = idle.post("/v1/motions", content=b" " * 70_000, headers={"content-type": "application/json"})
    assert r.status_code == 413  # the other routes keep their 64 KiB


def test_a_queued_edit_survives_a_restart_with_its_given_motion(tmp_path, source):
    store = tmp_path / "store"
    given = source[1][:30].tolist()
    before = Service(ServeSettings(store=store))
    before.load()  # no workers: the edits stay queued, as in a server that stopped before running them
    with TestClient(create_app(before, start=False)) as c:
        kept = post_edit(c, {"mode": "complete", "prompt": WAVE, "motion": given, "seconds": 1, "seed": 7}).json()
        lost = post_edit(c, {"mode": "body", "prompt": WAVE, "motion": given}).json()
    record = json.loads((store / "jobs" / kept["id"] / "job.json").read_text())
    assert record["status"] == "queued" and record["kind"] == "edit"
    assert record["request"]["motion"] == {"shape": [30, 22, 3]}  # the motion itself is in given.npz
    (store / "jobs" / lost["id"] / GIVEN_FILE).unlink()
    after = Service(ServeSettings(store=store, batch_window_s=0.0))
    with TestClient(create_app(after)) as c:
        job = wait_done(c, kept["id"])
        gone = c.get(f"/v1/motions/{lost['id']}").json()
    assert job["status"] == "done", job.get("error")
    want = edit_with(load_generator("dip"), "complete", WAVE, motion=given, seconds=1, seed=7).joints()[0]
    np.testing.assert_allclose(np.asarray(job["joints"][0]), want, atol=2e-4)
    assert gone["status"] == "failed" and gone["error"] == GIVEN_LOST
    assert json.loads((store / "jobs" / lost["id"] / "job.json").read_text())["status"] == "failed"


def test_path_json_is_never_read_as_a_file_name(idle):
    # the CLI reads a path or motion string ending in .json/.txt/.npy as a file; the service takes arrays only
    for body in ({"mode": "path", "path": "/etc/hosts.txt", "seconds": 2},
                 {"mode": "body", "motion": "/etc/hosts.npy"}):
        r = post_edit(idle, {"prompt": WAVE, **body})
        assert r.status_code == 422 and "Input should be a valid" in r.json()["error"], r.text
