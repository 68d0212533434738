"""The SLAM map: map points as struct-of-arrays, keyframes, observations, covisibility.

Bookkeeping with identity lives here (the driver's side of DESIGN.md); every number the
kernels need comes out as plain arrays: `points_xyz(ids)`, `keyframe_points(kf)`.
"""

from __future__ import annotations

import dataclasses
from collections import Counter
from itertools import chain

import numpy as np

from gr_jax.slam.frontend import Features


@dataclasses.dataclass
class KeyFrame:
    """A keyframe: pose T_wc [4, 4] float64, its features and point_ids [N] (-1: none);
    depth [N] metres at the features (0: none) when the SLAM is given depth (pRGBD);
    prior_depth [N] the depth network's metres at the features (0: none), monocular keyframes
    with a scale prior (SlamConfig.scale_prior_*)."""

    id: int
    frame_index: int
    timestamp: float
    T_wc: np.ndarray
    features: Features
    point_ids: np.ndarray
    depth: np.ndarray | None = None
    prior_depth: np.ndarray | None = None


class Map:
    """Map points (xyz [M, 3], desc [M, 32], octave [M], valid [M], counters) and keyframes.

    Observations: `obs[point] = {keyframe id: feature index}`. Capacity grows by doubling.
    """

    def __init__(self, capacity: int = 4096):
        self.xyz = np.zeros((capacity, 3))
        self.desc = np.zeros((capacity, 32), np.uint8)
        self.octave = np.zeros(capacity, np.int32)  # level of the reference observation
        self.valid = np.zeros(capacity, bool)
        self.n_visible = np.zeros(capacity, np.int64)  # frames it projected into
        self.n_found = np.zeros(capacity, np.int64)  # frames it was matched in as an inlier
        self.first_kf = np.zeros(capacity, np.int64)
        self.obs: list[dict[int, int]] = [{} for _ in range(capacity)]
        self.size = 0
        self.keyframes: dict[int, KeyFrame] = {}
        self._next_kf = 0
        self.recent: list[int] = []  # points on probation (local mapping's culling test)
        # per keyframe with a prior depth: its map units per network metre (scale_prior_*)
        self.prior_ratios: list[float] = []

    def prior_scale(self, latest: int = 0) -> float | None:
        """The median of prior_ratios, of the latest `latest` of them (0: all): map units per
        network metre (None before any)."""
        r = self.prior_ratios[-latest:] if latest > 0 else self.prior_ratios
        return float(np.median(r)) if r else None

    def _grow(self, need: int) -> None:
        cap = len(self.valid)
        if need <= cap:
            return
        new = max(need, 2 * cap)
        for name in ("xyz", "desc", "octave", "valid", "n_visible", "n_found", "first_kf"):
            a = getattr(self, name)
            b = np.zeros((new,) + a.shape[1:], a.dtype)
            b[:cap] = a
            setattr(self, name, b)
        self.obs.extend({} for _ in range(new - cap))

    @property
    def n_points(self) -> int:
        return int(self.valid[: self.size].sum())

    def add_keyframe(self, frame_index: int, timestamp: float, T_wc: np.ndarray,
                     features: Features, point_ids: np.ndarray,
                     depth: np.ndarray | None = None) -> KeyFrame:
        """Insert a keyframe and register its existing point observations."""
        kf = KeyFrame(self._next_kf, frame_index, timestamp, np.asarray(T_wc, np.float64).copy(),
                      features, np.asarray(point_ids, np.int64).copy(),
                      None if depth is None else np.asarray(depth, np.float64).copy())
        self._next_kf += 1
        self.keyframes[kf.id] = kf
        for i in np.flatnonzero(kf.point_ids >= 0):
            pid = int(kf.point_ids[i])
            if self.valid[pid] and kf.id not in self.obs[pid]:
                self.obs[pid][kf.id] = int(i)
            else:
                kf.point_ids[i] = -1
        return kf

    def add_points(self, xyz: np.ndarray, kf: KeyFrame, feat_idx: np.ndarray) -> np.ndarray:
        """New points [n, 3] first seen by kf at feature indices [n]; returns their ids."""
        n = len(xyz)
        ids = np.arange(self.size, self.size + n)
        self._grow(self.size + n)
        self.size += n
        self.xyz[ids] = xyz
        self.desc[ids] = kf.features.desc[feat_idx]
        self.octave[ids] = kf.features.octave[feat_idx]
        self.valid[ids] = True
        self.n_visible[ids] = 1
        self.n_found[ids] = 1
        self.first_kf[ids] = kf.id
        for pid, f in zip(ids, feat_idx, strict=True):
            self.obs[pid] = {kf.id: int(f)}
            kf.point_ids[f] = pid
        return ids

    def add_observation(self, pid: int, kf: KeyFrame, feat: int) -> None:
        if self.valid[pid] and kf.id not in self.obs[pid] and kf.point_ids[feat] < 0:
            self.obs[pid][kf.id] = int(feat)
            kf.point_ids[feat] = pid

    def erase_observation(self, pid: int, kf_id: int) -> None:
        feat = self.obs[pid].pop(kf_id, None)
        if feat is not None:
            self.keyframes[kf_id].point_ids[feat] = -1
        if len(self.obs[pid]) < 2 and self.valid[pid] and len(self.keyframes) > 1:
            self.erase_point(pid)

    def erase_point(self, pid: int) -> None:
        for kf_id, feat in self.obs[pid].items():
            self.keyframes[kf_id].point_ids[feat] = -1
        self.obs[pid] = {}
        self.valid[pid] = False

    def replace_point(self, old: int, new: int) -> None:
        """Merge point `old` into `new` (a duplicate found by fusion): old's observations move
        to new where new has none in that keyframe, old's counters add to new's, old is gone."""
        if old == new or not (self.valid[old] and self.valid[new]):
            return
        into = self.obs[new]
        for kf_id, feat in self.obs[old].items():
            kf = self.keyframes[kf_id]
            if kf_id in into:
                kf.point_ids[feat] = -1
            else:
                into[kf_id] = feat
                kf.point_ids[feat] = new
        self.n_visible[new] += self.n_visible[old]
        self.n_found[new] += self.n_found[old]
        self.obs[old] = {}
        self.valid[old] = False

    def update_descriptor(self, pid: int) -> None:
        """The observation descriptor with the least median distance to the others (ORB-SLAM)."""
        self.update_descriptors([pid])

    def update_descriptors(self, pids) -> None:
        """update_descriptor for many points at once: the observations' descriptors are
        gathered per keyframe, and points with the same number of observations share one
        batched distance computation (the first minimum on ties)."""
        obs = self.obs
        pids = [p for p in np.asarray(pids, np.int64).tolist() if len(obs[p]) >= 2]
        if not pids:
            return
        counts = np.fromiter((len(obs[p]) for p in pids), np.int64, len(pids))
        total = int(counts.sum())
        kf_ids = np.fromiter((k for p in pids for k in obs[p]), np.int64, total)
        feats = np.fromiter((f for p in pids for f in obs[p].values()), np.int64, total)
        desc = np.empty((total, 32), np.uint8)
        order = np.argsort(kf_ids, kind="stable")
        cut = np.flatnonzero(np.diff(kf_ids[order])) + 1
        for sel in np.split(order, cut):  # one gather per keyframe
            desc[sel] = self.keyframes[int(kf_ids[sel[0]])].features.desc[feats[sel]]
        start = np.concatenate([[0], np.cumsum(counts)[:-1]])
        ids = np.asarray(pids)
        for n in np.unique(counts).tolist():
            rows = np.flatnonzero(counts == n)
            d = desc[start[rows, None] + np.arange(n)]  # [P, n, 32]
            bits = np.unpackbits(d, axis=2).astype(np.float32)  # [P, n, 256]
            ones = bits.sum(2)
            D = ones[:, :, None] + ones[:, None, :] - 2.0 * np.einsum("pik,pjk->pij", bits, bits)
            best = np.argmin(np.median(np.rint(D), axis=2), axis=1)
            self.desc[ids[rows]] = d[np.arange(len(rows)), best]

    def covisible(self, kf_id: int, n: int | None = None, min_shared: int = 1) -> list[int]:
        """Keyframes sharing >= min_shared points with kf_id, most shared first (at most n)."""
        counts = self.shared_counts(self.keyframes[kf_id].point_ids)
        counts.pop(kf_id, None)
        order = sorted((k for k, c in counts.items() if c >= min_shared),
                       key=lambda k: (-counts[k], -k))
        return order if n is None else order[:n]

    def shared_counts(self, point_ids: np.ndarray) -> dict[int, int]:
        """{keyframe id: how many of point_ids it observes}."""
        pids = point_ids[point_ids >= 0]
        obs = self.obs
        return dict(Counter(chain.from_iterable(obs[p] for p in pids[self.valid[pids]])))

    def keyframe_points(self, kf: KeyFrame) -> tuple[np.ndarray, np.ndarray]:
        """(feature indices [n], point ids [n]) of kf's valid observations."""
        f = np.flatnonzero(kf.point_ids >= 0)
        f = f[self.valid[kf.point_ids[f]]]
        return f, kf.point_ids[f]

    def all_points(self) -> tuple[np.ndarray, np.ndarray]:
        """(ids [M], xyz [M, 3]) of every valid point."""
        ids = np.flatnonzero(self.valid[: self.size])
        return ids, self.xyz[ids]
