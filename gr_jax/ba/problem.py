"""The bundle-adjustment problem pytree, its host-side construction and size-bucket padding.

A `BAProblem` holds camera poses `T_wc` (camera -> world, 4x4), world points, observations
(camera index, point index, pixel, information weight, mask), fixed-camera / fixed-point masks
(gauge and local-window semantics belong to the caller), an optional per-observation depth prior
(pRGBD's virtual right point, ORB-SLAM style `u_r = u - bf / d`) and the observation pairs that
share a point, enumerated once on the host for the Schur complement (none where the problem
takes the dense Schur path: `schur`, chosen by `make_problem`). Arrays are padded to size
buckets so `solve` compiles once per bucket; padded entries are masked and fixed.
"""

from __future__ import annotations

import dataclasses

import jax
import jax.numpy as jnp
import jaxlie
import numpy as np

from gr_jax._checks import check_same, check_trailing
from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.poses import matrix_from_se3


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class BAProblem:
    """Padded BA problem; C cameras, P points, O observations, Q observation pairs."""

    T_wc: jax.Array  # [C, 4, 4] camera -> world
    points: jax.Array  # [P, 3] world
    K: jax.Array  # [3, 3] shared or [C, 3, 3] per camera
    cam_idx: jax.Array  # [O] int32
    pt_idx: jax.Array  # [O] int32
    uv: jax.Array  # [O, 2] observed pixels
    weight: jax.Array  # [O] information (1 / sigma^2) of each observation
    obs_mask: jax.Array  # [O] bool, False for padding / removed observations
    fixed_cam: jax.Array  # [C] bool
    fixed_point: jax.Array  # [P] bool
    pair_a: jax.Array  # [Q] int32 observation; a != b, cam_idx[pair_a] <= cam_idx[pair_b]
    pair_b: jax.Array  # [Q] int32 observation of the same point
    pair_mask: jax.Array  # [Q] bool
    depth: jax.Array | None = None  # [O] measured z-depth (virtual right point)
    depth_mask: jax.Array | None = None  # [O] bool
    bf: jax.Array | None = None  # [] focal length x baseline of the virtual stereo rig
    # how `solve` forms the reduced camera system (static: part of the jit key): "pairs"
    # (from pair_a / pair_b) or "dense" (schur.solve_schur_dense; the pair arrays are empty)
    schur: str = dataclasses.field(default="pairs", metadata=dict(static=True))

    @property
    def has_depth(self) -> bool:
        return self.depth is not None

    def replace(self, **kw) -> BAProblem:
        return dataclasses.replace(self, **kw)


def bucket_size(n: int, minimum: int = 8) -> int:
    """Smallest size >= n in the bucket ladder minimum * {1, 1.5, 2, 3, 4, 6, ...}."""
    n = max(int(n), 1)
    size = minimum
    while size < n:
        size = size * 3 // 2 if (size & (size - 1)) == 0 else size // 3 * 4
    return size


