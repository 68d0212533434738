"""Full BA and points-only BA on synthetic problems with known ground truth."""

import jax
import numpy as np
import pytest
from ba_problems import SIZE, to_problem

from gr_jax.ba import BAConfig, make_problem, observation_chi2, solve, solve_points
from gr_jax.ba.synthetic import make_synthetic, project_np

# float32 solves: the default function_tolerance (1e-6, ~16 ulps of the cost) is the smallest
# relative decrease a float32 cost of ~2400 terms resolves; 1e-10 could never trigger and left
# each stop to a cascade of rejected steps (parameter tolerance vs damping limit).
CFG = BAConfig(max_iterations=60)
CONVERGED = {"function_tolerance", "parameter_tolerance", "gradient_tolerance"}


def _errors(s, out):
    C, P = s.T_wc_gt.shape[0], s.points_gt.shape[0]
    T = np.asarray(out.T_wc[:C], np.float64)
    X = np.asarray(out.points[:P], np.float64)
    return (np.abs(T[:, :3, 3] - s.T_wc_gt[:, :3, 3]).max(),
            np.abs(T[:, :3, :3] - s.T_wc_gt[:, :3, :3]).max(),
            np.linalg.norm(X - s.points_gt, axis=1).max())


def _finite(problem, info):
    leaves = jax.tree_util.tree_leaves((problem, info))
    floats = [np.asarray(x) for x in leaves if np.asarray(x).dtype.kind == "f"]
    return all(np.all(np.isfinite(x)) for x in floats)


def test_recovers_ground_truth_from_perturbed_init(noiseless):
    p = to_problem(noiseless)
    out, info = solve(p, CFG)
    summary = info.summary()
    assert summary["reason"] in CONVERGED
    assert summary["final_cost"] < 1e-8 * summary["initial_cost"]
    t_err, r_err, x_err = _errors(noiseless, out)
    assert t_err < 1e-4 and r_err < 1e-5 and x_err < 1e-3
    trace = summary["cost_trace"]
    assert len(trace) == summary["iterations"] + 1 and np.all(np.diff(trace) <= 0)


def test_rmse_matches_pixel_noise():
    sigma = 0.7
    s = make_synthetic(**SIZE, noise_px=sigma, seed=4)
    out, info = solve(to_problem(s), CFG)
    rmse = float(info.final_rmse_px)
    n_res = 2 * s.uv.shape[0]
    n_par = 3 * s.points_gt.shape[0] + 6 * int(np.sum(~s.fixed_cam))
    assert abs(rmse - sigma) < 0.1 * sigma
    assert abs(rmse * np.sqrt(n_res / (n_res - n_par)) - sigma) < 0.1 * sigma
    assert _errors(s, out)[0] < 0.05


def test_fixed_cameras_and_points_bit_identical(noisy):
    fixed_cam = noisy.fixed_cam.copy()
    fixed_cam[5] = True
    fixed_pt = np.zeros(noisy.points_gt.shape[0], bool)
    fixed_pt[::7] = True
    p = to_problem(noisy, fixed_cam=fixed_cam, fixed_point=fixed_pt)
    out, info = solve(p, CFG)
    assert info.summary()["reason"] in CONVERGED
    C, P = fixed_cam.size, fixed_pt.size
    # bit equality is the contract: the solver selects the input for fixed blocks (jnp.where)
    np.testing.assert_array_equal(np.asarray(out.T_wc[:C][fixed_cam]),
                                  np.asarray(p.T_wc[:C][fixed_cam]))
    np.testing.assert_array_equal(np.asarray(out.points[:P][fixed_pt]),
                                  np.asarray(p.points[:P][fixed_pt]))
    moved = np.asarray(out.T_wc[:C, :3]) != np.asarray(p.T_wc[:C, :3])
    assert np.all(moved[~fixed_cam])
    np.testing.assert_array_equal(np.asarray(out.T_wc[C:]), np.asarray(p.T_wc[C:]))


def test_gross_outliers_are_down_weighted(noisy):
    clean, _ = solve(to_problem(noisy), CFG)
    rng = np.random.default_rng(5)
    uv = noisy.uv.copy()
    bad = rng.random(uv.shape[0]) < 0.1
    uv[bad] += rng.choice([-1, 1], (bad.sum(), 2)) * rng.uniform(20, 80, (bad.sum(), 2))
    robust, info = solve(to_problem(noisy, uv=uv), CFG)
    chi2, z = observation_chi2(robust)
    chi2 = np.asarray(chi2[: uv.shape[0]])
    assert np.all(chi2[bad] > 5.991) and np.mean(chi2[~bad] < 5.991) > 0.9
    assert np.all(np.asarray(z[: uv.shape[0]]) > 0)
    C = noisy.T_wc_gt.shape[0]
    error = lambda o: np.abs(np.asarray(o.T_wc[:C, :3, 3], np.float64)
                             - noisy.T_wc_gt[:, :3, 3]).max()
    # with loss="squared" these outliers move the cameras ~10x the noise-induced error
    assert error(robust) < 2.0 * error(clean)
    assert np.median(np.linalg.norm(np.asarray(robust.points[:100] - clean.points[:100]), axis=1)
                     ) < 0.01


