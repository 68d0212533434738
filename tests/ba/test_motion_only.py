"""Motion-only BA: one pose against fixed points (tracking)."""

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gr_jax.ba import BAConfig, motion_chi2, motion_only, pad_observations, translation_information
from gr_jax.ba.synthetic import K_DEFAULT, look_at, project_np

# float32: the default function_tolerance (1e-6) is resolvable; 1e-10 is below float32 resolution
CFG = BAConfig(max_iterations=40)


@pytest.fixture(scope="module")
def frame():
    rng = np.random.default_rng(0)
    T = look_at(np.array([0.3, -5.0, 0.4]), np.zeros(3))
    X = rng.normal(0, 1.0, (400, 3))
    uv, z = project_np(T, X, K_DEFAULT)
    T0 = T.copy()
    T0[:3, :3] = T[:3, :3] @ Rotation.from_rotvec([0.02, -0.03, 0.01]).as_matrix()
    T0[:3, 3] += [0.1, -0.05, 0.08]
    return T, T0, X, uv, z, rng


def _run(T0, X, uv, config=CFG, **kw):
    args = [jnp.asarray(a, jnp.float32) for a in (T0, X, uv, K_DEFAULT)]
    return motion_only(*args, config=config, **kw)


def test_recovers_pose_noiseless(frame):
    T, T0, X, uv, _, _ = frame
    out, info = _run(T0, X, uv)
    assert info.summary()["reason"] in {"function_tolerance", "parameter_tolerance",
                                        "gradient_tolerance"}
    np.testing.assert_allclose(np.asarray(out), T, atol=2e-5)


def test_outliers_and_padding(frame):
    T, T0, X, uv, _, rng = frame
    noisy = uv + rng.normal(0, 1.0, uv.shape)
    bad = rng.random(len(uv)) < 0.1
    noisy[bad] += rng.uniform(20, 60, (bad.sum(), 2))
    Xp, uvp, w, mask, _ = pad_observations(jnp.asarray(X, jnp.float32),
                                           jnp.asarray(noisy, jnp.float32))
    assert uvp.shape[0] == 512 and int(mask.sum()) == 400
    out, info = _run(T0, Xp, uvp, weight=w, mask=mask)
    ref, _ = _run(T0, X, noisy)
    np.testing.assert_allclose(np.asarray(out), np.asarray(ref), atol=1e-5)
    assert np.abs(np.asarray(out)[:3, 3] - T[:3, 3]).max() < 0.02
    chi2 = np.asarray(motion_chi2(out, jnp.asarray(X, jnp.float32),
                                  jnp.asarray(noisy, jnp.float32), jnp.asarray(K_DEFAULT)))
    inlier = chi2 < 5.991
    assert np.mean(inlier[~bad]) > 0.9 and not np.any(inlier[bad])


def test_depth_prior(frame):
    T, T0, X, uv, z, _ = frame
    out, info = _run(T0, X, uv, depth=jnp.asarray(z, jnp.float32), bf=jnp.float32(40.0))
    np.testing.assert_allclose(np.asarray(out), T, atol=2e-5)


def test_degenerate_no_valid_observation(frame):
    _, T0, X, uv, _, _ = frame
    behind = 2 * T0[:3, 3] - X  # mirrored through the camera: all behind it
    out, info = _run(T0, behind, uv)
    assert np.all(np.isfinite(np.asarray(out)))
    assert int(info.num_valid) < 400 and np.isfinite(float(info.final_cost))
    out, info = _run(T0, X, uv, mask=jnp.zeros(400, bool))
    # zero gradient: no step is ever accepted, so the input pose comes back untouched
    np.testing.assert_array_equal(np.asarray(out), np.asarray(T0, np.float32))
    assert int(info.num_valid) == 0 and float(info.final_rmse_px) == 0.0


def test_bad_shapes_raise(frame):
    _, T0, X, uv, _, _ = frame
    with pytest.raises(ValueError, match="points"):
        _run(T0, X[:10], uv)


def test_centre_prior(frame):
    """prior_info 0 changes nothing; a very strong prior pins the centre; on a far, narrow scene
    where translation and rotation are nearly ambiguous, a weak prior at the true centre
    (worth ~20 one-pixel observations) removes most of the centre error that noise causes."""
    T, T0, X, uv, _, _ = frame
    rng = np.random.default_rng(7)  # its own: the fixture's generator depends on test order
    ref, _ = _run(T0, X, uv)
    zero, _ = _run(T0, X, uv, prior_center=jnp.asarray(T0[:3, 3], jnp.float32), prior_info=0.0)
    np.testing.assert_allclose(np.asarray(zero), np.asarray(ref), atol=1e-6)
    c_p = T[:3, 3] + np.array([0.05, 0.0, -0.05])
    pinned, _ = _run(T0, X, uv, prior_center=jnp.asarray(c_p, jnp.float32), prior_info=1e9)
    np.testing.assert_allclose(np.asarray(pinned)[:3, 3], c_p, atol=1e-3)

    # far wall patch: 60 units away, 4 units wide -> a centre shift is nearly a rotation
    Tw = look_at(np.array([0.0, -60.0, 0.0]), np.zeros(3))
    Xw = np.stack([rng.uniform(-2, 2, 300), rng.normal(0, 0.3, 300), rng.uniform(-2, 2, 300)], 1)
    uvw, _ = project_np(Tw, Xw, K_DEFAULT)
    noisy = uvw + rng.normal(0, 1.0, uvw.shape)
    Tw0 = Tw.copy()
    Tw0[:3, 3] += [0.5, 0.5, -0.5]
    free, _ = _run(Tw0, Xw, noisy)
    d = 60.0
    info = 20.0 * (K_DEFAULT[0, 0] / d) ** 2
    held, _ = _run(Tw0, Xw, noisy, prior_center=jnp.asarray(Tw[:3, 3], jnp.float32),
                   prior_info=info)
    err_free = np.linalg.norm(np.asarray(free)[:3, 3] - Tw[:3, 3])
    err_held = np.linalg.norm(np.asarray(held)[:3, 3] - Tw[:3, 3])
    assert err_free > 0.2 and err_held < 0.5 * err_free


