import warnings

import numpy as np
import pytest

import gr_jax.data.synthetic
from gr_jax.data import InMemorySequence, SliceSequence, open_sequence
from gr_jax.data.sequence import frame_range
from gr_jax.data.tum import write_tum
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


def test_frame_range_slices_and_names_the_length():
    base = _seq(10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert frame_range(base) is base and frame_range(base, 0, 10) is base
        s = frame_range(base, 3, 4)
    np.testing.assert_allclose(s.timestamps, [0.3, 0.4, 0.5, 0.6])
    np.testing.assert_allclose(s.gt_poses[:, 0, 3], [3, 4, 5, 6])
    np.testing.assert_allclose(frame_range(base, 7).timestamps, [0.7, 0.8, 0.9])
    with pytest.warns(UserWarning, match="5 frames from frame 8 asked, it has 10 frames"):
        assert len(frame_range(base, 8, 5)) == 2
    with pytest.raises(ValueError, match=r"start frame 10 is past the end of its 10 frames"):
        frame_range(base, 10)


def test_open_sequence_applies_start_and_frames_to_a_tum_export(tmp_path):
    base = _seq(8)
    tum = write_tum(base, tmp_path / "tum")
    s = open_sequence(tum, start=5, frames=2)
    assert len(s) == 2
    np.testing.assert_allclose(s.timestamps, base.timestamps[5:7], atol=1e-6)
    np.testing.assert_allclose(s.gt_poses, base.gt_poses[5:7], atol=1e-6)
    np.testing.assert_allclose(s[1].rgb, base[6].rgb, atol=0.5 / 255 + 1e-6)
    assert len(open_sequence(tum, start=6)) == 2 and len(open_sequence(tum, frames=3)) == 3
    with pytest.raises(ValueError, match="start frame 8 is past the end of its 8 frames"):
        open_sequence(tum, start=8)


def test_open_sequence_renders_synthetic_to_start_plus_frames(monkeypatch):
    asked = []

    def fake_load(split, name, num_frames=None, **kw):
        asked.append(num_frames)
        return _seq(num_frames or 10)

    monkeypatch.setattr(gr_jax.data.synthetic, "load_sequence", fake_load)
    name = gr_jax.data.synthetic.list_sequences("val")[0]
    s = open_sequence(f"synthetic:val/{name}", start=3, frames=4)
    np.testing.assert_allclose(s.timestamps, [0.3, 0.4, 0.5, 0.6])
    assert len(open_sequence(f"synthetic:val/{name}", start=2)) == 8
    assert asked == [7, None]