def test_degenerate_input_neither_crashes_nor_nans(noisy):
    s = noisy
    mask = np.ones(s.uv.shape[0], bool)
    empty_cam = np.flatnonzero(~s.fixed_cam)[-1]
    mask[s.cam_idx == empty_cam] = False  # a camera with no observations
    once = np.flatnonzero(s.pt_idx == 3)
    mask[once[1:]] = False  # point 3 seen once
    X = s.points_init.copy()
    cam_c = np.flatnonzero(~s.fixed_cam)[0]
    X[7] = s.T_wc_init[cam_c, :3, 3] - 2.0 * s.T_wc_init[cam_c, :3, 2]  # behind camera cam_c
    seen_behind = np.flatnonzero((s.pt_idx == 7) & mask)
    X_beh = X[7] - s.T_wc_init[s.cam_idx[seen_behind], :3, 3]
    behind = np.einsum("oi,oi->o", X_beh, s.T_wc_init[s.cam_idx[seen_behind], :3, 2]) <= 0
    p = make_problem(s.T_wc_init.astype(np.float32), X.astype(np.float32), s.cam_idx, s.pt_idx,
                     s.uv.astype(np.float32), s.K.astype(np.float32), obs_mask=mask,
                     fixed_cam=s.fixed_cam)
    out, info = solve(p, CFG)
    assert _finite(out, info)
    summary = info.summary()
    assert summary["num_valid"] == mask.sum() - behind.sum() and behind.sum() >= 1
    assert summary["final_rmse_px"] < 1.5
    # no observation: its Schur block is an identity with a zero right-hand side, so the step is
    # exactly 0 and T exp(0) = T @ I reproduces T bit for bit
    np.testing.assert_array_equal(np.asarray(out.T_wc[empty_cam]), np.asarray(p.T_wc[empty_cam]))


def test_no_fixed_camera_is_damped_not_singular(noisy):
    p = to_problem(noisy, fixed_cam=np.zeros_like(noisy.fixed_cam))
    out, info = solve(p, CFG)
    assert _finite(out, info)
    assert float(info.final_rmse_px) < 1.2


def test_depth_prior_fixes_scale():
    s = make_synthetic(**SIZE, noise_px=0.0, num_fixed=1, seed=6)
    out, info = solve(to_problem(s, depth=s.depth, bf=40.0), CFG)
    assert info.summary()["reason"] in CONVERGED
    t_err, _, x_err = _errors(s, out)
    assert t_err < 1e-3 and x_err < 1e-2


@pytest.mark.slow
def test_depth_weight_zero_switches_the_prior_off(noisy):
    p = to_problem(noisy, depth=noisy.depth * 1.1, bf=40.0)
    off, _ = solve(p, BAConfig(depth_weight=0.0, max_iterations=60))
    plain, _ = solve(to_problem(noisy), CFG)
    np.testing.assert_allclose(np.asarray(off.points), np.asarray(plain.points), atol=1e-5)


def test_per_camera_intrinsics():
    s = make_synthetic(**SIZE, noise_px=0.0, seed=7)
    C = s.T_wc_gt.shape[0]
    Ks = np.tile(s.K, (C, 1, 1))
    Ks[:, 0, 0] *= np.linspace(0.8, 1.2, C)
    Ks[:, 1, 1] *= np.linspace(1.1, 0.9, C)
    uv = np.stack([project_np(s.T_wc_gt[c], s.points_gt[p][None], Ks[c])[0][0]
                   for c, p in zip(s.cam_idx, s.pt_idx, strict=True)])
    out, info = solve(to_problem(s, uv=uv, K=Ks), CFG)
    t_err, _, x_err = _errors(s, out)
    assert t_err < 1e-4 and x_err < 1e-3


def test_points_only_keeps_cameras(noiseless):
    p = to_problem(noiseless)
    p = p.replace(T_wc=p.T_wc.at[:12].set(noiseless.T_wc_gt.astype(np.float32)))
    out, info = solve_points(p, CFG)
    assert info.summary()["reason"] in CONVERGED
    np.testing.assert_array_equal(np.asarray(out.T_wc), np.asarray(p.T_wc))  # passed through
    assert _errors(noiseless, out)[2] < 1e-3


@pytest.mark.slow
def test_autodiff_jacobians_give_the_same_solution(noisy):
    p = to_problem(noisy)
    a, ia = solve(p, CFG)
    b, ib = solve(p, BAConfig(jacobian="autodiff", max_iterations=60))
    np.testing.assert_allclose(float(ia.final_cost), float(ib.final_cost), rtol=1e-4)
    np.testing.assert_allclose(np.asarray(a.points), np.asarray(b.points), atol=1e-3)


def test_one_compile_per_bucket():
    a = make_synthetic(**SIZE, seed=8)
    b = make_synthetic(**{**SIZE, "num_points": 104}, seed=9)
    pa, pb = to_problem(a), to_problem(b)
    assert jax.tree_util.tree_map(np.shape, pa) == jax.tree_util.tree_map(np.shape, pb)
    solve(pa, CFG)
    n = solve._cache_size()
    solve(pb, CFG)
    assert solve._cache_size() == n


@pytest.mark.slow
def test_cauchy_recovers_ground_truth(noiseless):
    out, info = solve(to_problem(noiseless), BAConfig(loss="cauchy", loss_scale=1.0))
    assert _errors(noiseless, out)[2] < 1e-3
