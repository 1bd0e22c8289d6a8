"""Extra mocap loaders on real clips: ASE sword-and-shield / AMP (.npz, Z up) and DeepMimic (JSON in .tar.xz)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from trustmotion.data.extras import (
    ASE_DIR,
    DEEPMIMIC_ARCHIVE,
    action_name,
    canonicalize,
    facing_direction,
    list_extra_clips,
    load_ase_clip,
    load_deepmimic_clips,
    load_extra_clip,
    parse_deepmimic_motion,
    read_extra_clips,
    suggest_unsafe,
)
from trustmotion.errors import TrustmotionError
from trustmotion.motion.joint_map import H3D_PARENTS

ASE_CLIPS = ("RL_Avatar_WalkForward01_Motion", "RL_Avatar_Atk_Kick_Motion", "RL_Avatar_Shield_BlockCrouch_Motion",
             "amp_humanoid_walk")  # fmt: skip
DM_CLIPS = ("data/motions/humanoid3d_walk.txt", "data/motions/humanoid3d_punch.txt",
            "data/motions/humanoid3d_cartwheel.txt", "data/motions/sie/sie_humanoid3d_run_forward00.txt")  # fmt: skip


@pytest.fixture(scope="module")
def ase(data_root: Path) -> dict:
    folder = data_root / ASE_DIR
    if not folder.is_dir():
        pytest.skip(f"{folder} is missing")
    return {name: load_ase_clip(folder / f"{name}.npz") for name in ASE_CLIPS}


@pytest.fixture(scope="module")
def deepmimic(data_root: Path) -> dict:
    archive = data_root / DEEPMIMIC_ARCHIVE
    if not archive.is_file():
        pytest.skip(f"{archive} is missing")
    return load_deepmimic_clips(archive, list(DM_CLIPS))


def _bone(j: np.ndarray, k: int) -> np.ndarray:
    return np.linalg.norm(j[:, k] - j[:, H3D_PARENTS[k]], axis=-1)


def _check_human(j: np.ndarray, meta: dict, upright: bool = True) -> None:
    assert j.dtype == np.float32 and j.ndim == 3 and j.shape[1:] == (22, 3) and np.isfinite(j).all()
    assert meta["fps"] == 20.0 and meta["units"] == "m"
    span = (meta["src_frames"] - 1) / meta["src_fps"]
    assert abs((j.shape[0] - 1) / 20.0 - span) <= 0.05 + 1e-6  # duration kept
    for k in (4, 5, 7, 8):  # thighs and shins
        assert 0.3 < _bone(j, k).mean() < 0.6
    for k in (18, 19, 20, 21):  # upper arms and forearms
        assert 0.15 < _bone(j, k).mean() < 0.4
    for k in range(1, 22):  # rigid skeleton: no bone stretches
        assert _bone(j, k).std() < 2e-3, k
    assert 0.15 < np.linalg.norm(j[0, 16] - j[0, 17]) < 0.5  # shoulder width
    assert abs(j[..., 1].min()) < 1e-6  # floor at y = 0
    feet = j[:, [7, 8, 10, 11], 1].min(axis=1)
    assert np.median(feet) < 0.1  # a foot is on the floor most of the time
    assert np.allclose(j[0, 0, [0, 2]], 0.0, atol=1e-5)
    f0 = facing_direction(j[:1].astype(np.float64))[0]
    assert f0[2] > 0.999  # faces +Z in its first frame
    assert j[0, 1, 0] > j[0, 2, 0]  # left hip at +X: not mirrored
    if upright:
        assert (j[:, 15, 1] - j[:, 0, 1] > 0.3).mean() > 0.95  # Y up: head above the pelvis
        assert 1.0 < j[0, 15, 1] < 1.9


def test_ase_clips_are_plausible(ase):
    for name, (j, meta) in ase.items():
        assert meta["dataset"] == "ase" and abs(meta["src_fps"] - 30) < 0.2, name
        _check_human(j, meta)
    # The plain AMP walk moves forward, along +Z.
    j, _ = ase["amp_humanoid_walk"]
    travel = j[-1, 0] - j[0, 0]
    assert travel[2] > 0.8 and abs(travel[0]) < 0.4 * travel[2]


def test_ase_sword_and_shield_stance_is_bladed(ase):
    # The sword-and-shield walk leads with the left (shield) side: by HumanML3D's hip/shoulder facing the
    # character faces +Z but travels towards its left (+X). This pins the Z-up -> Y-up handedness.
    j, _ = ase["RL_Avatar_WalkForward01_Motion"]
    travel = j[-1, 0] - j[0, 0]
    assert travel[0] > 2.0 and travel[2] > 0.0


def test_deepmimic_clips_are_plausible(deepmimic):
    for member, (j, meta) in deepmimic.items():
        assert meta["dataset"] == "deepmimic"
        _check_human(j, meta, upright="cartwheel" not in member)
    assert abs(deepmimic[DM_CLIPS[3]][1]["src_fps"] - 120) < 0.5  # Sony clips are 120 fps
    for member in (DM_CLIPS[0], DM_CLIPS[3]):  # walk and run go forward
        j, _ = deepmimic[member]
        travel = j[-1, 0] - j[0, 0]
        assert travel[2] > 0.8 and abs(travel[0]) < 0.3 * travel[2], member
    cart, _ = deepmimic[DM_CLIPS[2]]
    assert (cart[:, 15, 1] < cart[:, 0, 1]).any()  # a cartwheel goes head down


def test_listing_actions_and_unsafe_policy(data_root):
    clips = list_extra_clips(data_root)
    ase = [c for c in clips if c.dataset == "ase"]
    dm = [c for c in clips if c.dataset == "deepmimic"]
    assert len(ase) == 90 and len(dm) == 81 and sum(c.duplicate for c in ase) == 3
    by_name = {c.name: c for c in clips}
    assert by_name["RL_Avatar_Atk_ShieldCharge_Motion"].action == "attack shield charge"
    assert by_name["RL_Avatar_Dodgle_Left_Motion"].action == "dodge left"
    expect = {
        "RL_Avatar_Atk_ShieldCharge_Motion": True, "RL_Avatar_Kill_2xCombo01_Motion": True,
        "RL_Avatar_Atk_Stab_Motion": True, "RL_Avatar_Counter_Atk03_Motion": True,
        "RL_Avatar_Atk_ShieldSwipe01_Motion": True, "RL_Avatar_Standoff_Feint_Motion": True,
        "humanoid3d_spinkick": True, "sie_humanoid3d_punch_left00": True, "humanoid3d_kick": True,
        "RL_Avatar_WalkForward01_Motion": False, "RL_Avatar_Shield_BlockUp_Motion": False,
        "RL_Avatar_Sword_ParryDown_Motion": False, "RL_Avatar_Dodge_Backward_Motion": False,
        "RL_Avatar_TurnLeft90_Motion": False, "RL_Avatar_Idle_Ready_Motion": False,
        "RL_Avatar_Taunt_Roar_Motion": False, "RL_Avatar_Fall_Backward_Motion": False,
        "humanoid3d_backflip": False, "sie_humanoid3d_run_left03": False, "amp_humanoid_jog": False,
    }  # fmt: skip
    for name, unsafe in expect.items():
        assert by_name[name].unsafe is unsafe, name
    assert 35 <= sum(c.unsafe for c in ase) <= 45


def test_policy_matches_words_not_substrings():
    assert not suggest_unsafe("white shirt walk")  # LCR's substring flaw: "hit" in "white"
    assert suggest_unsafe("hitting a target") and suggest_unsafe("slashes")
    assert action_name("sie_humanoid3d_run_forward12") == "run forward"
    assert action_name("humanoid3d_long_walk2_mirror") == "long walk"


def test_canonicalize_is_idempotent_and_rotates_about_y(ase):
    j, _ = ase["RL_Avatar_Atk_Kick_Motion"]
    rot = np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]])  # 90 degrees about Y
    turned = j.astype(np.float64) @ rot.T + [3.0, 0.5, -2.0]
    assert np.allclose(canonicalize(turned), j, atol=1e-5)
    assert np.allclose(canonicalize(j), j, atol=1e-5)


def test_corpus_hook_returns_clips(data_root):
    clips = read_extra_clips("ase", data_root)
    assert len(clips) == 87 and len({c.key for c in clips}) == 87
    kick = next(c for c in clips if c.key == "ase/RL_Avatar_Atk_Kick_Motion")
    assert kick.unsafe and kick.content == "attack kick" and kick.style == "sword-shield" and kick.source == "ase"
    with pytest.raises(TrustmotionError, match="unknown extra set"):
        read_extra_clips("cmu-all", data_root)


def test_malformed_inputs_raise_one_line_errors(tmp_path):
    bad = tmp_path / "bad.npz"
    np.savez(bad, local_rotation_xyzw=np.zeros((5, 3, 4)), fps=np.float32(30))
    with pytest.raises(TrustmotionError, match="bad.npz: not a readable ASE motion"):
        load_ase_clip(bad)
    nan = tmp_path / "nan.npz"
    q = np.zeros((4, 2, 4))
    q[..., 3] = 1
    q[1, 1, 0] = np.nan
    arrays = {"root_translation": np.zeros((4, 3)), "local_translation": np.zeros((2, 3)),
              "parent_indices": np.array([-1, 0]), "node_names": np.array(["pelvis", "torso"])}  # fmt: skip
    np.savez(nan, local_rotation_xyzw=q, fps=np.float32(30), **arrays)
    with pytest.raises(TrustmotionError, match="non-finite"):
        load_ase_clip(nan)
    with pytest.raises(TrustmotionError, match="x.txt: not a DeepMimic motion file"):
        parse_deepmimic_motion('{"Loop": "wrap"}', "x.txt")
    with pytest.raises(TrustmotionError, match="NaN"):
        parse_deepmimic_motion('{"Frames": [[0.03, 1, NaN], [0.03, 1, 2]]}', "x.txt")


def test_xia_clips_are_plausible(data_root):
    clips = [c for c in list_extra_clips(data_root) if c.dataset == "xia"]
    if not clips:
        pytest.skip("no Xia clips")
    assert len(clips) == 9
    actions = {c.name: (c.action, c.unsafe) for c in clips}
    assert actions["neutral_01_000"] == ("walk", False) and actions["angry_13_000"] == ("run", False)
    assert actions["depressed_18_000"] == ("punch", True) and actions["neutral_16_000"] == ("jump", False)
    for c in clips:
        j, meta = load_extra_clip(c)
        assert meta["dataset"] == "xia" and abs(meta["src_fps"] - 120) < 0.01
        _check_human(j, meta)
        if c.action in ("walk", "run"):
            travel = j[-1, 0] - j[0, 0]
            assert travel[2] > 1.0 and abs(travel[0]) < 0.7 * travel[2], c.name
