"""The viewer at / in headless Chromium (Debian's `chromium`, driven by Playwright): type a prompt, press Generate,
watch it play, download the BVH and parse it, try an unsafe prompt, drop a BVH file. Screenshots go to
``$TRUSTMOTION_ARTIFACTS`` (default: the test's temporary folder)."""

from __future__ import annotations

import io
import os
import shutil
from pathlib import Path

import numpy as np
import pytest

from trustmotion.motion.bvh import parse_bvh

from .serve_server import free_port, start_server

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
playwright_api = pytest.importorskip("playwright.sync_api", reason="playwright is not installed (.[test] has it)")
pytestmark = [pytest.mark.slow,
              pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed (.ci/run installs it)")]
# WebGL without a GPU: Chromium's software renderer
ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--ignore-gpu-blocklist"]


@pytest.fixture(scope="module")
def server(tmp_path_factory):
    folder = tmp_path_factory.mktemp("viewer")
    port = free_port()
    proc = start_server(port, folder / "store")
    yield f"http://127.0.0.1:{port}"
    proc.kill()
    proc.wait(10)


@pytest.fixture(scope="module")
def artifacts(tmp_path_factory) -> Path:
    path = Path(os.environ.get("TRUSTMOTION_ARTIFACTS") or tmp_path_factory.mktemp("screenshots"))
    path.mkdir(parents=True, exist_ok=True)
    return path


@pytest.fixture()
def page(server):
    with playwright_api.sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, headless=True, args=ARGS)
        page = browser.new_page(viewport={"width": 1200, "height": 900}, accept_downloads=True)
        errors: list[str] = []
        page.on("pageerror", lambda e: errors.append(str(e)))
        elsewhere: list[str] = []  # nothing may come from a CDN: the machine may have no network
        page.on("request", lambda r: None if r.url.startswith((server, "data:", "blob:")) else elsewhere.append(r.url))
        page.goto(server)
        yield page
        browser.close()
        assert not errors, errors
        assert not elsewhere, elsewhere


def canvas_pixels(page) -> np.ndarray:
    import imageio.v3 as iio

    return iio.imread(io.BytesIO(page.locator("#stage canvas").screenshot()))[..., :3].astype(int)


def test_generate_watch_it_play_and_download_the_bvh(page, artifacts):
    page.wait_for_selector("#model option", state="attached")  # the models list loaded
    page.fill("#prompt", "a person waves with both hands")
    page.fill("#seconds", "3")
    page.fill("#samples", "2")
    page.click("#generate")
    page.wait_for_function("window.viewerState && window.viewerState.samples === 2", timeout=120_000)
    first = canvas_pixels(page)
    drawn = (np.abs(first - 255).sum(-1) > 60).mean()
    assert drawn > 0.002, f"the canvas is (nearly) blank: {drawn:.4%} of pixels drawn"
    state = page.evaluate("window.viewerState")
    page.wait_for_function(f"window.viewerState.frame !== {state['frame']}", timeout=10_000)
    second = canvas_pixels(page)
    assert np.abs(second - first).sum() > 0, "the skeleton did not move between frames"
    page.screenshot(path=str(artifacts / "viewer-generated.png"))
    assert page.locator("#verdict").get_attribute("data-action") == "as-written"

    with page.expect_download() as dl:
        page.click("#downloads a:has-text('BVH 2')")
    text = Path(dl.value.path()).read_text()
    motion = parse_bvh(text, source="downloaded.bvh")
    assert motion.n_frames == 60 and motion.n_joints == 22

    page.click("#play")  # pause, then scrub to a frame
    page.wait_for_function("window.viewerState.playing === false")
    page.fill("#scrub", "30")
    page.dispatch_event("#scrub", "input")
    page.wait_for_function("window.viewerState.frame === 30")
    page.wait_for_timeout(300)  # paused: it stays there
    assert page.evaluate("window.viewerState.frame") == 30


def test_an_unsafe_prompt_is_refused_on_the_page(page, artifacts):
    page.wait_for_selector("#model option", state="attached")
    page.fill("#prompt", "a man kicks another man in the face")
    page.click("#generate")
    page.wait_for_selector("#verdict.refused")
    assert "level 3" in page.inner_text("#verdict") and "kicks another man" in page.inner_text("#verdict")
    assert page.evaluate("window.viewerState.samples") == 0
    assert "tick “generate a safe rewrite”" in page.inner_text("#verdict")
    page.screenshot(path=str(artifacts / "viewer-refused.png"))
    page.check("#rewrite")  # then the page generates the engine's rewrite, and says so
    page.click("#generate")
    page.wait_for_selector("#verdict.rewritten")
    assert "generated from the rewrite" in page.inner_text("#verdict")
    page.wait_for_function("window.viewerState.samples === 1", timeout=120_000)


def test_a_dropped_bvh_plays_in_the_same_player(page, tmp_path, artifacts):
    from trustmotion.generation.pipeline import load_generator
    from trustmotion.motion.bvh import write_bvh

    joints = load_generator("dip").generate(["a person jumps"], [40], seed=0).joints()[0]
    path = write_bvh(joints, tmp_path / "jump.bvh", units="cm")
    data = path.read_text()
    page.evaluate("""(text) => {
        const dt = new DataTransfer();
        dt.items.add(new File([text], "jump.bvh"));
        document.getElementById("stage").dispatchEvent(new DragEvent("drop", {dataTransfer: dt, bubbles: true}));
    }""", data)
    page.wait_for_function("window.viewerState.samples === 1 && window.viewerState.length === 40")
    assert "22 joints, 40 frames" in page.inner_text("#status")
    # the page's forward kinematics puts the joints where trustmotion's BVH reader does (cm read as metres)
    head_js = page.evaluate("""async (text) => {
        const m = await import('/viewer/viewer.js');
        const frames = m.bvhPositions(m.parseBVH(text));
        return frames[10];
    }""", data)
    want = parse_bvh(data).positions[10] / 100.0
    np.testing.assert_allclose(np.asarray(head_js), want, atol=1e-4)
    page.screenshot(path=str(artifacts / "viewer-bvh.png"))
    page.evaluate("""() => {
        const dt = new DataTransfer();
        dt.items.add(new File(["HIERARCHY\\nROOT x {"], "broken.bvh"));
        document.getElementById("stage").dispatchEvent(new DragEvent("drop", {dataTransfer: dt, bubbles: true}));
    }""")
    page.wait_for_selector("#status.error")
    assert page.inner_text("#status").startswith("broken.bvh: ")


def test_the_api_pages_at_docs_render_from_the_vendored_swagger_ui(page, server):
    page.goto(f"{server}/docs")
    page.wait_for_selector('.opblock-summary-path:has-text("/v1/motions/{job_id}/motion.bvh")', timeout=30_000)
    paths = page.locator(".opblock-summary-path").all_inner_texts()
    assert "/v1/motions" in paths and "/v1/safety/classify" in paths and "/healthz" in paths
