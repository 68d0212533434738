"""Pipeline pieces that need no rendering: which depth is fused, PoseSource checks."""

import numpy as np
import pytest

from gr_jax.config import load_config
from gr_jax.data.sequence import InMemorySequence
from gr_jax.geometry.camera import Intrinsics
from gr_jax.pipeline import PoseSource, fused_depth


class _ConstantModel:
    def predict(self, rgb, params=None):
        return np.full(rgb.shape[:3], float(params), np.float32)


def _seq_and_result(n=6):
    rgb = np.zeros((n, 8, 10, 3), np.float32)
    seq = InMemorySequence("s", Intrinsics.create(10, 10, 4.5, 3.5, 10, 8), np.arange(n) * 0.1,
                           rgb)
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[2] = np.nan  # lost
    result = {"index": np.arange(n), "poses": poses, "params": 7.0,
              "refined": np.arange(n, dtype=np.float32)[:, None, None] * np.ones((1, 8, 10))}
    return seq, result


@pytest.mark.parametrize("mode", ["online", "final"])
def test_fused_depth_skips_lost_frames_and_follows_the_stride(mode):
    seq, result = _seq_and_result()
    cfg = load_config(None, [f"tsdf.depth={mode}", "tsdf.frame_stride=2"])
    ks, depths = fused_depth(seq, _ConstantModel(), result, cfg, batch=1)
    assert ks == [0, 4]
    expect = [0.0, 4.0] if mode == "online" else [7.0, 7.0]
    assert [float(d.mean()) for d in depths] == expect


def test_unknown_fusion_depth_is_a_config_error():
    with pytest.raises(ValueError, match="tsdf.depth"):
        load_config(None, ["tsdf.depth=best"])


def test_pose_source_checks():
    with pytest.raises(ValueError, match="need --trajectory"):
        PoseSource(points="p.npy")
    seq, _ = _seq_and_result()
    with pytest.raises(ValueError, match="no ground-truth poses"):
        PoseSource().check(seq)
    assert PoseSource("t.txt").align == "sim3"
    assert PoseSource("t.txt", metric=True).align == "se3"
