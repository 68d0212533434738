"""Tracking: the current frame, pose optimisation (motion-only BA), the three ways of finding
matches (flow association, constant-velocity projection, local-map projection).

Each search ties features of the current frame to map points (`frame.point_ids`); the pose is
refined by `gr_jax.ba.motion_only` with ORB-SLAM's outlier rounds.
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.ba import BAConfig, bucket_size, motion_chi2, motion_only, translation_information
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.frontend import Features, flow_associate
from gr_jax.slam.map import Map
from gr_jax.slam.matching import match_brute_force, search_window


@dataclasses.dataclass
class Frame:
    """The frame being tracked: features, point_ids [N] (-1: none), pose T_wc [4, 4] float64."""

    index: int
    timestamp: float
    features: Features
    point_ids: np.ndarray
    T_wc: np.ndarray
    n_detected: int = -1  # features[:n_detected] are ORB detections, the rest carried by flow

    def __post_init__(self) -> None:
        if self.n_detected < 0:
            self.n_detected = len(self.features)

    def tied(self) -> np.ndarray:
        """Indices of features tied to a map point."""
        return np.flatnonzero(self.point_ids >= 0)

    def sync(self) -> None:
        """Grow point_ids after features were appended (carried flow features)."""
        extra = len(self.features) - len(self.point_ids)
        if extra > 0:
            self.point_ids = np.concatenate([self.point_ids, np.full(extra, -1, np.int64)])


def project(T_wc: np.ndarray, X: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points X [M, 3] into the camera T_wc -> (uv [M, 2], z [M])."""
    p = (X - T_wc[:3, 3]) @ T_wc[:3, :3]
    z = p[:, 2]
    zs = np.where(np.abs(z) > 1e-9, z, 1e-9)
    uv = np.stack([K[0, 0] * p[:, 0] / zs + K[0, 2], K[1, 1] * p[:, 1] / zs + K[1, 2]], -1)
    return uv, z


def in_image(uv: np.ndarray, z: np.ndarray, width: int, height: int) -> np.ndarray:
    return (z > 1e-3) & (uv[:, 0] >= 0) & (uv[:, 0] <= width - 1) & (uv[:, 1] >= 0) \
        & (uv[:, 1] <= height - 1)


@functools.partial(jax.jit, static_argnames=("rounds", "chi2", "config"))
def pose_rounds(T_wc: jax.Array, X: jax.Array, uv: jax.Array, K: jax.Array, weight: jax.Array,
                mask: jax.Array, rounds: int, chi2: float, config: BAConfig,
                prior_center: jax.Array | None = None, prior_info: jax.Array | float = 0.0
                ) -> tuple[jax.Array, jax.Array]:
    """ORB-SLAM's pose optimisation: `rounds` x (motion-only BA on the inliers, then mark
    chi2 > threshold or behind-camera observations outliers). T_wc [4, 4]; X [O, 3]; uv [O, 2];
    weight [O] information; mask [O] -> (T_wc, inlier [O]). prior_info: a scalar or [3, 3]
    (see `motion_only`)."""

    def one(_, carry):
        T, inlier = carry
        T_new, _ = motion_only(T, X, uv, K, weight, inlier, prior_center=prior_center,
                               prior_info=prior_info, config=config)
        T_new = jnp.where(jnp.all(jnp.isfinite(T_new)), T_new, T)
        e = motion_chi2(T_new, X, uv, K, weight)
        z = (X - T_new[:3, 3]) @ T_new[:3, 2]
        return T_new, mask & (e <= chi2) & (z > config.min_depth)

    return jax.lax.fori_loop(0, rounds, one, (T_wc, mask))


