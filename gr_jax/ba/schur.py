"""Block-sparse normal equations and their damped solve by the Schur complement on points.

H = [[U, W], [W^T, V]] with U block-diagonal per camera [C, 6, 6], V per point [P, 3, 3] and
one W block [6, 3] per observation. Eliminating points gives the reduced camera system
S = U - W V^-1 W^T, assembled as U minus, for every ordered pair (a, b) of observations of the
same point, Y_a W_b^T with Y_a = W_a V^-1: the a == b terms per observation, the others from
pairs enumerated on the host (sorted by camera pair, upper block triangle only); or
(`solve_schur_dense`, for a few cameras whose points are seen by many of them) with W and Y
scattered into dense [6C, 3P] matrices and S = U - Y W^T as one matrix product. S is
Jacobi-scaled and solved by dense Cholesky; points follow by back-substitution. Inactive
blocks (fixed, or no observation) get an identity and a zero step.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp

from gr_jax.ba.config import BAConfig


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BlockSystem:
    """IRLS normal equations J^T W J, gradient J^T W r, in blocks."""

    U: jax.Array  # [C, 6, 6]
    V: jax.Array  # [P, 3, 3]
    W: jax.Array  # [O, 6, 3]
    g_cam: jax.Array  # [C, 6]
    g_pt: jax.Array  # [P, 3]
    cam_active: jax.Array  # [C] bool
    pt_active: jax.Array  # [P] bool


def build_system(cam_idx, pt_idx, num_cams: int, num_points: int, r, J_cam, J_pt, w
                 ) -> BlockSystem:
    """Accumulate blocks from residuals r [O, R], J_cam [O, R, 6], J_pt [O, R, 3], weights w
    [O, R]; Jacobians of fixed blocks must already be zero."""
    J = jnp.concatenate([J_cam, J_pt], -1)  # [O, R, 9]
    wJ = J * w[..., None]
    H = sum(wJ[:, k, :, None] * J[:, k, None, :] for k in range(J.shape[1]))  # [O, 9, 9]
    g = sum(wJ[:, k] * r[:, k, None] for k in range(J.shape[1]))  # [O, 9]
    O = r.shape[0]
    per_cam = jnp.concatenate([H[:, :6, :6].reshape(O, 36), g[:, :6]], -1)
    per_pt = jnp.concatenate([H[:, 6:, 6:].reshape(O, 9), g[:, 6:]], -1)
    cam = jax.ops.segment_sum(per_cam, cam_idx, num_cams)
    pt = jax.ops.segment_sum(per_pt, pt_idx, num_points)
    U, V = cam[:, :36].reshape(-1, 6, 6), pt[:, :9].reshape(-1, 3, 3)
    cam_active = jnp.trace(U, axis1=-2, axis2=-1) > 0
    pt_active = jnp.trace(V, axis1=-2, axis2=-1) > 0
    return BlockSystem(U, V, H[:, :6, 6:], cam[:, 36:], pt[:, 9:], cam_active, pt_active)


def grad_max(system: BlockSystem) -> jax.Array:
    """max |gradient| over all parameters."""
    return jnp.maximum(jnp.max(jnp.abs(system.g_cam), initial=0.0),
                       jnp.max(jnp.abs(system.g_pt), initial=0.0))


def damp(H: jax.Array, lam, active: jax.Array, config: BAConfig) -> tuple[jax.Array, jax.Array]:
    """Blocks H [N, k, k] -> (H + lam D, D [N, k]); D = clamped diag(H); identity if inactive."""
    k = H.shape[-1]
    D = jnp.clip(jnp.diagonal(H, axis1=-2, axis2=-1), config.min_diagonal, config.max_diagonal)
    eye = jnp.eye(k, dtype=H.dtype)
    Hd = jnp.where(active[:, None, None], H + lam * D[..., None] * eye, eye)
    return Hd, jnp.where(active[:, None], D, 0.0)


def inv3_sym(A: jax.Array) -> jax.Array:
    """Closed-form inverse of symmetric [..., 3, 3] matrices (adjugate / determinant)."""
    a, b, c = A[..., 0, 0], A[..., 0, 1], A[..., 0, 2]
    d, e, f = A[..., 1, 1], A[..., 1, 2], A[..., 2, 2]
    c00, c01, c02 = d * f - e * e, c * e - b * f, b * e - c * d
    c11, c12, c22 = a * f - c * c, b * c - a * e, a * d - b * b
    det = a * c00 + b * c01 + c * c02
    inv_det = 1.0 / jnp.where(det != 0, det, 1.0)
    rows = [jnp.stack([c00, c01, c02], -1), jnp.stack([c01, c11, c12], -1),
            jnp.stack([c02, c12, c22], -1)]
    return jnp.stack(rows, -2) * inv_det[..., None, None]


def _outer_sum(A: jax.Array, B: jax.Array) -> jax.Array:
    """A [N, 6, 3], B [N, 6, 3] -> A B^T [N, 6, 6], unrolled (XLA CPU runs tiny batched dots
    slower than fused elementwise code)."""
    return sum(A[:, :, None, k] * B[:, None, :, k] for k in range(A.shape[-1]))


def _predicted(g, step, D, lam) -> jax.Array:
    """Model decrease 0.5 (-g.step + lam step^T D step) for (H + lam D) step = -g."""
    return 0.5 * (-jnp.sum(g * step) + lam * jnp.sum(D * step * step))


def solve_points_only(system: BlockSystem, lam, config: BAConfig
                      ) -> tuple[jax.Array, jax.Array]:
    """Damped step for points with cameras held: (d_pt [P, 3], predicted decrease)."""
    Vd, Dp = damp(system.V, lam, system.pt_active, config)
    g = jnp.where(system.pt_active[:, None], system.g_pt, 0.0)
    d_pt = -jnp.einsum("pij,pj->pi", inv3_sym(Vd), g)
    return d_pt, _predicted(g, d_pt, Dp, lam)


def _damped(system: BlockSystem, lam, config: BAConfig):
    Ud, Dc = damp(system.U, lam, system.cam_active, config)
    Vd, Dp = damp(system.V, lam, system.pt_active, config)
    g_cam = jnp.where(system.cam_active[:, None], system.g_cam, 0.0)
    g_pt = jnp.where(system.pt_active[:, None], system.g_pt, 0.0)
    return Ud, Dc, Dp, g_cam, g_pt, inv3_sym(Vd)


def _solve_reduced(S: jax.Array, rhs: jax.Array) -> jax.Array:
    """Jacobi-scaled dense Cholesky solve of the reduced camera system S x = rhs."""
    diag = jnp.diagonal(S)
    scale = 1.0 / jnp.sqrt(jnp.where(diag > 0, diag, 1.0))
    L = jnp.linalg.cholesky(S * scale[:, None] * scale[None, :])
    return scale * jax.scipy.linalg.cho_solve((L, True), rhs * scale)


def _point_step(system, V_inv, g_cam, g_pt, d_cam, back, Dc, Dp, lam):
    d_pt = -jnp.einsum("pij,pj->pi", V_inv, g_pt + back)
    d_pt = jnp.where(system.pt_active[:, None], d_pt, 0.0)
    d_cam = jnp.where(system.cam_active[:, None], d_cam, 0.0)
    pred = _predicted(g_cam, d_cam, Dc, lam) + _predicted(g_pt, d_pt, Dp, lam)
    return (d_cam, d_pt), pred


def solve_schur(system: BlockSystem, lam, cam_idx, pt_idx, pair_a, pair_b, pair_mask,
                config: BAConfig) -> tuple[tuple[jax.Array, jax.Array], jax.Array]:
    """Damped full step ((d_cam [C, 6], d_pt [P, 3]), predicted decrease) via Schur."""
    C = system.U.shape[0]
    Ud, Dc, Dp, g_cam, g_pt, V_inv = _damped(system, lam, config)
    Y = jnp.einsum("oij,ojk->oik", system.W, V_inv[pt_idx])  # [O, 6, 3]
    ca, cb = cam_idx[pair_a], cam_idx[pair_b]
    blocks = _outer_sum(Y[pair_a], system.W[pair_b])
    blocks = blocks * pair_mask[:, None, None].astype(blocks.dtype)
    upper = jax.ops.segment_sum(blocks, ca * C + cb, C * C, indices_are_sorted=True)
    upper = upper.reshape(C, C, 6, 6)
    off = (1 - jnp.eye(C, dtype=upper.dtype))[:, :, None, None]
    self_terms = jax.ops.segment_sum(_outer_sum(Y, system.W), cam_idx, C)
    S_ii = Ud - self_terms - jnp.diagonal(upper, axis1=0, axis2=1).transpose(2, 0, 1)
    S = -(upper * off + jnp.swapaxes(jnp.swapaxes(upper, 0, 1), 2, 3) * off)
    S = S.at[jnp.arange(C), jnp.arange(C)].set(S_ii)
    S = jnp.swapaxes(S, 1, 2).reshape(6 * C, 6 * C)
    rhs = -g_cam + jax.ops.segment_sum(jnp.einsum("oij,oj->oi", Y, g_pt[pt_idx]), cam_idx, C)
    d_cam = _solve_reduced(S, rhs.reshape(-1)).reshape(C, 6)
    back = jax.ops.segment_sum(jnp.einsum("oij,oi->oj", system.W, d_cam[cam_idx]), pt_idx,
                               V_inv.shape[0])
    return _point_step(system, V_inv, g_cam, g_pt, d_cam, back, Dc, Dp, lam)


def solve_schur_dense(system: BlockSystem, lam, cam_idx, pt_idx, config: BAConfig
                      ) -> tuple[tuple[jax.Array, jax.Array], jax.Array]:
    """`solve_schur` without observation pairs: W and Y = W V^-1 are summed per (camera,
    point) into dense [6C, 3P] matrices (several observations of a point in one camera add,
    as their Hessian blocks do), S = U - Y W^T is one matrix product, and the right-hand side
    and back-substitution are matrix-vector products. Memory and work grow with C x P (times
    C for the product) instead of the pair count."""
    C, P, O = system.U.shape[0], system.V.shape[0], system.W.shape[0]
    Ud, Dc, Dp, g_cam, g_pt, V_inv = _damped(system, lam, config)
    Y = sum(system.W[:, :, j, None] * V_inv[pt_idx][:, None, j, :] for j in range(3))
    both = jnp.concatenate([system.W, Y], 2).transpose(0, 2, 1)  # [O, 3 + 3, 6]
    dense = jax.ops.segment_sum(both.reshape(O, 36), cam_idx * P + pt_idx, C * P)
    dense = dense.reshape(C, P, 6, 6).transpose(0, 3, 1, 2)  # [C, 6, P, 3 + 3]
    Wm = dense[..., :3].reshape(6 * C, 3 * P)
    Ym = dense[..., 3:].reshape(6 * C, 3 * P)
    eye = jnp.eye(C, dtype=Ud.dtype)
    # full precision: S = U - Y W^T cancels heavily (TF32, a GPU's default, would not do)
    dot = lambda a, b: jnp.matmul(a, b, precision=jax.lax.Precision.HIGHEST)  # noqa: E731
    S = (eye[:, None, :, None] * Ud[:, :, None, :]).reshape(6 * C, 6 * C) - dot(Ym, Wm.T)
    rhs = -g_cam.reshape(-1) + dot(Ym, g_pt.reshape(-1))
    d_cam = _solve_reduced(S, rhs).reshape(C, 6)
    back = dot(d_cam.reshape(-1), Wm).reshape(P, 3)
    return _point_step(system, V_inv, g_cam, g_pt, d_cam, back, Dc, Dp, lam)
