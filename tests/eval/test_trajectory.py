import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gr_jax.eval.trajectory import ate, rpe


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
    # the angle is arccos((trace - 1) / 2): an ulp of the trace near 1 is already sqrt(eps) rad
    assert r["rot_rmse_deg"] == pytest.approx(0.0, abs=np.degrees(np.sqrt(8 * np.finfo(float).eps)))
    est[:, :3, :3] = Rotation.from_rotvec(np.outer(np.arange(5), [0, 0, np.radians(2)])).as_matrix()
    assert rpe(est, gt, delta=2)["rot_rmse_deg"] == pytest.approx(4.0, rel=1e-6)


def test_bad_trajectories():
    with pytest.raises(ValueError):
        ate(np.zeros((3, 4, 4)), np.zeros((4, 4, 4)))
    with pytest.raises(ValueError, match="align"):
        ate(_traj(5), _traj(5), align="affine")