class PoseOptimizer:
    """Motion-only BA in ORB-SLAM's four rounds: optimise, mark chi2 outliers, repeat.

    Observations are padded to one capacity bucket, so the kernel compiles once.
    """

    def __init__(self, K: np.ndarray, cfg: SlamConfig, capacity: int):
        self.K = jnp.asarray(K, jnp.float32)
        self.cfg = cfg
        self.capacity = bucket_size(capacity, 64)
        self.ba = BAConfig(max_iterations=10)

    def _inputs(self, T_wc: np.ndarray, X: np.ndarray, octave: np.ndarray):
        """Padded float32 device inputs relative to the camera centre (float32 keeps its
        digits far from the origin): (origin [3], T0, X - origin, weight, mask, pad)."""
        O = len(X)
        self.capacity = max(self.capacity, bucket_size(O, 64))
        n = self.capacity
        pad = lambda a: np.concatenate([a, np.zeros((n - O,) + a.shape[1:], a.dtype)])
        origin = T_wc[:3, 3].copy()
        T0 = T_wc.copy()
        T0[:3, 3] -= origin
        w = (self.cfg.scale_factor ** (-2.0 * octave)).astype(np.float32)
        return (origin, jnp.asarray(T0, jnp.float32),
                jnp.asarray(pad((X - origin).astype(np.float32))), jnp.asarray(pad(w)),
                jnp.asarray(pad(np.ones(O, bool))), pad)

    def __call__(self, T_wc: np.ndarray, X: np.ndarray, uv: np.ndarray, octave: np.ndarray,
                 rounds: int = 4, prior: tuple[np.ndarray, float] | None = None
                 ) -> tuple[np.ndarray, np.ndarray]:
        """(T_wc [4, 4] float64, inlier [O] bool) from world points X [O, 3] seen at uv.

        prior: (camera centre [3] world, information per squared world unit: a scalar or
        [3, 3] in world axes), a Gaussian prior on the centre (the motion model's
        prediction)."""
        O = len(uv)
        if O < 3:
            return T_wc, np.zeros(O, bool)
        origin, T0, Xd, w, mask, pad = self._inputs(T_wc, X, octave)
        c, info = (np.zeros(3), 0.0) if prior is None else (prior[0] - origin, prior[1])
        info = info * np.eye(3) if np.ndim(info) == 0 else info  # one compiled form
        T, inlier = pose_rounds(T0, Xd, jnp.asarray(pad(uv.astype(np.float32))), self.K, w,
                                mask, rounds, self.cfg.chi2_threshold, self.ba,
                                jnp.asarray(c, jnp.float32), jnp.asarray(info, jnp.float32))
        out = np.asarray(T, np.float64)
        if not np.all(np.isfinite(out)):
            return T_wc, np.zeros(O, bool)
        out[:3, 3] += origin
        return out, np.asarray(inlier)[:O]

    def translation_information(self, T_wc: np.ndarray, X: np.ndarray, octave: np.ndarray
                                ) -> np.ndarray:
        """[3, 3] float64 information of the centre of T_wc from world points X [O, 3] at
        their levels (rotation marginalised; `gr_jax.ba.translation_information`)."""
        _, T0, Xd, w, mask, _ = self._inputs(T_wc, X, octave)
        uv = jnp.zeros(Xd.shape[:1] + (2,), jnp.float32)  # the Hessian does not depend on it
        return np.asarray(translation_information(T0, Xd, uv, self.K, w, mask), np.float64)


def optimize_frame(frame: Frame, mp: Map, opt: PoseOptimizer, pose_only: np.ndarray | None = None,
                   prior: tuple | None = None) -> int:
    """Refine frame.T_wc from its tied points (or the subset `pose_only` of feature indices),
    drop outlier ties, and return the inlier count. prior: see `PoseOptimizer`."""
    f = frame.tied() if pose_only is None else pose_only
    if f.size == 0:
        return 0
    pid = frame.point_ids[f]
    T, inl = opt(frame.T_wc, mp.xyz[pid], frame.features.uv[f], frame.features.octave[f],
                 prior=prior)
    if inl.sum() < 6:
        return int(inl.sum())
    frame.T_wc = T
    if pose_only is None:
        frame.point_ids[f[~inl]] = -1
    return int(inl.sum())


