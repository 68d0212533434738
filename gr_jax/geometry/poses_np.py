"""Host-side pose helpers in float64 numpy: quaternions <-> 4x4, inversion, interpolation.

The jitted kernels use `gr_jax.geometry.poses` (jaxlie); readers, writers and evaluation work on
the host in float64 and use these. Quaternion order is converted here, at the I/O boundary:
TUM files write `qx qy qz qw`, EuRoC csv `q_w q_x q_y q_z`.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial.transform import Rotation

INVALID_POSE = np.full((4, 4), np.nan)


def pose_from_quat(t: np.ndarray, q: np.ndarray, order: str) -> np.ndarray:
    """Translations [N, 3] + quaternions [N, 4] ('xyzw' TUM or 'wxyz' EuRoC) -> [N, 4, 4]."""
    q = np.asarray(q, np.float64)
    xyzw = q if order == "xyzw" else q[:, [1, 2, 3, 0]]
    T = np.tile(np.eye(4), (len(q), 1, 1))
    T[:, :3, :3] = Rotation.from_quat(xyzw).as_matrix()
    T[:, :3, 3] = t
    return T


def quat_from_pose(T: np.ndarray, order: str) -> tuple[np.ndarray, np.ndarray]:
    """[N, 4, 4] -> (translations [N, 3], quaternions [N, 4] in `order`, w >= 0)."""
    T = np.asarray(T, np.float64)
    xyzw = Rotation.from_matrix(T[:, :3, :3]).as_quat()
    xyzw = np.where(xyzw[:, 3:] < 0, -xyzw, xyzw)
    q = xyzw if order == "xyzw" else xyzw[:, [3, 0, 1, 2]]
    return T[:, :3, 3].copy(), q


def orthonormalize(T: np.ndarray) -> np.ndarray:
    """Poses [..., 4, 4] with each rotation replaced by the nearest rotation matrix (polar
    factor, SVD); translations kept. float32 solvers drift off SO(3) by 1e-5 and more over many
    updates, and an angle from the trace is off by the square root of that near zero."""
    T = np.array(T, np.float64)
    R = T[..., :3, :3]
    ok = np.isfinite(R).all((-1, -2))  # NaN poses (lost frames) stay NaN
    U, _, Vt = np.linalg.svd(np.where(ok[..., None, None], R, np.eye(3)))
    U[..., :, 2] *= np.sign(np.linalg.det(U @ Vt))[..., None]
    T[..., :3, :3] = np.where(ok[..., None, None], U @ Vt, R)
    return T


def rotation_angle(R: np.ndarray) -> np.ndarray:
    """[...] angle (rad) of rotations [..., 3, 3]: atan2 of the skew and the trace parts, well
    conditioned near 0 and pi (arccos of the trace is not: a 1e-4 error in it reads as 0.8 deg)."""
    R = np.asarray(R, np.float64)
    s = 0.5 * np.linalg.norm(np.stack([R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0],
                                        R[..., 1, 0] - R[..., 0, 1]], -1), axis=-1)
    c = 0.5 * (np.trace(R, axis1=-2, axis2=-1) - 1.0)
    return np.arctan2(s, c)


def invert_poses(T: np.ndarray) -> np.ndarray:
    """Closed-form inverse of rigid transforms [..., 4, 4] in float64 numpy."""
    T = np.asarray(T, np.float64)
    Rt = np.swapaxes(T[..., :3, :3], -1, -2)
    out = np.zeros_like(T)
    out[..., :3, :3] = Rt
    out[..., :3, 3] = -np.einsum("...ij,...j->...i", Rt, T[..., :3, 3])
    out[..., 3, 3] = 1.0
    return out


def interpolate_poses(t_query: np.ndarray, t_ref: np.ndarray, T_ref: np.ndarray,
                      max_gap: float) -> np.ndarray:
    """Poses at t_query [N]: linear translation + SLERP between the bracketing samples.

    t_ref [K] strictly increasing, T_ref [K, 4, 4]. NaN where t_query lies outside t_ref or its
    bracketing samples are more than max_gap apart.
    """
    t_query = np.asarray(t_query, np.float64)
    out = np.full((len(t_query), 4, 4), np.nan)
    if len(t_ref) == 0:
        return out
    if len(t_ref) == 1:
        out[t_query == t_ref[0]] = T_ref[0]
        return out
    k = np.clip(np.searchsorted(t_ref, t_query, "right") - 1, 0, len(t_ref) - 2)
    t0, t1 = t_ref[k], t_ref[k + 1]
    ok = (t_query >= t_ref[0]) & (t_query <= t_ref[-1]) & (t1 - t0 <= max_gap)
    if not ok.any():
        return out
    k, t0, t1 = k[ok], t0[ok], t1[ok]
    alpha = (t_query[ok] - t0) / (t1 - t0)
    R0 = Rotation.from_matrix(T_ref[k, :3, :3])
    R1 = Rotation.from_matrix(T_ref[k + 1, :3, :3])
    R = R0 * Rotation.from_rotvec(alpha[:, None] * (R0.inv() * R1).as_rotvec())
    T = np.tile(np.eye(4), (len(k), 1, 1))
    T[:, :3, :3] = R.as_matrix()
    T[:, :3, 3] = (1 - alpha)[:, None] * T_ref[k, :3, 3] + alpha[:, None] * T_ref[k + 1, :3, 3]
    T[alpha == 0.0] = T_ref[k[alpha == 0.0]]
    T[alpha == 1.0] = T_ref[k[alpha == 1.0] + 1]
    out[ok] = T
    return out