def _schur_world_np(T, X, uv_unused=None, eps=1e-6):
    """Reference: the centre information with rotation marginalised, from central differences
    of the projection (float64) under c' = c + R v, R' = R exp(w) (first order, camera frame)."""

    def proj(v):
        R = T[:3, :3] @ Rotation.from_rotvec(v[3:]).as_matrix()
        Tp = np.eye(4)
        Tp[:3, :3], Tp[:3, 3] = R, T[:3, 3] + T[:3, :3] @ v[:3]
        return project_np(Tp, X, K_DEFAULT)[0].reshape(-1)

    J = np.stack([(proj(eps * e) - proj(-eps * e)) / (2 * eps) for e in np.eye(6)], 1)
    H = J.T @ J
    S = H[:3, :3] - H[:3, 3:] @ np.linalg.solve(H[3:, 3:], H[3:, :3])
    return T[:3, :3] @ S @ T[:3, :3].T


def test_translation_information_matches_finite_differences(frame):
    T, _, X, uv, _, _ = frame
    args = [jnp.asarray(a, jnp.float32) for a in (T, X, uv, K_DEFAULT)]
    S = np.asarray(translation_information(*args), np.float64)
    ref = _schur_world_np(T, X)
    # float32 Hessian of 400 points: relative error ~1e-5 of its largest entries
    np.testing.assert_allclose(S, ref, atol=1e-3 * np.abs(ref).max())
    # masked observations carry nothing: half the points masked = the other half's information
    mask = np.arange(len(X)) % 2 == 0
    S_half = np.asarray(translation_information(*args, mask=jnp.asarray(mask)), np.float64)
    ref_half = _schur_world_np(T, X[mask])
    np.testing.assert_allclose(S_half, ref_half, atol=1e-3 * np.abs(ref_half).max())


def test_translation_information_sees_a_step_that_looks_like_a_turn():
    """A far, narrow wall patch: a sideways step of the camera is nearly a rotation, so the
    weakest direction carries far less information per observation than in a deep scene."""
    rng = np.random.default_rng(3)
    n = 300
    unit = lambda d: (K_DEFAULT[0, 0] / d) ** 2  # one 1-px observation's worth at depth d

    def weakest(T, X, d):
        uv, _ = project_np(T, X, K_DEFAULT)
        args = [jnp.asarray(a, jnp.float32) for a in (T, X, uv, K_DEFAULT)]
        ev, V = np.linalg.eigh(np.asarray(translation_information(*args), np.float64))
        return ev[0] / unit(d), V[:, 0]

    Tw = look_at(np.array([0.0, -60.0, 0.0]), np.zeros(3))
    Xw = np.stack([rng.uniform(-2, 2, n), rng.normal(0, 0.3, n), rng.uniform(-2, 2, n)], 1)
    s_far, v_far = weakest(Tw, Xw, 60.0)
    Td = look_at(np.array([0.0, -3.0, 0.0]), np.zeros(3))
    Xd = np.stack([rng.uniform(-1.5, 1.5, n), rng.uniform(-2, 2, n), rng.uniform(-1.5, 1.5, n)], 1)
    s_deep, _ = weakest(Td, Xd, 3.0)
    # the patch's depth spread is 1 % of its distance: its weakest direction holds a tiny
    # fraction of one observation per point; the deep scene's several times more than that
    assert s_far < 0.01 * n and s_deep > 0.05 * n and s_deep > 20 * s_far
    assert abs(v_far[1]) < 0.2  # the weak direction is sideways, not along the view (world y)


def test_centre_prior_as_a_matrix(frame):
    """A scalar prior equals the same times the identity; a prior along one world axis pins
    that coordinate of the centre only, the others follow the observations."""
    T, T0, X, uv, _, _ = frame
    c_p = T[:3, 3] + np.array([0.05, 0.04, -0.05])
    c = jnp.asarray(c_p, jnp.float32)
    iso, _ = _run(T0, X, uv, prior_center=c, prior_info=300.0)
    mat, _ = _run(T0, X, uv, prior_center=c, prior_info=jnp.eye(3) * 300.0)
    np.testing.assert_allclose(np.asarray(mat), np.asarray(iso), atol=1e-5)
    axis = jnp.zeros((3, 3)).at[0, 0].set(1e9)
    pinned, _ = _run(T0, X, uv, prior_center=c, prior_info=axis)
    out = np.asarray(pinned)[:3, 3]
    assert abs(out[0] - c_p[0]) < 1e-3
    # y, z: pulled only through the coupling with x; they stay far nearer the data's centre
    # than the prior's offset (4 and 5 cm)
    assert abs(out[1] - T[1, 3]) < 0.01 and abs(out[2] - T[2, 3]) < 0.01
    with pytest.raises(ValueError, match="prior_info"):
        _run(T0, X, uv, prior_center=c, prior_info=jnp.ones(3))
