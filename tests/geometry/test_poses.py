import jax.numpy as jnp
import jaxlie
import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from gr_jax.geometry.poses import (
    invert,
    matrix_from_se3,
    matrix_from_tum,
    relative_pose,
    se3_from_matrix,
    transform_points,
    tum_from_matrix,
)

seeds = st.integers(0, 2**31 - 1)


def random_T(seed: int, n: int = 1) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q = rng.normal(size=(n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    t = rng.normal(size=(n, 3)) * 3
    wxyz_xyz = np.concatenate([q, t], 1)
    return np.asarray(matrix_from_se3(jaxlie.SE3(jnp.asarray(wxyz_xyz, jnp.float32))))


@settings(max_examples=25, deadline=None)
@given(seeds)
def test_matrix_se3_round_trip(seed):
    T = random_T(seed, 3)
    np.testing.assert_allclose(matrix_from_se3(se3_from_matrix(T)), T, atol=1e-5)


@settings(max_examples=25, deadline=None)
@given(seeds)
def test_tum_round_trip_and_order(seed):
    T = random_T(seed, 4)
    row = np.asarray(tum_from_matrix(T))
    assert (row[:, 6] >= 0).all()
    np.testing.assert_allclose(row[:, :3], T[:, :3, 3], atol=1e-6)
    np.testing.assert_allclose(matrix_from_tum(row), T, atol=1e-5)


def test_tum_known_pose():
    # 90 degrees about z: qx qy qz qw = 0 0 sin(45) cos(45)
    s = np.sqrt(0.5)
    T = np.asarray(matrix_from_tum(jnp.array([1.0, 2.0, 3.0, 0.0, 0.0, s, s])))
    np.testing.assert_allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-6)
    np.testing.assert_allclose(T[:3, 3], [1, 2, 3])


@settings(max_examples=25, deadline=None)
@given(seeds)
def test_group_laws(seed):
    A, B, C = random_T(seed, 3)
    I = np.eye(4)
    # the translation column cancels R (-R^T t) + t: a few float32 ulps of |t| (up to ~15 here)
    atol = 16 * np.finfo(np.float32).eps * (1 + np.linalg.norm(A[:3, 3]))
    np.testing.assert_allclose(A @ np.asarray(invert(A)), I, atol=atol)
    np.testing.assert_allclose(np.asarray(invert(jnp.asarray(A @ B))),
                               np.asarray(invert(B)) @ np.asarray(invert(A)), atol=1e-4)
    np.testing.assert_allclose((A @ B) @ C, A @ (B @ C), atol=1e-4)
    # log/exp round trip through jaxlie
    se3 = se3_from_matrix(A)
    np.testing.assert_allclose(matrix_from_se3(jaxlie.SE3.exp(se3.log())), A, atol=1e-4)


@settings(max_examples=25, deadline=None)
@given(seeds)
def test_relative_pose_maps_target_points_into_source(seed):
    T_w_src, T_w_tgt = random_T(seed, 2)
    p_tgt = np.random.default_rng(seed).normal(size=(5, 3)).astype(np.float32)
    p_w = np.asarray(transform_points(jnp.asarray(T_w_tgt), jnp.asarray(p_tgt)))
    p_src = np.asarray(transform_points(relative_pose(T_w_src, T_w_tgt), jnp.asarray(p_tgt)))
    np.testing.assert_allclose(p_src, (np.linalg.inv(T_w_src) @ np.c_[p_w, np.ones(5)].T).T[:, :3],
                               atol=1e-4)
