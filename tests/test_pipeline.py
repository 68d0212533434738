"""Pipeline pieces that need no rendering: which depth is fused, PoseSource checks."""

import warnings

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


@pytest.mark.parametrize("steps, min_steps, mode, expect, warns", [
    ([0, 1, 1, 4, 4, 6], 1, "online", [1, 3, 4, 5], False),  # 0: the pretrained network's depth
    ([0, 1, 1, 4, 4, 6], 5, "online", [5], True),  # fewer than half pass: said
    ([0, 1, 1, 4, 4, 6], 0, "online", [0, 1, 3, 4, 5], False),
    ([0, 0, 0, 0, 0, 0], 1, "online", [0, 1, 3, 4, 5], True),  # never stepped: fuse them all
    ([0, 1, 1, 4, 4, 6], 1, "final", [0, 1, 3, 4, 5], False),  # the final model re-predicts all
])
def test_online_fusion_skips_frames_saved_before_refinement_stepped(steps, min_steps, mode,
                                                                    expect, warns):
    seq, result = _seq_and_result()
    result["steps"] = np.array(steps)
    cfg = load_config(None, [f"tsdf.depth={mode}", f"tsdf.min_refine_steps={min_steps}"])
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        ks, depths = fused_depth(seq, _ConstantModel(), result, cfg, batch=1)
    assert any("frames passed" in str(w.message) for w in caught) == warns
    assert ks == expect
    if mode == "online":
        assert [float(d.mean()) for d in depths] == [float(k) for k in expect]


@pytest.mark.parametrize("max_ratio, expect", [
    (1.25, [0, 3, 5]),  # frame 1 at 1.46x its map points, frame 4 at 0.7x; frame 5: no points
    (1.5, [0, 1, 3, 4, 5]),  # 0.7 >= 1 / 1.5
    (None, [0, 1, 3, 4, 5]),
])
def test_online_fusion_skips_frames_off_their_map_points(max_ratio, expect):
    seq, result = _seq_and_result()
    result["point_ratio"] = np.array([1.0, 1.46, 1.0, 0.9, 0.7, np.nan])
    cfg = load_config(None, [f"tsdf.max_point_ratio={'null' if max_ratio is None else max_ratio}"])
    ks, _ = fused_depth(seq, _ConstantModel(), result, cfg, batch=1)
    assert ks == expect


def test_point_ratio_is_the_median_at_the_points_and_nan_without_enough():
    from gr_jax.refine.inputs import RefineFrame, pad_points
    from gr_jax.refine.run import MIN_RATIO_POINTS, point_ratio

    depth = np.tile(1.0 + np.arange(10, dtype=np.float32), (8, 1))  # depth = 1 + column u
    depth[0, 0] = 100.0  # one outlier pixel: the median ignores it
    uv = np.array([[0, 0], [3, 2], [5, 5], [9, 7], [4.4, 3.6], [2, 6]], np.float32)  # (u, v)
    frame = RefineFrame(0, 0.0, np.zeros((8, 10, 3), np.float32), np.eye(4, dtype=np.float32),
                        *pad_points(uv, 0.8 * (1.0 + np.round(uv[:, 0])), 16))
    # every point but the outlier at 1.25x; with u and v swapped they would not agree
    assert point_ratio(depth, frame) == pytest.approx(1.25)
    few = RefineFrame(0, 0.0, frame.image, frame.T_wc,
                      *pad_points(uv[:MIN_RATIO_POINTS - 1], np.ones(MIN_RATIO_POINTS - 1), 16))
    assert np.isnan(point_ratio(depth, few))


def test_negative_min_refine_steps_is_a_config_error():
    with pytest.raises(ValueError, match="tsdf.min_refine_steps"):
        load_config(None, ["tsdf.min_refine_steps=-1"])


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


class _ScanDepthSequence(InMemorySequence):
    """As EuRoC's reader: depth comes from a scan, so a frame without a pose has none."""

    def load_frame(self, i):
        f = super().load_frame(i)
        if f.T_wc is None or not np.isfinite(f.T_wc).all():
            f.T_wc, f.depth = None, None
        return f


def test_oracle_takes_frames_outside_the_ground_truth_as_lost():
    from gr_jax.refine.inputs import has_gt_depth, oracle_frames
    n = 5
    poses = np.tile(np.eye(4), (n, 1, 1))
    poses[[0, 4]] = np.nan  # ground truth starts after the images and ends before them
    depth = np.full((n, 8, 10), 2.0, np.float32)
    seq = _ScanDepthSequence("s", Intrinsics.create(10, 10, 4.5, 3.5, 10, 8),
                             np.arange(n) * 0.1, np.zeros((n, 8, 10, 3), np.float32), depth,
                             poses)
    assert seq[0].depth is None and has_gt_depth(seq)
    PoseSource().check(seq)
    with pytest.warns(UserWarning, match="2 of 5 frames have no ground-truth depth"):
        frames = list(oracle_frames(seq, (8, 10)))
    assert [f.tracking_ok for f in frames] == [False, True, True, True, False]
    assert not frames[0].mp_mask.any() and frames[1].mp_mask.any()
    bare = _ScanDepthSequence("s", seq.intrinsics, seq.timestamps, np.zeros((n, 8, 10, 3)),
                              depth, np.full((n, 4, 4), np.nan))
    assert not has_gt_depth(bare)
    with pytest.raises(ValueError, match="needs ground-truth depth"):
        next(oracle_frames(_ScanDepthSequence("s", seq.intrinsics, seq.timestamps,
                                              np.zeros((n, 8, 10, 3)), None, poses), (8, 10)))
