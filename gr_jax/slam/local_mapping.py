"""Local mapping: new keyframes' points (triangulation against covisible keyframes), culling
of recent points, and bundle adjustment over the covisible window through `gr_jax.ba.solve`.

`bundle_adjust` gathers the points of the free keyframes and every observation of them; the
keyframes outside the window that see those points are held fixed (the gauge), and
observations with chi2 above threshold afterwards are removed from the map.
"""

from __future__ import annotations

import contextlib
import time

import numpy as np

from gr_jax.ba import BAConfig, make_problem, observation_chi2, problem_sizes, solve
from gr_jax.slam.bridge import median_ratio
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.map import KeyFrame, Map
from gr_jax.slam.matching import best_per_row, candidate_pairs, hamming_pairs
from gr_jax.slam.tracking import in_image, project
from gr_jax.slam.triangulation import checked_points

CHI2_1DOF, CHI2_2DOF, CHI2_3DOF = 3.841, 5.991, 7.815

INITIAL_SIZES = {"cameras": 24, "points": 3072, "observations": 16384, "pairs": 65536}


class BundleAdjuster:
    """Local / initial BA; padded sizes only grow, so XLA compiles a handful of buckets."""

    def __init__(self, K: np.ndarray, cfg: SlamConfig):
        self.K = np.asarray(K, np.float32)
        self.cfg = cfg
        self.ba = BAConfig(max_iterations=cfg.local_ba_iterations)
        # start at a bucket that holds a typical local window (few compiles on a clip: solve
        # and observation_chi2 once per bucket and Schur path)
        self.sizes: dict[str, int] = dict(INITIAL_SIZES)
        # a local window's few cameras share most points: the dense Schur path there. At the
        # starting bucket "auto" takes it for every window (the padded pair count decides,
        # not the window's own)
        self.schur = "auto"
        self.last: dict | None = None  # summary of the latest solve
        self.unlocked = contextlib.nullcontext  # set by a MappingThread

    def __call__(self, mp: Map, free: list[int], fixed: list[int] | None = None) -> dict:
        """Optimise free keyframes and their points; keyframes in `fixed` (default: the
        keyframes outside the window that share the most of those points, at most as many as
        the window) are held, and observations from keyframes in neither are left out. With
        fewer than two held, the oldest free keyframes are held too (two fix the scale).
        Returns the solve summary."""
        pts = np.unique(np.concatenate([mp.keyframe_points(mp.keyframes[k])[1] for k in free]))
        if pts.size == 0:
            return {}
        if fixed is None:
            counts = mp.shared_counts(pts)
            outside = sorted((k for k in counts if k not in free), key=lambda k: (-counts[k], k))
            fixed = outside[: max(len(free), 1)]
        fixed = [k for k in fixed if k not in free]
        if len(fixed) < 2 and len(free) > 1:
            # two fixed cameras pin the similarity gauge, scale included (one leaves the
            # window's scale free to drift); the oldest free keyframes are held (ORB-SLAM3)
            old = sorted(free)[: 2 - len(fixed)]
            old = [k for k in old if k != max(free)]
            free = [k for k in free if k not in old]
            fixed = fixed + old
        cams = list(free) + fixed
        # a scale prior's depths where the window has no pRGBD depth (bf then in map units)
        s = mp.prior_scale(self.cfg.scale_prior_window)
        prior = s is not None and self.cfg.scale_prior_baseline > 0 and \
            all(mp.keyframes[k].depth is None for k in cams)
        # the window's observations, read from the keyframes' point ids (the map keeps them
        # equal to mp.obs), ordered by point, then camera
        ci, pi, uv, octave, depth = [], [], [], [], []
        for i, k in enumerate(cams):
            kf = mp.keyframes[k]
            f = np.flatnonzero(kf.point_ids >= 0)
            j = np.searchsorted(pts, kf.point_ids[f])
            hit = (j < len(pts)) & (pts[np.minimum(j, len(pts) - 1)] == kf.point_ids[f])
            ci.append(np.full(int(hit.sum()), i, np.int32))
            pi.append(j[hit])
            uv.append(kf.features.uv[f[hit]])
            octave.append(kf.features.octave[f[hit]])
            depth.append(self._observed_depth(kf, s if prior else None)[f[hit]])
        ci, pi = np.concatenate(ci), np.concatenate(pi)
        if ci.size == 0:
            return {}
        order = np.lexsort((ci, pi))
        ci, pi = ci[order], pi[order].astype(np.int32)
        uv = np.concatenate(uv)[order]
        w = self.cfg.scale_factor ** (-2.0 * np.concatenate(octave)[order])
        depth = np.concatenate(depth)[order]
        base = self.cfg.scale_prior_baseline * s if prior else self.cfg.depth_baseline
        use_depth = base > 0 and bool((depth > 0).any())
        bf = float(self.K[0, 0] * base)
        obs_p, obs_k = pts[pi], np.asarray(cams)[ci]
        origin = mp.keyframes[free[0]].T_wc[:3, 3].copy()  # keep float32 digits near the window
        T = np.stack([mp.keyframes[k].T_wc for k in cams]).copy()
        T[:, :3, 3] -= origin
        fixed_cam = np.arange(len(cams)) >= len(free)
        if fixed_cam.all() or not fixed_cam.any():
            fixed_cam[0] = True  # the gauge: at least one camera held
        prob = make_problem(T.astype(np.float32), (mp.xyz[pts] - origin).astype(np.float32),
                            ci, pi, np.asarray(uv, np.float32), self.K,
                            weight=np.asarray(w, np.float32), fixed_cam=fixed_cam,
                            depth=np.asarray(depth, np.float32) if use_depth else None,
                            bf=bf if use_depth else None, min_sizes=self.sizes,
                            schur=self.schur)
        self.sizes = {k: max(v, self.sizes.get(k, 0)) for k, v in problem_sizes(prob).items()}
        with self.unlocked():  # a mapping thread lets tracking run during the solve
            out, info = solve(prob, self.ba)
            T_new = np.asarray(out.T_wc, np.float64)[: len(cams)]  # numpy slices: no jit
            X_new = np.asarray(out.points, np.float64)[: len(pts)]
            chi2, z = (np.asarray(a)[: len(ci)]
                       for a in observation_chi2(out, self.ba, prior and use_depth))
        if not (np.all(np.isfinite(T_new)) and np.all(np.isfinite(X_new))):
            return {}
        for i, k in enumerate(cams):
            if not fixed_cam[i]:
                T_new[i, :3, 3] += origin
                mp.keyframes[k].T_wc = T_new[i]
        mp.xyz[pts] = X_new + origin
        # an observation with depth has three rows: the 3-dof quantile at the configured one's
        # level (ORB-SLAM's 7.815 for stereo at the default 5.991); with a scale prior's depth
        # (a weak prior, not a measurement) the pixels' 2-dof test, its row left out
        thr = np.where(depth > 0, self.cfg.chi2_threshold * CHI2_3DOF / CHI2_2DOF,
                       self.cfg.chi2_threshold) if use_depth and not prior else \
            self.cfg.chi2_threshold
        bad = (chi2 > thr) | (z <= 0)
        for p, k in zip(obs_p[bad].tolist(), obs_k[bad].tolist(), strict=True):
            mp.erase_observation(p, k)
        self.last = info.summary()
        self.last["outliers"] = int(bad.sum())
        return self.last

    @staticmethod
    def _observed_depth(kf: KeyFrame, prior_scale: float | None) -> np.ndarray:
        """[N] depth in map units held to at kf's features (0: none): pRGBD's depth, else with
        prior_scale (a window without pRGBD depth, scale_prior_baseline > 0: the map's prior
        scale) the scale prior's, the network's depth times that scale."""
        if kf.depth is not None:
            return kf.depth
        if prior_scale is None or kf.prior_depth is None:
            return np.zeros(len(kf.features))
        return kf.prior_depth * prior_scale


