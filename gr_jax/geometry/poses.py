"""Pose helpers between jaxlie SE3, 4x4 matrices and TUM `tx ty tz qx qy qz qw` rows.

Kernels pass poses as 4x4 matrices `[..., 4, 4]` (easy to batch and pad); jaxlie is used for
the Lie algebra (exp/log, quaternion conversion). `T_wc` maps camera points to world;
`T_src_tgt` maps target-camera points into the source camera.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import jaxlie

from gr_jax._checks import check_trailing


def se3_from_matrix(T: jax.Array) -> jaxlie.SE3:
    """[..., 4, 4] -> jaxlie.SE3 (batched)."""
    check_trailing("T", T, (4, 4))
    T = jnp.asarray(T)
    batch = T.shape[:-2]
    flat = T.reshape((-1, 4, 4))
    se3 = jax.vmap(jaxlie.SE3.from_matrix)(flat)
    return jax.tree_util.tree_map(lambda x: x.reshape(batch + x.shape[1:]), se3)


def matrix_from_se3(T: jaxlie.SE3) -> jax.Array:
    """jaxlie.SE3 (any batch) -> [..., 4, 4]."""
    params = T.parameters()
    batch = params.shape[:-1]
    flat = jaxlie.SE3(params.reshape((-1, 7)))
    return jax.vmap(lambda p: jaxlie.SE3(p).as_matrix())(flat.wxyz_xyz).reshape(batch + (4, 4))


def tum_from_matrix(T: jax.Array) -> jax.Array:
    """[..., 4, 4] -> [..., 7] rows `tx ty tz qx qy qz qw` (TUM order, qw >= 0)."""
    wxyz_xyz = se3_from_matrix(T).wxyz_xyz
    q = wxyz_xyz[..., :4]
    q = jnp.where(q[..., :1] < 0, -q, q)
    return jnp.concatenate([wxyz_xyz[..., 4:], q[..., 1:], q[..., :1]], axis=-1)


def matrix_from_tum(row: jax.Array) -> jax.Array:
    """[..., 7] rows `tx ty tz qx qy qz qw` -> [..., 4, 4] (quaternion normalised)."""
    check_trailing("row", row, (7,))
    row = jnp.asarray(row)
    q_xyzw = row[..., 3:7]
    q_xyzw = q_xyzw / jnp.linalg.norm(q_xyzw, axis=-1, keepdims=True)
    wxyz_xyz = jnp.concatenate([q_xyzw[..., 3:], q_xyzw[..., :3], row[..., :3]], axis=-1)
    return matrix_from_se3(jaxlie.SE3(wxyz_xyz))


def invert(T: jax.Array) -> jax.Array:
    """Closed-form inverse of rigid transforms [..., 4, 4]."""
    R = T[..., :3, :3]
    t = T[..., :3, 3:]
    Rt = jnp.swapaxes(R, -1, -2)
    top = jnp.concatenate([Rt, -Rt @ t], axis=-1)
    bottom = jnp.broadcast_to(jnp.array([0.0, 0.0, 0.0, 1.0], T.dtype), T.shape[:-2] + (1, 4))
    return jnp.concatenate([top, bottom], axis=-2)


def relative_pose(T_w_src: jax.Array, T_w_tgt: jax.Array) -> jax.Array:
    """T_src_tgt = T_w_src^-1 @ T_w_tgt: maps target-camera points into the source camera."""
    return invert(T_w_src) @ T_w_tgt


def transform_points(T: jax.Array, points: jax.Array) -> jax.Array:
    """Apply T [..., 4, 4] to points [..., N, 3] -> [..., N, 3]."""
    R = T[..., :3, :3]
    t = T[..., :3, 3]
    return jnp.einsum("...ij,...nj->...ni", R, points) + t[..., None, :]
