"""Residuals and Jacobians: analytic == autodiff == finite differences through `retract`."""

import jax
import jax.numpy as jnp
import jaxlie
import numpy as np
import pytest
import scipy.linalg

from gr_jax.ba import residuals as res
from gr_jax.ba.synthetic import K_DEFAULT, make_synthetic


def _random_obs(rng, n, with_depth):
    rot = jax.vmap(lambda w: jaxlie.SO3.exp(w).as_matrix())(jnp.asarray(rng.normal(0, 0.5, (n, 3))))
    t = rng.normal(0, 0.5, (n, 3))
    X = rng.normal(0, 1.0, (n, 3)) + np.array([0, 0, 4.0])
    X[0] = np.asarray(rot[0]).T @ (np.array([0.1, 0.2, -1.0]) - t[0])  # behind the camera
    uv = rng.uniform(0, 500, (n, 2))
    depth = rng.uniform(1, 6, n) if with_depth else None
    if with_depth:
        depth[1] = 0.0  # no depth measured
    return (jnp.asarray(rot), jnp.asarray(t), jnp.asarray(X), jnp.asarray(uv),
            jnp.asarray(K_DEFAULT), None if depth is None else jnp.asarray(depth),
            None if depth is None else jnp.asarray(40.0))


@pytest.mark.parametrize("with_depth", [False, True])
def test_analytic_matches_autodiff(with_depth):
    with jax.enable_x64(True):
        args = _random_obs(np.random.default_rng(0), 64, with_depth)
        r1, Jc1, Jp1 = jax.jit(res.analytic_jacobians)(*args)
        r2, Jc2, Jp2 = jax.jit(res.autodiff_jacobians)(*args)
        assert r1.shape == (64, 3 if with_depth else 2)
        assert Jc1.shape == Jc2.shape and Jp1.shape == Jp2.shape
        np.testing.assert_allclose(r1, r2, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(Jc1, Jc2, rtol=1e-10, atol=1e-8)
        np.testing.assert_allclose(Jp1, Jp2, rtol=1e-10, atol=1e-8)
        assert np.all(np.isfinite(Jc1)) and np.all(np.isfinite(Jp1))


def test_jacobian_matches_finite_differences_through_retract():
    """The pose Jacobian is the derivative along the solver's own update T_wc exp(delta)."""
    with jax.enable_x64(True):
        rng = np.random.default_rng(1)
        R, t, X, uv, K, _, _ = _random_obs(rng, 8, False)
        T_cw = jnp.concatenate([jnp.concatenate([R, t[:, :, None]], -1),
                                jnp.tile(jnp.array([[[0, 0, 0, 1.0]]]), (8, 1, 1))], -2)
        T_wc = jnp.linalg.inv(T_cw)
        _, Jc, Jp = res.analytic_jacobians(R, t, X, uv, K)
        eps = 1e-6

        @jax.jit
        def central_differences():
            def pose(d):
                f = lambda s: res.residuals(*res.camera_from_world(res.retract(T_wc, s * d)),
                                            X, uv, K)
                return (f(1.0) - f(-1.0)) / (2 * eps)

            def point(dX):
                return (res.residuals(R, t, X + dX, uv, K)
                        - res.residuals(R, t, X - dX, uv, K)) / (2 * eps)

            e6, e3 = eps * jnp.eye(6), eps * jnp.eye(3)
            return (jax.vmap(pose, out_axes=-1)(jnp.broadcast_to(e6[:, None], (6, 8, 6))),
                    jax.vmap(point, out_axes=-1)(jnp.broadcast_to(e3[:, None], (3, 8, 3))))

        fd_pose, fd_point = central_differences()
        np.testing.assert_allclose(fd_pose[1:], Jc[1:], rtol=1e-5, atol=1e-4)
        np.testing.assert_allclose(fd_point[1:], Jp[1:], rtol=1e-5, atol=1e-4)


def test_se3_exp_matches_matrix_exponential_and_jaxlie():
    with jax.enable_x64(True):
        d = np.random.default_rng(2).normal(0, 1, (40, 6))
        d[:10, 3:] *= 1e-6
        d[10:12, 3:] = 0.0
        ours = np.asarray(jax.jit(res.se3_exp)(jnp.asarray(d)))
        twist = np.zeros((40, 4, 4))
        twist[:, :3, :3] = np.asarray(res._skew(jnp.asarray(d[:, 3:])))
        twist[:, :3, 3] = d[:, :3]
        exact = np.stack([scipy.linalg.expm(x) for x in twist])
        np.testing.assert_allclose(ours, exact, atol=1e-12)
        ref = jax.jit(jax.vmap(lambda x: jaxlie.SE3.exp(x).as_matrix()))(jnp.asarray(d))
        np.testing.assert_allclose(ours[12:], ref[12:], atol=1e-12)  # jaxlie's small-angle
        np.testing.assert_allclose(ours[:12], ref[:12], atol=1e-5)  # branch is first order


def test_residual_zero_at_ground_truth_and_finite_behind_camera():
    s = make_synthetic(4, 50, noise_px=0.0, seed=3)
    with jax.enable_x64(True):
        R_cw, t_cw = res.camera_from_world(jnp.asarray(s.T_wc_gt))
        args = (R_cw[s.cam_idx], t_cw[s.cam_idx], jnp.asarray(s.points_gt[s.pt_idx]),
                jnp.asarray(s.uv), jnp.asarray(s.K))
        np.testing.assert_allclose(res.residuals(*args), 0.0, atol=1e-9)
        r = res.residuals(*args, depth=jnp.asarray(s.depth), bf=40.0)
        np.testing.assert_allclose(r, 0.0, atol=1e-9)
        behind = res.analytic_jacobians(args[0], args[1], -args[2] * 10, *args[3:])
        assert all(np.all(np.isfinite(a)) for a in behind)
