"""trajectory_summary and RPE with frame ids: Sim3 for monocular, no errors in oracle mode,
gaps never measured as one step."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gr_jax.eval.trajectory import rpe, trajectory_summary


def _walk(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.05, (n, 3)), 0)).as_matrix()
    T[:, :3, 3] = np.cumsum(rng.normal(0, 0.1, (n, 3)), 0)
    return T


def test_monocular_trajectory_is_sim3_aligned_with_its_scale():
    gt = _walk(30)
    est = gt.copy()
    est[:, :3, 3] *= 0.25
    block = trajectory_summary(est, gt, np.arange(30), "file", "sim3")
    assert block["ate_rmse"] == pytest.approx(0.0, abs=1e-9)
    assert block["scale"] == pytest.approx(4.0, rel=1e-9)
    assert block["rpe_trans"] == pytest.approx(0.0, abs=1e-9)
    se3 = trajectory_summary(est, gt, np.arange(30), "file", "se3")
    assert se3["ate_rmse"] > 0.05 and se3["scale"] == 1.0


def test_lost_frames_are_counted_and_skipped():
    gt = _walk(20)
    est = gt.copy()
    est[[3, 4, 11]] = np.nan
    block = trajectory_summary(est, gt, np.arange(20), "slam", "sim3")
    assert (block["tracked_frames"], block["lost_frames"]) == (17, 3)
    assert block["ate_rmse"] == pytest.approx(0.0, abs=1e-9)


def test_oracle_and_missing_ground_truth_give_no_errors():
    gt = _walk(10)
    oracle = trajectory_summary(gt, gt, np.arange(10), "ground truth", "se3")
    no_gt = trajectory_summary(gt, None, np.arange(10), "file", "sim3")
    for block in (oracle, no_gt):
        assert block["ate_rmse"] is None and block["rpe_trans"] is None
        assert block["tracked_frames"] == 10


def test_rpe_pairs_only_frames_really_delta_apart():
    gt = _walk(12, seed=3)
    est = gt.copy()
    # A jump inside the gap 5 -> 8: measured as one step it would be a large error.
    est[8:, :3, 3] += [1.0, 0.0, 0.0]
    ids = np.array([0, 1, 2, 3, 4, 5, 8, 9, 10, 11])
    keep = np.isin(np.arange(12), ids)
    r = rpe(est[keep], gt[keep], 1, frame_ids=ids)
    assert r["pairs"] == 8  # 0-1 .. 4-5 and 8-9 .. 10-11
    assert r["trans_rmse"] == pytest.approx(0.0, abs=1e-9)
    naive = rpe(est[keep], gt[keep], 1)
    assert naive["trans_rmse"] > 0.2
    with pytest.raises(ValueError, match="no pair"):
        rpe(est[:3], gt[:3], 1, frame_ids=np.array([0, 2, 4]))