def note_prior_ratio(mp: Map, kf: KeyFrame) -> None:
    """Append kf's prior ratio (`prior_ratio`) to the map's, where it has one."""
    r = prior_ratio(mp, kf)
    if np.isfinite(r):
        mp.prior_ratios.append(r)


def prior_ratio(mp: Map, kf: KeyFrame) -> float:
    """Median of map depth over the network's (kf.prior_depth) at kf's tied points: map units
    per network metre; nan without a prior depth or with fewer than 10 such points."""
    if kf.prior_depth is None:
        return float("nan")
    f, pid = mp.keyframe_points(kf)
    return median_ratio((mp.xyz[pid] - kf.T_wc[:3, 3]) @ kf.T_wc[:3, 2], kf.prior_depth[f])


def points_from_depth(mp: Map, kf: KeyFrame, depth: np.ndarray, K: np.ndarray,
                      skip: np.ndarray | None = None) -> int:
    """Points for kf's untied features with depth [N] (map units along the optical axis, 0:
    none) but those in skip [N], on probation like triangulated ones; returns how many."""
    new = (kf.point_ids < 0) & (depth > 0)
    if skip is not None:
        new &= ~skip
    f = np.flatnonzero(new)
    if f.size == 0:
        return 0
    rays = np.concatenate([kf.features.uv[f], np.ones((f.size, 1))], 1)
    Xc = rays @ np.linalg.inv(K).T * depth[f, None]
    ids = mp.add_points(Xc @ kf.T_wc[:3, :3].T + kf.T_wc[:3, 3], kf, f)
    mp.recent.extend(ids.tolist())
    return int(f.size)


