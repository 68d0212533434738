import numpy as np
import pytest

from gr_jax.data import InMemorySequence, SliceSequence
from gr_jax.geometry.camera import Intrinsics


def _seq(n=10):
    intr = Intrinsics.create(10, 10, 2, 2, 5, 5)
    t = np.arange(n) / 10.0
    rgb = np.random.default_rng(0).random((n, 5, 5, 3)).astype(np.float32)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[:, 0, 3] = np.arange(n)
    imu = np.c_[np.arange(0, n / 10, 0.02), np.zeros((5 * n, 6))]
    return InMemorySequence("s", intr, t, rgb, depth=rgb[..., 0] + 1, poses=poses, imu=imu)


def test_slice_sequence_maps_frames_and_ground_truth():
    base = _seq()
    s = SliceSequence(base, 2, 9, 3)
    assert len(s) == 3
    np.testing.assert_allclose(s.timestamps, [0.2, 0.5, 0.8])
    np.testing.assert_allclose(s.gt_poses[:, 0, 3], [2, 5, 8])
    f = s[1]
    np.testing.assert_array_equal(f.rgb, base[5].rgb)
    assert f.imu[:, 0].min() > 0.2 and f.imu[:, 0].max() <= 0.5
    with pytest.raises(ValueError, match="no frames"):
        SliceSequence(base, 20)
    with pytest.raises(IndexError):
        s[3]
