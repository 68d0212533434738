import jax.numpy as jnp
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gr_jax.geometry.align import apply_sim3, ls_scale, median_scale, umeyama


def _rot(rng):
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    w, x, y, z = q
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_umeyama_recovers_random_sim3(seed):
    rng = np.random.default_rng(seed)
    R, t, s = _rot(rng), rng.normal(size=3) * 2, float(rng.uniform(0.2, 5.0))
    src = rng.normal(size=(40, 3))
    dst = s * src @ R.T + t
    s_hat, R_hat, t_hat = umeyama(jnp.asarray(src), jnp.asarray(dst))
    np.testing.assert_allclose(s_hat, s, rtol=1e-3)
    np.testing.assert_allclose(R_hat, R, atol=1e-3)
    np.testing.assert_allclose(t_hat, t, atol=1e-2 * max(1.0, s))


def test_umeyama_se3_has_unit_scale_and_reflection_safe():
    rng = np.random.default_rng(1)
    R, t = _rot(rng), rng.normal(size=3)
    src = rng.normal(size=(30, 3))
    s, R_hat, _ = umeyama(jnp.asarray(src), jnp.asarray(src @ R.T + t), with_scale=False)
    assert float(s) == 1.0
    np.testing.assert_allclose(np.linalg.det(np.asarray(R_hat)), 1.0, atol=1e-5)
    np.testing.assert_allclose(R_hat, R, atol=1e-4)


def test_ls_scale_recovers_known_scale():
    rng = np.random.default_rng(2)
    d_slam = rng.uniform(0.5, 5.0, size=500)
    d_cnn = 2.7 * d_slam
    d_slam_bad = d_slam.copy()
    d_slam_bad[:10] = 0.0  # invalid SLAM depth is ignored
    # float32 inputs are each within half an ulp of the exact ratio; the two sums of n = 490
    # positive products are each within n eps (any summation order)
    np.testing.assert_allclose(ls_scale(jnp.asarray(d_cnn), jnp.asarray(d_slam_bad)), 2.7,
                               rtol=(2 * 490 + 2) * np.finfo(np.float32).eps)
    noisy = d_cnn + rng.normal(scale=0.01, size=500)
    np.testing.assert_allclose(ls_scale(jnp.asarray(noisy), jnp.asarray(d_slam)), 2.7, rtol=1e-2)


def test_median_scale():
    gt = jnp.array([1.0, 2.0, 3.0, 0.0])
    np.testing.assert_allclose(median_scale(gt / 4, gt), 4.0, rtol=1e-6)


def test_apply_sim3_moves_positions():
    T = np.tile(np.eye(4), (2, 1, 1))
    T[1, :3, 3] = [1.0, 0, 0]
    out = np.asarray(apply_sim3(2.0, jnp.eye(3), jnp.array([0.0, 1.0, 0.0]), jnp.asarray(T)))
    np.testing.assert_allclose(out[1, :3, 3], [2.0, 1.0, 0.0])