def fundamental(T1_wc: np.ndarray, T2_wc: np.ndarray, K: np.ndarray) -> np.ndarray:
    """F_21 with x2^T F_21 x1 = 0 for pixels of camera 1 and camera 2 (poses T_wc)."""
    T21 = np.linalg.inv(T2_wc) @ T1_wc
    R, t = T21[:3, :3], T21[:3, 3]
    tx = np.array([[0, -t[2], t[1]], [t[2], 0, -t[0]], [-t[1], t[0], 0]])
    Kinv = np.linalg.inv(K)
    return Kinv.T @ tx @ R @ Kinv


def epipolar_sq(F21: np.ndarray, uv1: np.ndarray, uv2: np.ndarray) -> np.ndarray:
    """[A, B] squared distance of each uv2 [B, 2] to the epipolar line of each uv1 [A, 2]."""
    l = np.concatenate([uv1, np.ones((len(uv1), 1))], 1) @ F21.T  # lines in image 2, [A, 3]
    num = l[:, :2] @ uv2.T + l[:, 2:]
    return num ** 2 / np.maximum(l[:, :1] ** 2 + l[:, 1:2] ** 2, 1e-12)


def triangulate_pair(mp: Map, kf1: KeyFrame, kf2: KeyFrame, K: np.ndarray, cfg: SlamConfig
                     ) -> int:
    """New points from unmatched features of two keyframes: descriptor matches along the
    epipolar line (ORB-SLAM's search for triangulation), then triangulation checks."""
    f1 = np.flatnonzero(kf1.point_ids < 0)
    f2 = np.flatnonzero(kf2.point_ids < 0)
    if f1.size == 0 or f2.size == 0:
        return 0
    F1, F2 = kf1.features, kf2.features
    s2_2 = cfg.scale_factor ** (2.0 * F2.octave[f2])
    on_line = epipolar_sq(fundamental(kf1.T_wc, kf2.T_wc, K), F1.uv[f1], F2.uv[f2]) \
        < CHI2_1DOF * s2_2[None, :]
    rows, cols = np.nonzero(on_line)  # descriptor distances only along the epipolar lines
    cost = hamming_pairs(F1.desc[f1[rows]], F2.desc[f2[cols]])
    th = cfg.triangulation_threshold
    ok = cost <= th
    m = best_per_row(rows[ok], cols[ok], cost[ok], f1.size, th, cfg.triangulation_ratio)
    a = np.flatnonzero(m >= 0)
    return add_checked_points(mp, kf1, kf2, f1[a], f2[m[a]], K, cfg)[0]