def track_flow(prev: Frame, cur: Frame, flow: np.ndarray, reliable: np.ndarray,
               cfg: SlamConfig, images: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """Tie cur to prev's map points through flow; returns the N_f feature indices of cur that
    feed the initial pose (detected matches with the smallest descriptor distance first)."""
    f = prev.tied()
    assoc = flow_associate(prev.features.uv[f], prev.features.desc[f], prev.features.octave[f],
                           flow, reliable, cur.features, cfg, images=images)
    cur.sync()
    ok = assoc.valid & (assoc.cur >= 0)
    cur.point_ids[assoc.cur[ok]] = prev.point_ids[f[ok]]
    n_f = max(int(np.ceil(cfg.flow_pose_fraction * cfg.n_features)), 12)
    key = np.where(assoc.carried, 1000, assoc.distance)[ok]
    return assoc.cur[ok][np.argsort(key, kind="stable")[:n_f]]


def track_motion_model(prev: Frame, cur: Frame, mp: Map, K: np.ndarray, cfg: SlamConfig,
                       width: int, height: int) -> int:
    """Project prev's points with cur.T_wc (the constant-velocity prediction) and match by
    descriptor in a window; the window doubles once when too few are found (ORB-SLAM)."""
    f = prev.tied()
    pid = prev.point_ids[f]
    ok = mp.valid[pid]
    f, pid = f[ok], pid[ok]
    uv, z = project(cur.T_wc, mp.xyz[pid], K)
    vis = in_image(uv, z, width, height)
    f, pid, uv = f[vis], pid[vis], uv[vis]
    n = 0
    for widen in (1.0, 2.0):
        radius = widen * cfg.motion_radius * cfg.scale_factor ** prev.features.octave[f]
        m = search_window(uv, mp.desc[pid], radius, cur.features.uv, cur.features.desc,
                          cfg.match_threshold, cfg.match_ratio, taken=cur.point_ids >= 0)
        hit = m >= 0
        cur.point_ids[m[hit]] = pid[hit]
        n += int(hit.sum())
        if n >= 20:
            break
    return n


def track_reference(ref_features: Features, ref_point_ids: np.ndarray, cur: Frame, mp: Map,
                    cfg: SlamConfig) -> int:
    """Brute-force descriptor matching against a reference keyframe's tied features."""
    f = np.flatnonzero(ref_point_ids >= 0)
    f = f[mp.valid[ref_point_ids[f]]]
    m = match_brute_force(ref_features.desc[f], cur.features.desc, cfg.match_threshold, 0.75)
    hit = (m >= 0)
    hit[hit] &= cur.point_ids[m[hit]] < 0
    cur.point_ids[m[hit]] = ref_point_ids[f[hit]]
    return int(hit.sum())


def local_keyframes(mp: Map, frame: Frame, n: int) -> list[int]:
    """Keyframes sharing the most points with the frame, topped up with their covisibles."""
    counts = mp.shared_counts(frame.point_ids)
    best = sorted(counts, key=lambda k: (-counts[k], -k))[:n]
    for k in list(best):
        if len(best) >= n:
            break
        best += [c for c in mp.covisible(k, n) if c not in best][: n - len(best)]
    return best


def search_local_points(frame: Frame, mp: Map, kf_ids: list[int], K: np.ndarray,
                        cfg: SlamConfig, width: int, height: int) -> int:
    """Project the local map's points not yet tied to the frame and match them in a window."""
    if not kf_ids:
        return 0
    pid = np.unique(np.concatenate([mp.keyframe_points(mp.keyframes[k])[1] for k in kf_ids]))
    pid = np.setdiff1d(pid, frame.point_ids[frame.point_ids >= 0])
    if pid.size == 0:
        return 0
    uv, z = project(frame.T_wc, mp.xyz[pid], K)
    vis = in_image(uv, z, width, height)
    pid, uv = pid[vis], uv[vis]
    mp.n_visible[pid] += 1
    radius = cfg.local_radius * cfg.scale_factor ** mp.octave[pid]
    m = search_window(uv, mp.desc[pid], radius, frame.features.uv, frame.features.desc,
                      cfg.match_threshold, cfg.match_ratio, taken=frame.point_ids >= 0)
    hit = m >= 0
    frame.point_ids[m[hit]] = pid[hit]
    return int(hit.sum())
