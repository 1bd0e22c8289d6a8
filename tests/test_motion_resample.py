"""Frame-rate conversion on analytic signals: linear interpolation, kept duration, slerp."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from trustmotion.errors import TrustmotionError
from trustmotion.motion.resample import output_times, resample, resample_at_times, resample_quaternions


def test_linear_signals_are_resampled_exactly_and_duration_kept():
    t = np.arange(91) / 30.0  # 3 s at 30 fps
    x = np.stack([2.0 * t - 1.0, -0.5 * t, np.full_like(t, 7.0)], axis=-1)[:, None, :]  # (T, 1, 3)
    y = resample(x, 30.0, 20.0)
    assert y.shape == (61, 1, 3)  # 3 s at 20 fps, both ends kept
    ty = np.arange(61) / 20.0
    assert np.allclose(y[:, 0, 0], 2.0 * ty - 1.0) and np.allclose(y[:, 0, 1], -0.5 * ty)
    assert np.allclose(y[:, 0, 2], 7.0)
    assert np.allclose(resample(x, 30.0, 30.0), x)


def test_smooth_signal_error_is_small_and_upsampling_works():
    t = np.arange(241) / 120.0
    s = np.sin(2 * np.pi * 1.5 * t)
    y = resample(s, 120.0, 20.0)
    assert y.shape == (41,)
    assert np.abs(y - np.sin(2 * np.pi * 1.5 * np.arange(41) / 20.0)).max() < 1e-3  # sampled on the grid
    up = resample(s[::6], 20.0, 120.0)  # linear between coarse samples
    assert up.shape == s.shape and np.abs(up - s).max() < 0.06


def test_frame_counts_follow_the_duration():
    cases = [(195, 30, 20, 130), (2, 30, 20, 1), (4, 30, 20, 3), (1, 30, 20, 1), (100, 29.99886, 20, 67)]
    for n, src, dst, want in cases:
        assert len(output_times(n, src, dst)) == want
        assert resample(np.zeros((n, 2)), src, dst).shape[0] == want


def test_irregular_times():
    times = np.array([0.0, 0.1, 0.15, 0.4, 0.5])
    vals = 3.0 * times + 1.0
    y = resample_at_times(vals, times, 20.0)
    assert np.allclose(y, 3.0 * np.arange(11) / 20.0 + 1.0)
    with pytest.raises(TrustmotionError, match="increase"):
        resample_at_times(vals, times[::-1], 20.0)


def test_slerp_follows_constant_angular_velocity():
    t = np.arange(31) / 30.0
    rot = Rotation.from_rotvec(np.outer(t * 2.0, [0.0, 0.6, 0.8]))  # 2 rad/s about a fixed axis
    q = rot.as_quat()
    q[1::2] *= -1  # sign flips must not matter
    out = resample_quaternions(q, 30.0, 20.0)
    want = Rotation.from_rotvec(np.outer(np.arange(21) / 20.0 * 2.0, [0.0, 0.6, 0.8]))
    assert (Rotation.from_quat(out) * want.inv()).magnitude().max() < 1e-9


@pytest.mark.parametrize("src, dst", [(0, 20), (30, -1), (float("nan"), 20)])
def test_bad_rates_are_rejected(src, dst):
    with pytest.raises(TrustmotionError, match="fps"):
        resample(np.zeros((5, 3)), src, dst)