def add_checked_points(mp: Map, kf1: KeyFrame, kf2: KeyFrame, i1: np.ndarray, i2: np.ndarray,
                       K: np.ndarray, cfg: SlamConfig) -> tuple[int, np.ndarray]:
    """Triangulate feature pairs (i1 [P] of kf1, i2 [P] of kf2) and add the points that pass
    ORB-SLAM's checks: in front of both cameras, reprojection chi2 (2 dof) at the features'
    levels, parallax >= min_parallax_deg and scale consistency. Returns (points added,
    low_parallax [P]: pairs that passed everything except the parallax, and with
    scale_prior_gate_keep_tracks those the scale gate refused too)."""
    if i1.size == 0:
        return 0, np.zeros(0, bool)
    F1, F2 = kf1.features, kf2.features
    s2_1 = cfg.scale_factor ** (2.0 * F1.octave[i1])
    s2_2 = cfg.scale_factor ** (2.0 * F2.octave[i2])
    T1, T2 = np.linalg.inv(kf1.T_wc), np.linalg.inv(kf2.T_wc)
    X, good, cos = checked_points(T1, T2, K, F1.uv[i1].astype(np.float64),
                                  F2.uv[i2].astype(np.float64), CHI2_2DOF, s2_1, s2_2)
    # ORB-SLAM's scale consistency: the point's distances to the two cameras must agree with
    # the pyramid levels it was detected at (a mismatch along the epipolar line fails this)
    d1 = np.linalg.norm(X - kf1.T_wc[:3, 3], axis=1)
    d2 = np.linalg.norm(X - kf2.T_wc[:3, 3], axis=1)
    ratio_dist = d2 / np.maximum(d1, 1e-12)
    ratio_octave = cfg.scale_factor ** (F1.octave[i1] - F2.octave[i2]).astype(np.float64)
    factor = 1.5 * cfg.scale_factor
    good &= (ratio_dist * factor >= ratio_octave) & (ratio_dist <= ratio_octave * factor)
    if cfg.triangulation_min_depth_ratio > 0:
        for kf in (kf1, kf2):  # far nearer than the keyframe's scene: see SlamConfig
            med = median_depth(mp, kf)
            if med > 0:
                good &= (X - kf.T_wc[:3, 3]) @ kf.T_wc[:3, 2] >= \
                    cfg.triangulation_min_depth_ratio * med
    wide = cos < np.cos(np.radians(cfg.min_parallax_deg))
    refused = np.zeros_like(good)
    s = mp.prior_scale(cfg.scale_prior_window)
    if cfg.scale_prior_gate > 1 and s is not None and \
            (cfg.scale_prior_gate_max_baseline == 0 or
             baseline_ratio(mp, kf1, kf2) < cfg.scale_prior_gate_max_baseline):
        agree = np.ones_like(good)
        for kf, i in ((kf1, i1), (kf2, i2)):  # far off the network's depth: see SlamConfig
            if kf.prior_depth is not None:
                d = kf.prior_depth[i] * s
                z = (X - kf.T_wc[:3, 3]) @ kf.T_wc[:3, 2]
                g = cfg.scale_prior_gate
                agree &= (d <= 0) | ((z * g >= d) & (z <= d * g))
        # most of the pair's points off: the map's scale or the network's has moved there, and
        # dropping them all would starve the map (see SlamConfig.scale_prior_gate_max_drop);
        # counted over the points the parallax test keeps
        kept = good & wide
        if (kept & ~agree).sum() <= cfg.scale_prior_gate_max_drop * kept.sum():
            refused = good & ~agree
            good &= agree
    low = good & ~wide
    if cfg.scale_prior_gate_keep_tracks:
        low |= refused
    good &= wide
    if not good.any():
        return 0, low
    ids = mp.add_points(X[good], kf1, i1[good])
    for pid, f in zip(ids, i2[good], strict=True):
        mp.add_observation(int(pid), kf2, int(f))
    return int(good.sum()), low


