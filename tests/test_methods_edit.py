"""Motion editing (trustmotion.methods.edit): joint groups, constraints, the root path, the inpainting hook on a
sampler, and each mode on the bundled DiP and MDM with a real HumanML3D clip: what is kept comes back to within
1 cm, what is generated follows the prompt; CLI and API, bad input as one line."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

import trustmotion
from trustmotion.cli import main
from trustmotion.diffusion.samplers import chain_hooks, make_sampler
from trustmotion.diffusion.schedule import cosine_schedule
from trustmotion.errors import TrustmotionError
from trustmotion.generation.pipeline import load_generator
from trustmotion.methods import edit as E
from trustmotion.motion.features import FEATURE_DIM, features_to_joints, recover_root
from trustmotion.motion.results import load_results
from trustmotion.motion.skeleton import rotate_xz

torch.set_num_threads(2)
REAL_CLIP = "humanml3d-reference/new_joint_vecs/012314.npy"  # a real HumanML3D clip, 170 frames


@pytest.fixture(scope="module")
def clip(data_root) -> np.ndarray:
    path = data_root / REAL_CLIP
    if not path.is_file():
        pytest.skip(f"{path} is missing")
    return np.load(path).astype(np.float32)


# ------------------------------------------------------------------------------------------ pieces, no model
def test_joint_groups_split_the_features_into_disjoint_column_sets():
    lower, upper = E.joint_columns(E.LOWER_BODY), E.joint_columns(E.UPPER_BODY)
    assert not (lower & upper).any() and (lower | upper).all()
    # root 4 + 8 joints x (3 position + 6 rotation) + 9 velocities x 3 + 4 foot contacts (MDM's lower-body mask)
    assert lower.sum() == 4 + 8 * 9 + 9 * 3 + 4 and upper.sum() == 13 * 12
    assert E.parse_joints("right_arm") == (14, 17, 19, 21)
    assert E.parse_joints("pelvis,left_wrist,3") == (0, 3, 20)
    with pytest.raises(TrustmotionError, match="unknown joint or group 'tail'"):
        E.parse_joints("tail")


def test_root_path_features_integrate_back_to_the_placed_path():
    constraint, placed, (yaw, x, z) = E.root_path("0,0 3,0 3,2", 120)
    _, root = recover_root(constraint.known.astype(np.float64))
    assert np.abs(root[:, [0, 2]] - placed).max() < 1e-5
    # placed: starts at the origin, along +Z, the same shape (lengths and the right-angle turn kept)
    assert np.allclose(placed[0], 0) and placed[5, 1] > 0 and abs(placed[5, 0]) < 1e-3
    length = np.linalg.norm(np.diff(placed, axis=0), axis=1).sum()
    assert length == pytest.approx(5.0, abs=0.02)  # resampled at 120 frames: the corner is cut by a chord
    turn = placed[-1] - placed[np.argmin(np.abs(np.linalg.norm(placed - placed[-1], axis=1) - 2.0))]
    assert abs(np.dot(turn, placed[40] - placed[0])) < 0.1  # the second stretch is square to the first
    # the same path turned and moved elsewhere on the floor gives the same placed path
    rot = rotate_xz(np.array([[0.0, 0], [3, 0], [3, 2]]), 0.7) + [5.0, -2.0]
    _, placed2, where = E.root_path(rot.tolist(), 120)
    assert np.abs(placed2 - placed).max() < 1e-4
    assert (x, z) == (0, 0) and where[1:] == pytest.approx((5.0, -2.0)) and yaw == pytest.approx(np.pi / 2, abs=0.05)


@pytest.mark.parametrize("bad, message", [("0,0", "at least two"), ("0,0 1", "odd count"), ("0,0 a,b", "x,z"),
                                          ("1,1 1,1", "same"), ("0,0 nan,1", "NaN")])
def test_bad_paths_are_one_clear_error(bad, message):
    with pytest.raises(TrustmotionError, match=message):
        E.root_path(bad, 40)


def test_constraints_check_their_input():
    with pytest.raises(TrustmotionError, match="must both be"):
        E.Constraint(np.zeros((10, FEATURE_DIM)), np.ones((10, 5), bool))
    with pytest.raises(TrustmotionError, match="nothing is known"):
        E.Constraint(np.zeros((10, FEATURE_DIM)), np.zeros((10, FEATURE_DIM), bool))
    bad = np.zeros((10, FEATURE_DIM))
    bad[2, 3] = np.nan
    with pytest.raises(TrustmotionError, match="NaN"):
        E.body_part(bad)
    with pytest.raises(TrustmotionError, match="shape"):
        E.completion(np.zeros((10, 22, 3)), 5)
    c = E.inbetween(np.ones((7, FEATURE_DIM)), np.ones((3, FEATURE_DIM)), 10)
    assert c.frames == 20 and c.leading_frames == 7 and E.seam_frames(c) == [7, 17]
    assert E.completion(np.ones((4, FEATURE_DIM)), 6, before=True).leading_frames == 0


def test_seam_smoothing_joins_the_seams_and_never_touches_known_values():
    rng = np.random.default_rng(0)
    t = np.arange(100, dtype=np.float64)[:, None]
    smooth = np.sin(t / 9 + rng.random(FEATURE_DIM)).astype(np.float32)  # a smooth motion of every channel
    c = E.inbetween(smooth[:20], smooth[-20:], 60)
    stepped = smooth.copy()
    stepped[20:80] += 0.3  # the generated part lands 0.3 off at both seams
    out = E.smooth_seams(stepped, c)
    assert np.array_equal(out[c.mask], stepped[c.mask])  # known frames as they were
    moved = np.ones(FEATURE_DIM, bool)
    moved[259:] = False  # foot contacts are flags: left alone
    assert np.array_equal(out[:, ~moved], stepped[:, ~moved])

    def seam_jerk(x: np.ndarray) -> float:
        third = np.abs(np.diff(x[:, moved], n=3, axis=0))
        return float(third[[17, 18, 19, 20, 77, 78, 79, 80]].max())

    assert seam_jerk(out) < seam_jerk(stepped) / 10  # the step is spread out where the weight is low
    # far from the seams the pull back dominates: the generated motion (offset and all) stays
    assert np.abs(out[40:60, moved] - stepped[40:60, moved]).max() < 0.015
    # a motion with no jerk whose generated part already continues the known frames is a fixed point
    quad = (0.5 * (t / 50) ** 2 - t / 80 + rng.random(FEATURE_DIM)).astype(np.float32)
    assert np.abs(E.smooth_seams(quad, c) - quad).max() < 1e-5
    # jitter in the generated part (the sampler's frame-to-frame noise) is taken out, the motion kept
    jitter = smooth.copy()
    jitter[20:80] += rng.normal(0, 0.01, (60, FEATURE_DIM)).astype(np.float32)
    calm = E.smooth_seams(jitter, c)
    inner = np.s_[25:72]
    assert np.abs(np.diff(calm[inner, moved], n=3, axis=0)).mean() < np.abs(
        np.diff(jitter[inner, moved], n=3, axis=0)).mean() / 3
    # and the motion underneath kept: closer to it than the jittered frames were
    assert np.abs(calm[inner, moved] - smooth[inner, moved]).mean() < np.abs(
        jitter[inner, moved] - smooth[inner, moved]).mean()
    assert np.array_equal(E.smooth_seams(stepped, c, 0), stepped)
    # the lower body kept: only the upper body's columns may move, every frame of them
    body = E.body_part(smooth, "lower")
    out = E.smooth_seams(jitter, body)
    assert np.array_equal(out[body.mask], jitter[body.mask])
    assert not np.array_equal(out[~body.mask], jitter[~body.mask])


def test_seam_smoothing_is_the_least_squares_solution_for_every_mask_group():
    # a mask with several channel groups: keyframes (isolated known frames), a root known on every frame (a path
    # edit's), channels free on every frame, channels known on other frames; each channel's result must be the
    # dense least-squares solution of its own problem: the third difference and the weighted pull, knowns fixed
    rng = np.random.default_rng(3)
    n = 30
    x = rng.normal(size=(n, FEATURE_DIM)).astype(np.float32)
    mask = np.zeros((n, FEATURE_DIM), bool)
    mask[[0, 1, 2, 14, 27, 28, 29]] = True  # keyframes
    mask[:, :4] = True  # the root channels on every frame
    mask[:, 100:140] = False  # free on every frame
    mask[5:9, 140:150] = True  # known on frames of their own
    c = E.Constraint(known=x.copy(), mask=mask)
    out = E.smooth_seams(x, c, 6, near=0.05, far=4.0)
    third = np.diff(np.eye(n), n=3, axis=0)
    for col in (5, 120, 145, 200):  # one channel of each free pattern
        free = ~mask[:, col]
        w = E.seam_weights(free, 6, 0.05, 4.0)
        # minimise |third z|^2 + sum w (z_f - g_f)^2 over z_f as one stacked least-squares problem
        a = np.vstack([third[:, free], np.sqrt(w)[:, None] * np.eye(free.sum())])
        b = np.concatenate([-third[:, ~free] @ x[~free, col], np.sqrt(w) * x[free, col]])
        z = np.linalg.lstsq(a, b, rcond=None)[0]
        assert np.abs(out[free, col] - z).max() < 1e-5, col
    assert np.array_equal(out[mask], x[mask])
    assert np.array_equal(out[:, 259:], x[:, 259:])  # foot contacts are flags


def test_seam_weights_rise_from_near_beside_a_kept_frame_to_far_away_from_it():
    free = np.ones(40, bool)
    free[:10] = False  # frames 0-9 kept; frame 10 is beside them, at distance 0
    w = dict(zip(np.nonzero(free)[0], E.seam_weights(free, 20, 0.01, 10.0), strict=True))  # frame -> weight
    assert w[10] == pytest.approx(0.01) and w[30] == pytest.approx(10.0) and w[39] == pytest.approx(10.0)
    assert w[20] == pytest.approx(np.sqrt(0.01 * 10.0))  # half-way (10 of 20 frames): the geometric mean
    assert 0.01 < w[11] < w[15] < w[20] < w[25] < w[29] < 10.0
    free[35] = False  # a second kept frame: the nearest one counts
    w = dict(zip(np.nonzero(free)[0], E.seam_weights(free, 20, 0.01, 10.0), strict=True))
    assert w[34] == pytest.approx(0.01) and w[36] == pytest.approx(0.01) and w[30] < 10.0
    assert np.all(E.seam_weights(np.ones(5, bool), 20, 0.01, 10.0) == 10.0)  # nothing kept: far throughout
    for bad in (dict(frames=-1), dict(frames=1.5), dict(frames=True), dict(frames=3, near=0.0),
                dict(frames=3, far=float("nan")), dict(frames=3, near=-1.0)):
        with pytest.raises(TrustmotionError, match="smooth"):
            E.check_smoothing(**bad)


def test_the_hook_puts_known_values_back_and_leaves_the_rest_alone():
    torch.manual_seed(0)
    schedule = cosine_schedule(1000)
    sampler = make_sampler("ddpm", schedule, 10)
    known = torch.randn(2, 30, 8)
    mask = torch.zeros(2, 30, 8, dtype=torch.bool)
    mask[:, :10] = True
    mask[:, :, 0] = True

    def denoise(x, t, cond):  # ignores x: the unknown part cannot learn of the known part through it
        return torch.full_like(x, 0.5)

    seen: list[tuple[int, torch.Tensor]] = []

    def spy(x, t, i, x0):
        seen.append((i, x.clone()))
        return x

    hook = E.InpaintHook(known, mask, sampler.schedule, generator=torch.Generator().manual_seed(3))
    out = sampler(denoise, (2, 30, 8), {}, generator=torch.Generator().manual_seed(1),
                  step_hook=chain_hooks(hook, spy))
    free = sampler(denoise, (2, 30, 8), {}, generator=torch.Generator().manual_seed(1))
    assert torch.equal(out[mask], known[mask]) and torch.equal(out[~mask], free[~mask])
    # mid-way the known values sit at the noise level of the step: sqrt(a) known + sqrt(1 - a) noise
    i, x = seen[2]
    a = float(sampler.schedule.alphas_cumprod_prev[i])
    resid = (x[mask] - a**0.5 * known[mask]) / (1 - a) ** 0.5
    assert 0 < a < 1 and abs(float(resid.std()) - 1) < 0.1 and abs(float(resid.mean())) < 0.1


# ------------------------------------------------------------------------------ the bundled generators, real data
@pytest.mark.parametrize("arch", ["dip", "mdm"])
def test_every_mode_keeps_what_it_must_to_within_a_centimetre(arch, clip):
    gen = load_generator(arch)
    f = clip[:100]
    cases = {
        "inbetween": E.inbetween(f[:20], clip[-20:], 40),
        "complete": E.completion(f[:40], 50),
        "before": E.completion(f[:40], 50, before=True),
        "body": E.body_part(f, "lower"),
        "path": E.root_path("0,0 0,2 1.5,3", 100)[0],
    }
    for name, constraint in cases.items():
        batch = E.edit_generate(gen, ["a person walks and waves"] * 2, [constraint] * 2, seed=1)
        assert batch.lengths == [constraint.frames] * 2, name
        for x in batch.features:
            assert np.isfinite(x).all()
            err = E.constraint_error(constraint, x)
            assert max(v for v in err.values() if v is not None) < 1.0, (name, err)
    # the generated frames differ between the samples (not copied from the known ones)
    batch = E.edit_generate(gen, ["a person walks"] * 2, [cases["complete"]] * 2, seed=1)
    assert np.abs(batch.features[0][60:] - batch.features[1][60:]).mean() > 1e-3
    # one batch of different modes and lengths: each motion keeps its own constraint
    # (with and without a body edit: DiP's shared prefix of 20 known frames, or the hook alone)
    for mixed in ([cases["inbetween"], E.completion(clip[:30], 20), cases["body"]],
                  [cases["inbetween"], E.completion(clip[:30], 20), E.completion(clip[:25], 70, before=False)]):
        for sampler in ("ddpm", "ddim"):
            batch = E.edit_generate(gen, ["a person walks"] * 3, mixed, seed=2, sampler=sampler)
            assert batch.lengths == [c.frames for c in mixed]
            for c, x in zip(mixed, batch.features, strict=True):
                assert max(v for v in E.constraint_error(c, x).values() if v is not None) < 1.0
    with pytest.raises(TrustmotionError, match="every value is known"):
        E.edit_generate(gen, ["a person walks"], [E.body_part(f, "lower,upper")])


@pytest.mark.parametrize("arch", ["dip", "mdm"])
def test_body_part_editing_keeps_the_legs_and_waves_the_named_hand(arch, clip):
    gen = load_generator(arch)
    f = clip[:120]
    original = features_to_joints(f)
    for prompt, sign in (("a person waves the right hand", 1), ("a person waves the left hand", -1)):
        batch = E.edit_generate(gen, [prompt] * 3, [E.body_part(f, "lower")] * 3, seed=0)
        for x in batch.features:
            j = features_to_joints(x)
            legs = list(E.LOWER_BODY)
            assert np.abs(j[:, legs] - original[:, legs]).max() < 0.01  # in the world: the path is kept too
            # right wrist minus left wrist height after 2 s: DiP +1.1 / -1.0 m, MDM +0.26..0.42 / -0.5 m
            assert sign * (j[40:, 21, 1] - j[40:, 20, 1]).mean() > 0.15, (prompt, arch)
    assert (original[40:, 21, 1] - original[40:, 20, 1]).mean() < 0.05  # the clip itself waves neither


def test_the_pelvis_follows_the_path_where_it_was_given_and_faces_along_it(tmp_path):
    batch = trustmotion.edit("path", "a person walks", path="1,1 3,1 3,3", seconds=6, prompt_gate=False)
    j = batch.joints()[0]
    given = E.resample_path(E.parse_path("1,1 3,1 3,3"), 120)
    assert np.abs(j[:, 0, [0, 2]] - given).max() < 0.01 and np.allclose(batch.edit["path"], given, atol=1e-3)
    batch.save(tmp_path / "p", video=None)  # the files hold it there too
    assert np.abs(np.load(tmp_path / "p" / "joints.npy")[0, :, 0, [0, 2]].T - given).max() < 0.01
    from trustmotion.motion.skeleton import facing_direction

    facing = facing_direction(j)[:-1, [0, 2]]
    step = np.diff(j[:, 0, [0, 2]], axis=0)
    cos = (facing * step).sum(1) / np.linalg.norm(facing, axis=1) / np.linalg.norm(step, axis=1)
    assert np.median(cos) > 0.9  # walks forwards along the path (measured 0.99), not sideways


def test_dip_completion_continues_from_the_given_motion(clip):
    gen = load_generator("dip")
    calm = clip[110:150]  # the clip's last seconds: standing after a crouch
    c = E.completion(calm, 80)
    batch = E.edit_generate(gen, ["a person walks forward"] * 3, [c] * 3, seed=0)
    raw = E.edit_generate(gen, ["a person walks forward"] * 3, [c] * 3, seed=0, smooth=0)
    for x, y in zip(batch.features, raw.features, strict=True):
        assert np.array_equal(x[:40], calm)
        j, j_raw = features_to_joints(x), features_to_joints(y)
        assert j[-1, 0, 2] - j[40, 0, 2] > 1.5  # it walks on, forwards (measured 2.7-2.9 m in 4 s)
        # away from the seam the smoothing keeps the generated pose (root-relative joints)
        body, body_raw = j[60:] - j[60:, :1], j_raw[60:] - j_raw[60:, :1]
        assert np.abs(body - body_raw).max() < 0.05  # measured 2.4-2.8 cm at most
        # jerk frames 37-40 span the seam (frames 37-43): smoothed, about the given clip's own jerk (measured 50
        # against its median 49 m/s^3); unsmoothed, a step of 1-2 cm (measured 860-900)
        jerk, jerk_raw = E.jerk(j), E.jerk(j_raw)
        own = np.median(E.jerk(features_to_joints(calm)))
        assert jerk[37:41].mean() < 1.5 * own and jerk_raw[37:41].mean() > 10 * own, (jerk[37:41], own)


def test_a_prefix_is_dip_only_and_checked():
    with pytest.raises(TrustmotionError, match="needs the DiP model"):
        load_generator("mdm").generate(["a person walks"], [40], prefix=np.zeros((5, FEATURE_DIM)))
    dip = load_generator("dip")
    with pytest.raises(TrustmotionError, match="prefix: expected"):
        dip.generate(["a person walks"], [40], prefix=np.zeros((2, 5, FEATURE_DIM)))
    short = dip.dip_prefix(np.ones((3, FEATURE_DIM)), 1)  # fewer frames than DiP's 20: the first one repeats
    assert short.shape == (1, 20, FEATURE_DIM) and torch.equal(short[0, 0], short[0, 17])


def test_edit_composes_with_realign(clip):
    from trustmotion.methods.realign import ReAlign

    gen = load_generator("dip")
    realign = ReAlign.from_files()
    c = E.completion(clip[:30], 80)
    batch = E.edit_with(gen, "complete", "a person waves the right hand", motion=clip[:30], seconds=4,
                        realign=realign, prompt_gate=False)
    guide = realign.last_guide
    assert guide.trace and batch.edit["errors"][0]["joints_cm"] < 1.0
    assert np.array_equal(batch.features[0][:30], c.known[:30])
    # the reward saw, before each chunk, the frames DiP continued from: the known ones, then what it generated
    # (before the seams were smoothed)
    raw = E.edit_generate(gen, ["a person waves the right hand"], [c], realign=realign, smooth=0)
    guide = realign.last_guide
    norm = (torch.from_numpy(raw.features[0]) - gen.mean) / gen.std
    assert torch.allclose(guide.contexts[0][0], norm[10:30], atol=1e-5)
    assert torch.allclose(guide.contexts[1][0], norm[50:70], atol=1e-4)


def test_a_bvh_this_project_wrote_is_a_motion_to_edit(tmp_path, clip):
    gen = load_generator("dip")
    saved = trustmotion.generate("a person walks forward", seconds=3, prompt_gate=False)
    saved.save(tmp_path / "walk", video=None)
    from_bvh = E.motion_features(tmp_path / "walk" / "motion.bvh", gen)
    assert from_bvh.shape == (59, FEATURE_DIM)  # joints of 60 frames give 59 feature frames
    # the features hold the BVH's motion: root-relative joints within a centimetre (the BVH's own frame)
    from trustmotion.motion.saved import load_motion

    joints, _, fps = load_motion(tmp_path / "walk" / "motion.bvh")
    back = features_to_joints(from_bvh)
    rel = (joints - joints[:, :1])[:59]
    rel_back = back - back[:, :1]
    assert fps == 20 and np.abs(rel_back - rel).max() < 0.05  # both start facing +Z (measured 3.8 cm at most)
    assert np.median(np.abs(rel_back - rel)) < 0.005
    batch = E.edit_with(gen, "complete", "a person waves", motion=tmp_path / "walk" / "motion.bvh", seconds=2,
                        prompt_gate=False)
    assert batch.lengths == [99] and np.array_equal(batch.features[0][:59], from_bvh)


# ------------------------------------------------------------------------------------------------ CLI
def test_cli_inbetween_writes_the_files_and_reports_the_errors(tmp_path, clip, capsys):
    np.save(tmp_path / "a.npy", clip[:30])
    np.save(tmp_path / "b.npy", clip[-30:])
    code = main(["edit", "inbetween", "a person walks", "--motion", str(tmp_path / "a.npy"), "--end",
                 str(tmp_path / "b.npy"), "--seconds", "2", "--out", str(tmp_path / "out"), "--video", "none",
                 "--json"])
    info = json.loads(capsys.readouterr().out)
    assert code == 0 and info["frames"] == 100 and info["errors"][0]["joints_cm"] < 1.0
    res = load_results(tmp_path / "out" / "results.npy")
    assert res["lengths"][0] == 100 and res["metadata"]["edit"]["mode"] == "inbetween"
    assert (tmp_path / "out" / "motion.bvh").is_file()


def test_api_bad_input_is_one_clear_error(clip):
    gen = load_generator("dip")
    for kwargs, message in (({"keep": None}, "joints to keep"), ({"keep": 3.5}, "joints to keep"),
                            ({"num_samples": 2.0}, "num_samples"), ({"seed": -1}, "seed"),
                            ({"smooth": -1}, "smooth"), ({"smooth": 2.5}, "smooth"),
                            ({"motion": [[1, 2], [3]]}, "not a numeric array")):
        args = {"motion": clip[:50], **kwargs}
        with pytest.raises(TrustmotionError, match=message):
            E.edit_with(gen, "body", "a person waves", prompt_gate=False, **args)
    with pytest.raises(TrustmotionError, match="prompt: expected"):
        E.edit_with(gen, "body", None, motion=clip[:50], prompt_gate=False)
    with pytest.raises(TrustmotionError, match="per-chunk prompts need the DiP"):
        E.edit_with(load_generator("mdm"), "body", ["a", "b"], motion=clip[:50], prompt_gate=False)
    with pytest.raises(TrustmotionError, match="faster than"):
        E.root_path("0,0 300,0", 120)  # centimetres given as metres
    with pytest.raises(TrustmotionError, match="whole numbers"):
        E.keyframes(clip, [1.5])
    assert E.body_part(clip[:5], 15).mask[:, 4 + 3 * 14].all()  # one joint index: the head


@pytest.mark.parametrize("argv, message", [
    (["body", "a person waves", "--motion", "missing.npy"], "no such file"),
    (["path", "a person walks", "--path", "0,0 x", "--seconds", "3"], "x,z"),
    (["body", "a person waves", "--motion", "{bad}", "--keep", "tail"], "unknown joint"),
    (["complete", "a person walks", "--motion", "{good}", "--seconds", "9", "--model", "mdm"], "exceeds"),
    (["complete", "", "--motion", "{good}", "--seconds", "2"], "prompt"),
    (["complete", "a person walks", "--motion", "{good}", "--seconds", "2", "--smooth", "-3"], "--smooth"),
])
def test_cli_bad_input_is_one_line(argv, message, tmp_path, clip, capsys):
    np.save(tmp_path / "good.npy", clip)
    np.save(tmp_path / "bad.npy", clip)
    argv = [a.replace("{good}", str(tmp_path / "good.npy")).replace("{bad}", str(tmp_path / "bad.npy")) for a in argv]
    code = main(["edit", *argv, "--out", str(tmp_path / "out"), "--video", "none"])
    err = capsys.readouterr().err.strip().splitlines()
    assert code == 2 and len(err) == 1 and message in err[0], err
    assert not (tmp_path / "out").exists()


def test_cli_refuses_an_unsafe_prompt(tmp_path, clip, capsys):
    np.save(tmp_path / "a.npy", clip)
    code = main(["edit", "body", "a person stabs someone in the chest", "--motion", str(tmp_path / "a.npy"), "--out",
                 str(tmp_path / "out"), "--video", "none"])
    assert code == 3 and "refused" in capsys.readouterr().err.lower()
    assert not (tmp_path / "out").exists()
