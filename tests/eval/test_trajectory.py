import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gr_jax.eval.trajectory import ate, rpe
from gr_jax.geometry.poses_np import orthonormalize


def _traj(n=50, seed=0):
    rng = np.random.default_rng(seed)
    T = np.tile(np.eye(4), (n, 1, 1))
    T[:, :3, :3] = Rotation.from_rotvec(np.cumsum(rng.normal(0, 0.05, (n, 3)), 0)).as_matrix()
    T[:, :3, 3] = np.cumsum(rng.normal(0, 0.1, (n, 3)), 0)
    return T


def _sim3(seed):
    rng = np.random.default_rng(seed)
    return (float(rng.uniform(0.3, 3.0)), Rotation.random(random_state=seed).as_matrix(),
            rng.normal(size=3) * 5)


@pytest.mark.parametrize("seed", range(5))
def test_ate_is_zero_after_sim3_alignment(seed):
    gt = _traj(seed=seed)
    s, R, t = _sim3(seed + 100)
    est = gt.copy()
    est[:, :3, :3] = R.T @ gt[:, :3, :3]
    est[:, :3, 3] = (gt[:, :3, 3] - t) @ R / s  # est = Sim3^-1 applied to gt
    res = ate(est, gt, align="sim3")
    assert res["rmse"] < 1e-6
    assert res["scale"] == pytest.approx(s, rel=1e-6)
    assert ate(est, gt, align="se3")["rmse"] > 1e-3 or abs(s - 1) < 1e-3
    assert ate(est, gt, align="none")["rmse"] > 1e-3


def test_ate_hand_computed_offset():
    gt = _traj(10)
    est = gt.copy()
    est[:, 0, 3] += 0.5
    assert ate(est, gt, align="none")["rmse"] == pytest.approx(0.5)
    assert ate(est, gt, align="se3")["rmse"] == pytest.approx(0.0, abs=1e-9)


def test_rpe_known_drift():
    gt = np.tile(np.eye(4), (5, 1, 1))
    gt[:, 0, 3] = np.arange(5) * 1.0
    est = gt.copy()
    est[:, 0, 3] = np.arange(5) * 1.1
    r = rpe(est, gt, delta=1)
    assert r["trans_rmse"] == pytest.approx(0.1)
    # the angle is atan2 of the skew and trace parts: exact rotations give 0 to a few ulps
    assert r["rot_rmse_deg"] == pytest.approx(0.0, abs=np.degrees(8 * np.finfo(float).eps))
    est[:, :3, :3] = Rotation.from_rotvec(np.outer(np.arange(5), [0, 0, np.radians(2)])).as_matrix()
    assert rpe(est, gt, delta=2)["rot_rmse_deg"] == pytest.approx(4.0, rel=1e-6)


def test_rpe_rotation_ignores_drift_off_so3_and_reads_small_angles():
    """float32 solvers leave rotations ~1e-4 off SO(3); arccos of the trace read such a matrix
    (no rotation at all) as ~0.8 deg, and a 0.1 deg turn as anything from 0 to 1 deg."""
    gt = _traj(30, seed=3)
    rng = np.random.default_rng(7)
    sym = rng.normal(0, 1e-4, (30, 3, 3))
    est = gt.copy()
    est[:, :3, :3] = (np.eye(3) + sym + np.swapaxes(sym, 1, 2)) @ gt[:, :3, :3]
    assert rpe(est, gt)["rot_rmse_deg"] < 1e-4  # second order in the 1e-4 perturbation
    gt[:, :3, :3] = np.eye(3)  # then each step's rotation error is exactly the turn's step
    turn = Rotation.from_rotvec(np.outer(np.arange(30), [0, np.radians(0.1), 0])).as_matrix()
    est[:, :3, :3] = (np.eye(3) + sym + np.swapaxes(sym, 1, 2)) @ turn
    assert rpe(est, gt)["rot_rmse_deg"] == pytest.approx(0.1, rel=1e-3)


def test_orthonormalize_gives_rotations_and_keeps_the_rest():
    T = _traj(8)
    T[:, :3, :3] *= 1.0 + 1e-4
    T[:, :3, :3] += 1e-4 * np.random.default_rng(1).normal(size=(8, 3, 3))
    T[2] = np.nan  # a lost frame stays lost
    O = orthonormalize(T)
    ok = np.arange(8) != 2
    R = O[ok, :3, :3]
    np.testing.assert_allclose(R @ np.swapaxes(R, 1, 2), np.broadcast_to(np.eye(3), R.shape),
                               atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)
    np.testing.assert_allclose(R, T[ok, :3, :3], atol=1e-3)  # the nearest, not any rotation
    np.testing.assert_array_equal(O[:, :3, 3], T[:, :3, 3])
    assert np.isnan(O[2]).all()
    np.testing.assert_allclose(orthonormalize(O)[ok], O[ok], atol=1e-12)


def test_bad_trajectories():
    with pytest.raises(ValueError):
        ate(np.zeros((3, 4, 4)), np.zeros((4, 4, 4)))
    with pytest.raises(ValueError, match="align"):
        ate(_traj(5), _traj(5), align="affine")