def baseline_ratio(mp: Map, kf1: KeyFrame, kf2: KeyFrame) -> float:
    """The distance between the two keyframes over the larger of their median scene depths
    (inf where neither has points)."""
    depth = max(median_depth(mp, kf1), median_depth(mp, kf2))
    base = float(np.linalg.norm(kf1.T_wc[:3, 3] - kf2.T_wc[:3, 3]))
    return base / depth if depth > 0 else np.inf


def median_depth(mp: Map, kf: KeyFrame) -> float:
    """Median camera depth of the keyframe's map points (-1 without any)."""
    _, pid = mp.keyframe_points(kf)
    if pid.size == 0:
        return -1.0
    return float(np.median((mp.xyz[pid] - kf.T_wc[:3, 3]) @ kf.T_wc[:3, 2]))


def predicted_octave(mp: Map, pids: np.ndarray, dist: np.ndarray, cfg: SlamConfig
                     ) -> tuple[np.ndarray, np.ndarray]:
    """ORB-SLAM's scale prediction for points pids [P] seen from distance dist [P]: the level
    a detection at this distance is expected at (from the reference observation's level and
    distance), and whether dist lies in the point's scale-invariance range."""
    ref = np.stack([mp.keyframes[k].T_wc[:3, 3] if k in mp.keyframes else mp.xyz[p]
                    for p, k in zip(pids.tolist(), mp.first_kf[pids].tolist(), strict=True)])
    d_ref = np.linalg.norm(mp.xyz[pids] - ref, axis=1)
    s = cfg.scale_factor
    d_max = d_ref * s ** mp.octave[pids]
    d_min = d_max / s ** (cfg.n_levels - 1)
    ok = (d_ref > 0) & (dist >= 0.8 * d_min) & (dist <= 1.2 * d_max)
    pred = np.ceil(np.log(np.maximum(d_max, 1e-12) / np.maximum(dist, 1e-12)) / np.log(s))
    return np.clip(pred, 0, cfg.n_levels - 1).astype(np.int32), ok


def fuse_points(mp: Map, kf: KeyFrame, pids: np.ndarray, K: np.ndarray, cfg: SlamConfig,
                size: tuple[int, int]) -> int:
    """ORB-SLAM's Fuse: points pids not yet in kf are projected into it and matched to a
    detection within 3 px x scale at the predicted level (reprojection chi2 at the feature's
    level, Hamming distance <= triangulation_threshold). A match to a free feature adds the
    observation; a match to a feature that already has a point merges the two duplicates into
    the one observed more. Returns the matches applied."""
    pids = np.unique(pids[mp.valid[pids]])
    if pids.size:
        pids = pids[np.fromiter((kf.id not in mp.obs[p] for p in pids.tolist()), bool,
                                pids.size)]
    if pids.size == 0:
        return 0
    uv, z = project(kf.T_wc, mp.xyz[pids], K)
    vis = in_image(uv, z, *size)
    pids, uv = pids[vis], uv[vis]
    if pids.size == 0:
        return 0
    pred, ok = predicted_octave(mp, pids, np.linalg.norm(mp.xyz[pids] - kf.T_wc[:3, 3], axis=1),
                                cfg)
    pids, uv, pred = pids[ok], uv[ok], pred[ok]
    F = kf.features
    s = cfg.scale_factor
    rows, cols = candidate_pairs(uv, 3.0 * s ** pred, F.uv)
    lev = F.octave[cols]
    e2 = ((F.uv[cols] - uv[rows]) ** 2).sum(1) / s ** (2.0 * lev)
    keep = (lev >= pred[rows] - 1) & (lev <= pred[rows]) & (e2 < CHI2_2DOF)
    rows, cols = rows[keep], cols[keep]
    cost = hamming_pairs(mp.desc[pids[rows]], F.desc[cols])
    th = cfg.triangulation_threshold
    good = cost <= th
    m = best_per_row(rows[good], cols[good], cost[good], pids.size, th, 1.0 + 1e-6)
    n = 0
    for r in np.flatnonzero(m >= 0).tolist():
        pid, f = int(pids[r]), int(m[r])
        if not mp.valid[pid]:
            continue
        q = int(kf.point_ids[f])
        if q >= 0 and mp.valid[q]:
            if len(mp.obs[q]) > len(mp.obs[pid]):
                mp.replace_point(pid, q)
            else:
                mp.replace_point(q, pid)
        else:
            kf.point_ids[f] = -1
            mp.add_observation(pid, kf, f)
        n += 1
    return n


