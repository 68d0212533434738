"""The dense Schur path (`schur="dense"`) against the pair path, and make_problem's choice."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from ba_problems import SIZE, to_problem

from gr_jax.ba import BAConfig, make_problem, problem_sizes, solve
from gr_jax.ba import solver as ba_solver
from gr_jax.ba.problem import dense_schur_cheaper, pair_count
from gr_jax.ba.schur import solve_schur, solve_schur_dense
from gr_jax.ba.synthetic import make_synthetic

CFG = BAConfig(max_iterations=60)


def _steps(p, lam=1e-3):
    """One damped step of each path from the same linearisation (float64)."""
    cfg = BAConfig()
    valid = ba_solver.valid_observations(p, cfg)
    info = ba_solver.information(p, valid, cfg)
    _, linearize = ba_solver._residual_terms(p, cfg, info, ~p.fixed_cam, ~p.fixed_point)
    system, _ = linearize(p.T_wc, p.points)
    pairs = solve_schur(system, lam, p.cam_idx, p.pt_idx, p.pair_a, p.pair_b, p.pair_mask, cfg)
    dense = solve_schur_dense(system, lam, p.cam_idx, p.pt_idx, cfg)
    return pairs, dense


def test_dense_step_equals_pair_step_with_a_point_seen_twice_in_one_camera():
    # float64: the two paths sum the same products in another order, so they agree to a few
    # ulps of the reduced system's condition; a wrong block (a pair left out, a sign) is O(1)
    s = make_synthetic(num_cams=6, num_points=40, obs_per_point=0, noise_px=1.0, seed=3)
    # a second observation of point 0 in the camera of its first (two detections of one
    # point: their W blocks add in the Hessian)
    extra = np.flatnonzero(s.pt_idx == 0)[0]
    cam = np.append(s.cam_idx, s.cam_idx[extra])
    pt = np.append(s.pt_idx, 0)
    uv = np.append(s.uv, s.uv[extra][None] + 0.7, 0)
    depth = np.append(s.depth, s.depth[extra])
    depth[::3] = 0.0  # a depth prior on two of three observations
    fixed = s.fixed_cam.copy()
    fixed[3] = True
    with jax.enable_x64(True):
        p = make_problem(s.T_wc_init, s.points_init, cam, pt, uv, s.K, fixed_cam=fixed,
                         depth=depth, bf=40.0, dtype=jnp.float64)
        ((cp, xp), pred_p), ((cd, xd), pred_d) = _steps(p)
        assert np.abs(np.asarray(cp)).max() > 1e-3  # a real step, not zeros on both sides
        np.testing.assert_allclose(np.asarray(cd), np.asarray(cp), rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(np.asarray(xd), np.asarray(xp), rtol=1e-8, atol=1e-10)
        np.testing.assert_allclose(float(pred_d), float(pred_p), rtol=1e-8)
        assert np.all(np.asarray(cd)[:6][fixed] == 0)


def test_dense_solve_recovers_ground_truth_as_the_pair_solve_does(noiseless, noisy):
    out, info = solve(to_problem(noiseless, schur="dense"), CFG)
    assert out.schur == "dense" and out.pair_a.shape == (0,)
    summary = info.summary()
    assert summary["final_cost"] < 1e-8 * summary["initial_cost"]
    C, P = noiseless.T_wc_gt.shape[0], noiseless.points_gt.shape[0]
    T, X = np.asarray(out.T_wc[:C], np.float64), np.asarray(out.points[:P], np.float64)
    assert np.abs(T[:, :3, 3] - noiseless.T_wc_gt[:, :3, 3]).max() < 1e-4
    assert np.linalg.norm(X - noiseless.points_gt, axis=1).max() < 1e-3
    # with noise both paths stop at the same optimum, to float32 solve precision
    a, ia = solve(to_problem(noisy), CFG)
    b, ib = solve(to_problem(noisy, schur="dense"), CFG)
    np.testing.assert_allclose(float(ib.final_cost), float(ia.final_cost), rtol=1e-4)
    np.testing.assert_allclose(np.asarray(b.points), np.asarray(a.points), atol=1e-3)
    # and their first steps agree through solve's dispatch: a dense problem run through the
    # pair path (no pairs: every off-diagonal camera block lost) would step elsewhere
    one = BAConfig(max_iterations=1)
    p1, i1 = solve(to_problem(noisy), one)
    d1, j1 = solve(to_problem(noisy, schur="dense"), one)
    moved = np.abs(np.asarray(p1.T_wc) - np.asarray(to_problem(noisy).T_wc)).max()
    assert moved > 1e-3 and int(i1.iterations) == int(j1.iterations) == 1
    np.testing.assert_allclose(np.asarray(d1.T_wc), np.asarray(p1.T_wc), atol=1e-4 * moved + 1e-6)
    np.testing.assert_allclose(float(j1.final_cost), float(i1.final_cost), rtol=1e-4)


def test_solve_refuses_a_schur_it_does_not_know(noisy):
    with pytest.raises(ValueError, match="schur"):
        solve(to_problem(noisy).replace(schur="auto"), CFG)


def test_auto_takes_the_dense_path_for_a_local_window_and_pairs_for_a_sparse_map():
    window = make_synthetic(num_cams=20, num_points=600, obs_per_point=12, seed=5)
    p = to_problem(window, schur="auto")
    assert p.schur == "dense" and problem_sizes(p)["pairs"] == 0
    sparse = make_synthetic(num_cams=60, num_points=600, obs_per_point=2, seed=6)
    q = to_problem(sparse, schur="auto")
    assert q.schur == "pairs" and problem_sizes(q)["pairs"] >= pair_count(
        sparse.pt_idx, np.ones(sparse.pt_idx.size, bool))
    assert not to_problem(window, schur="auto", pad=False).schur == "dense"  # needs padding
    # the cost rule itself: a 24-camera window with 200k pairs goes dense, a 64-camera map
    # whose points are seen a few times does not, nor a window past the memory bound
    assert dense_schur_cheaper(24, 4096, 196608)
    assert not dense_schur_cheaper(24, 3072, 12288)
    assert not dense_schur_cheaper(64, 6144, 393216)
    assert not dense_schur_cheaper(512, 65536, 10 ** 9)


def test_pair_count_and_bad_schur():
    pt = np.array([0, 0, 0, 1, 1, 2])
    assert pair_count(pt, np.ones(6, bool)) == 3 + 1
    assert pair_count(pt, np.array([1, 1, 0, 1, 1, 1], bool)) == 1 + 1
    s = make_synthetic(**SIZE, seed=7)
    with pytest.raises(ValueError, match="schur"):
        to_problem(s, schur="cholesky")