def observation_pairs(cam_idx: np.ndarray, pt_idx: np.ndarray, obs_mask: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Ordered pairs (a, b), a != b, of valid observations of one point with cam[a] <= cam[b].

    Sorted by (cam[a], cam[b]) so the Schur scatter-add writes each camera block contiguously;
    the a == b terms are accumulated per observation instead.
    """
    valid = np.flatnonzero(obs_mask)
    if valid.size == 0:
        return np.zeros(0, np.int32), np.zeros(0, np.int32)
    order = valid[np.argsort(pt_idx[valid], kind="stable")]
    pts = pt_idx[order]
    counts = np.bincount(pts)
    starts = np.cumsum(counts) - counts
    n = counts[pts]
    a_pos = np.repeat(np.arange(order.size), n)
    first = np.repeat(np.cumsum(n) - n, n)
    b_pos = starts[pts][a_pos] + (np.arange(a_pos.size) - first)
    a, b = order[a_pos], order[b_pos]
    keep = (cam_idx[a] <= cam_idx[b]) & (a != b)
    a, b = a[keep], b[keep]
    key = cam_idx[a].astype(np.int64) * (int(cam_idx.max()) + 1) + cam_idx[b]
    srt = np.argsort(key, kind="stable")
    return a[srt].astype(np.int32), b[srt].astype(np.int32)


SCHURS = ("auto", "pairs", "dense")
# the cells (cameras x points) up to which "auto" may take the dense Schur path: its two
# [6C, 3P] matrices are 144 bytes a cell in float32 and the per-cell sums and their
# transposed copies as much again or more (about 0.6-0.9 GB at this bound, not measured)
DENSE_MAX_CELLS = 2 ** 21


def dense_schur_cheaper(cameras: int, points: int, pairs: int) -> bool:
    """Whether the dense Schur path is expected to be faster than the pair path at these
    (padded) sizes. Relative costs measured on a 2-core x86-64 CPU (XLA CPU, float32): the
    pair path about 137 ns a pair, the dense path about 80 ns a (camera, point) cell plus its
    matrix product, 1 ns per cell and camera. A few cameras whose points are seen by many of
    them (a local BA window: 24 cameras, 4096 points, 200k pairs) go dense; many cameras, or
    points seen twice, keep the pairs. Speed only: both paths solve the same system."""
    cells = cameras * points
    return cells <= DENSE_MAX_CELLS and cells * (80 + cameras) < 137 * pairs


def pair_count(pt_idx: np.ndarray, obs_mask: np.ndarray) -> int:
    """Unordered pairs of valid observations of one point: observation_pairs' count where no
    camera sees a point twice (two such observations give two ordered pairs there)."""
    n = np.bincount(pt_idx[obs_mask]).astype(np.int64)
    return int(np.sum(n * (n - 1) // 2))


def _pad(x: np.ndarray, n: int, fill) -> np.ndarray:
    extra = n - x.shape[0]
    if extra <= 0:
        return x
    tail = np.broadcast_to(np.asarray(fill, x.dtype), (extra,) + x.shape[1:])
    return np.concatenate([x, tail], 0)


def _poses(T) -> np.ndarray:
    if isinstance(T, jaxlie.SE3):
        T = matrix_from_se3(T)
    check_trailing("T_wc", T, (4, 4))
    return np.asarray(T)


def _check_index(name: str, idx: np.ndarray, size: int) -> None:
    if idx.size and (idx.min() < 0 or idx.max() >= size):
        raise ValueError(f"{name}: indices must lie in [0, {size}), got [{idx.min()}, {idx.max()}]")


def _check_finite(name: str, x: np.ndarray) -> None:
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{name}: contains non-finite values")


def make_problem(T_wc, points, cam_idx, pt_idx, uv, K, *, weight=None, obs_mask=None,
                 fixed_cam=None, fixed_point=None, depth=None, bf=None, pad: bool = True,
                 min_sizes: dict[str, int] | None = None, dtype=None, schur: str = "pairs"
                 ) -> BAProblem:
    """Validate, enumerate observation pairs (the pair Schur path) and pad to size buckets.

    T_wc: [C, 4, 4] or a batched jaxlie.SE3; points: [P, 3]; cam_idx, pt_idx: [O]; uv: [O, 2];
    K: Intrinsics, [3, 3] or [C, 3, 3]; weight: [O] information (default 1); obs_mask: [O];
    fixed_cam: [C]; fixed_point: [P]; depth: [O] z-depth prior (<= 0 or non-finite = none)
    with bf (focal x baseline, pixels x metres) for the virtual right point term. With pad,
    each size grows to the bucket of max(size, min_sizes[key]) for the keys of
    `problem_sizes` (a caller with a fixed capacity gets a single compile). dtype defaults to
    the dtype of `points` (float64 only with jax_enable_x64). schur: "pairs" (enumerated
    here), "dense" (no pairs: `schur.solve_schur_dense`; its memory grows with cameras x
    points, unbounded when asked for explicitly) or "auto" (`dense_schur_cheaper` at the
    padded sizes, the pairs' bucket counted from min_sizes too; pairs without pad).
    """
    if schur not in SCHURS:
        raise ValueError(f"schur: expected one of {SCHURS}, got {schur!r}")
    T = _poses(T_wc)
    X = np.asarray(points)
    check_trailing("points", X, (3,))
    if T.ndim != 3 or X.ndim != 2:
        raise ValueError(f"T_wc {T.shape} and points {X.shape} must be [C, 4, 4] and [P, 3]")
    C, P = T.shape[0], X.shape[0]
    if C == 0:
        raise ValueError("T_wc: at least one camera is required")
    ci = np.asarray(cam_idx)
    pi = np.asarray(pt_idx)
    z = np.asarray(uv)
    check_trailing("uv", z, (2,))
    O = z.shape[0]
    check_same(("cam_idx", "uv"), ci.shape, (O,))
    check_same(("pt_idx", "uv"), pi.shape, (O,))
    if not (np.issubdtype(ci.dtype, np.integer) and np.issubdtype(pi.dtype, np.integer)):
        raise ValueError("cam_idx, pt_idx: expected integer arrays")
    _check_index("cam_idx", ci, C)
    _check_index("pt_idx", pi, P)
    Km = np.asarray(K.K if isinstance(K, Intrinsics) else K)
    if Km.shape not in ((3, 3), (C, 3, 3)):
        raise ValueError(f"K: expected [3, 3] or [{C}, 3, 3], got {Km.shape}")
    w = np.ones(O) if weight is None else np.asarray(weight)
    m = np.ones(O, bool) if obs_mask is None else np.asarray(obs_mask, bool)
    fc = np.zeros(C, bool) if fixed_cam is None else np.asarray(fixed_cam, bool)
    fp = np.zeros(P, bool) if fixed_point is None else np.asarray(fixed_point, bool)
    for name, arr, shape in (("weight", w, (O,)), ("obs_mask", m, (O,)),
                             ("fixed_cam", fc, (C,)), ("fixed_point", fp, (P,))):
        check_same((name, "expected"), arr.shape, shape)
    for name, arr in (("T_wc", T), ("points", X), ("uv", z), ("K", Km), ("weight", w)):
        _check_finite(name, arr)
    if np.any(w < 0):
        raise ValueError("weight: information weights must be >= 0")
    if depth is not None:
        d = np.asarray(depth, np.float64)
        check_same(("depth", "uv"), d.shape, (O,))
        if bf is None or not np.isfinite(bf) or float(bf) <= 0:
            raise ValueError("bf: a positive focal x baseline is required with depth")
        dm = np.isfinite(d) & (d > 0)
        d = np.where(dm, d, 0.0)

    dt = jax.dtypes.canonicalize_dtype(X.dtype) if dtype is None else jnp.dtype(dtype)
    m = m & (w > 0)
    least = min_sizes or {}
    Cb, Pb, Ob = (bucket_size(max(n, least.get(k, 0))) if pad else n for n, k in
                  ((C, "cameras"), (P, "points"), (O, "observations")))
    if schur == "auto":
        q = bucket_size(max(pair_count(pi, m), least.get("pairs", 0))) if pad else 0
        schur = "dense" if pad and dense_schur_cheaper(Cb, Pb, q) else "pairs"
    if schur == "dense":
        qa = qb = np.zeros(0, np.int32)
    else:
        qa, qb = observation_pairs(ci, pi, m)
    Q = qa.size
    if pad:
        Qb = 0 if schur == "dense" else bucket_size(max(Q, least.get("pairs", 0)))
        T = _pad(T, Cb, np.eye(4))
        if Km.ndim == 3:
            Km = _pad(Km, Cb, Km[0])
        X = _pad(X, Pb, 0.0)
        ci, pi, z, w = _pad(ci, Ob, 0), _pad(pi, Ob, 0), _pad(z, Ob, 0.0), _pad(w, Ob, 0.0)
        m = _pad(m, Ob, False)
        fc, fp = _pad(fc, Cb, True), _pad(fp, Pb, True)
        qm = _pad(np.ones(Q, bool), Qb, False)
        qa, qb = _pad(qa, Qb, 0), _pad(qb, Qb, 0)
        if depth is not None:
            d, dm = _pad(d, Ob, 0.0), _pad(dm, Ob, False)
    else:
        qm = np.ones(Q, bool)
    f = lambda a: jnp.asarray(a, dt)
    i = lambda a: jnp.asarray(a, jnp.int32)
    b = lambda a: jnp.asarray(a, bool)
    extra = {}
    if depth is not None:
        extra = dict(depth=f(d), depth_mask=b(dm), bf=f(bf))
    return BAProblem(f(T), f(X), f(Km), i(ci), i(pi), f(z), f(w), b(m), b(fc), b(fp),
                     i(qa), i(qb), b(qm), **extra, schur=schur)


def problem_sizes(problem: BAProblem) -> dict[str, int]:
    """Padded sizes {cameras, points, observations, pairs} (the jit bucket, with `schur`;
    pairs 0 on the dense path)."""
    return dict(cameras=problem.T_wc.shape[0], points=problem.points.shape[0],
                observations=problem.uv.shape[0], pairs=problem.pair_a.shape[0])