class LocalMapper:
    """Keyframe insertion, point culling, triangulation and local BA (ORB-SLAM's LocalMapping,
    run synchronously after the tracking of a keyframe: deterministic for a given input)."""

    def __init__(self, K: np.ndarray, cfg: SlamConfig, ba: BundleAdjuster,
                 size: tuple[int, int] | None = None):
        self.K, self.cfg, self.ba = K, cfg, ba
        # image (width, height); without it, twice the principal point
        self.size = size or (int(round(2 * K[0, 2])), int(round(2 * K[1, 2])))
        self.stats: list[dict] = []

    def process(self, mp: Map, kf: KeyFrame, origin: np.ndarray | None = None) -> dict:
        """Everything local mapping does for one new keyframe; returns counts and BA summary.

        origin [N, 2] (from `tracks.track_endpoints`): flow tracks of untied features from
        earlier keyframes, triangulated first; the returned "track_keep" [N] marks the tracks
        that failed only on parallax (to be followed on to a later keyframe)."""
        cfg = self.cfg
        t0 = time.perf_counter()
        mp.update_descriptors(mp.keyframe_points(kf)[1])
        note_prior_ratio(mp, kf)  # the map's scale as kf arrived, before its new points
        culled = self._cull(mp, kf)
        before = mp.size
        from_tracks, keep = (0, np.zeros(len(kf.features), bool)) if origin is None else \
            self.triangulate_tracks(mp, kf, origin)
        created = from_tracks
        for other in self._triangulation_partners(mp, kf):
            created += triangulate_pair(mp, kf, other, self.K, cfg)
        mp.recent.extend(range(before, mp.size))  # every new point starts on probation
        seeded = self.seed_from_prior(mp, kf)
        created += seeded
        fused = self.fuse_neighbors(mp, kf) if cfg.fuse_keyframes > 0 else 0
        free = [kf.id] + mp.covisible(kf.id, cfg.local_keyframes)
        # the first keyframe is the gauge of the whole map; other keyframes that see the
        # window's points are held too
        free = [k for k in free if k != min(mp.keyframes)]
        summary = self.ba(mp, free) if free else {}
        out = dict(keyframe=kf.id, culled=culled, created=created, from_tracks=from_tracks,
                   seeded=seeded, fused=fused,
                   ba_rmse_px=summary.get("final_rmse_px"), ba_outliers=summary.get("outliers"),
                   seconds=time.perf_counter() - t0)
        self.stats.append(out)
        return dict(out, track_keep=keep)

    def seed_from_prior(self, mp: Map, kf: KeyFrame) -> int:
        """slam.seed_prior_below: a monocular keyframe that still ties fewer features than that
        to points once triangulation is done (a view turned onto unmapped ground, where a pure
        rotation gives nothing to triangulate, or one too bare for triangulation to keep up)
        makes points of its untied features at the network's depth times the map's prior
        scale, as pRGBD makes them from its depth. Unlike pRGBD's, local BA does not hold them
        to that depth (but with scale_prior_baseline > 0): one keyframe's view leaves it free
        until others see them, and probation culls those they do not find (under a pure
        rotation a point reprojects the same at any depth, so that checks nothing of it).
        Later keyframes' prior ratios are then taken partly on these points, which give back
        the scale they were seeded at. Returns how many."""
        cfg = self.cfg
        if cfg.seed_prior_below <= 0 or kf.prior_depth is None or kf.depth is not None or \
                np.count_nonzero(kf.point_ids >= 0) >= cfg.seed_prior_below:
            return 0
        s = mp.prior_scale(cfg.scale_prior_window)
        if s is None:
            return 0
        return points_from_depth(mp, kf, kf.prior_depth * s, self.K)

    def _triangulation_partners(self, mp: Map, kf: KeyFrame) -> list[KeyFrame]:
        """The covisible keyframes (at most triangulation_keyframes, most shared points first)
        whose baseline to kf is at least triangulation_min_baseline_ratio of their median scene
        depth; largest baseline-to-depth ratio first when triangulation_order is "baseline"
        (a partner without points, whose median depth is 0, counts as infinite)."""
        cfg = self.cfg
        out = []
        for nb in mp.covisible(kf.id, cfg.triangulation_keyframes):
            other = mp.keyframes[nb]
            depth = median_depth(mp, other)
            ratio = np.linalg.norm(kf.T_wc[:3, 3] - other.T_wc[:3, 3]) / depth \
                if depth > 0 else np.inf
            if ratio >= cfg.triangulation_min_baseline_ratio:
                out.append((ratio, other))
        if cfg.triangulation_order == "baseline":
            out.sort(key=lambda r: -r[0])
        return [other for _, other in out]

    def fuse_neighbors(self, mp: Map, kf: KeyFrame) -> int:
        """ORB-SLAM's SearchInNeighbors: kf's points are fused into its covisible keyframes
        (and theirs, second order), then those keyframes' points into kf; duplicates made by
        separate triangulations become one point seen by more keyframes."""
        cfg = self.cfg
        targets = mp.covisible(kf.id, cfg.fuse_keyframes)
        for nb in list(targets):
            targets += [c for c in mp.covisible(nb, cfg.fuse_second_order)
                        if c != kf.id and c not in targets]
        if not targets:
            return 0
        n = 0
        for t in targets:
            n += fuse_points(mp, mp.keyframes[t], mp.keyframe_points(kf)[1], self.K, cfg,
                             self.size)
        cand = np.concatenate([mp.keyframe_points(mp.keyframes[t])[1] for t in targets])
        n += fuse_points(mp, kf, cand, self.K, cfg, self.size)
        mp.update_descriptors(mp.keyframe_points(kf)[1])
        return n

    def triangulate_tracks(self, mp: Map, kf: KeyFrame, origin: np.ndarray
                           ) -> tuple[int, np.ndarray]:
        """New points from flow tracks: an untied feature of kf followed from an untied feature
        of an earlier keyframe (origin [N, 2]) is triangulated between the two with the checks
        of `add_checked_points`. Returns (points added, keep [N]: low-parallax tracks)."""
        N = len(kf.features)
        keep = np.zeros(N, bool)
        cand = (origin[:N, 0] >= 0) & (kf.point_ids < 0)
        created = 0
        for k0 in np.unique(origin[cand, 0]).tolist():
            src = mp.keyframes.get(k0)
            if src is None or k0 == kf.id:
                continue
            b = np.flatnonzero(cand & (origin[:N, 0] == k0))
            a = origin[b, 1]
            ok = (a < len(src.features)) & (src.point_ids[np.minimum(a, len(src.features) - 1)]
                                           < 0)
            a, b = a[ok], b[ok]
            a, first = np.unique(a, return_index=True)  # one track per source feature
            b = b[first]
            n, low = add_checked_points(mp, src, kf, a, b, self.K, self.cfg)
            keep[b[low]] = True
            created += n
        return created, keep

    def _cull(self, mp: Map, kf: KeyFrame) -> int:
        """ORB-SLAM's recent-point test: found / visible >= ratio, and seen by enough keyframes
        two keyframes after creation; a point surviving three keyframes leaves probation."""
        keep, culled = [], 0
        for pid in mp.recent:
            if not mp.valid[pid]:
                continue
            age = kf.id - mp.first_kf[pid]
            if mp.n_found[pid] < self.cfg.cull_min_found_ratio * mp.n_visible[pid] or \
                    (age >= 2 and len(mp.obs[pid]) < self.cfg.cull_min_keyframes):
                mp.erase_point(pid)
                culled += 1
            elif age < 3:
                keep.append(pid)
        mp.recent = keep
        return culled
