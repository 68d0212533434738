"""Local mapping: bundle adjustment over keyframes through `gr_jax.ba.solve`.

`bundle_adjust` gathers the points of the free keyframes and every observation of them; the
keyframes outside the window that see those points are held fixed (the gauge), and
observations with chi2 above threshold afterwards are removed from the map.
"""

from __future__ import annotations

import numpy as np

from gr_jax.ba import BAConfig, make_problem, observation_chi2, problem_sizes, solve
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.map import Map

INITIAL_SIZES = {"cameras": 16, "points": 2048, "observations": 8192, "pairs": 24576}


class BundleAdjuster:
    """Local / initial BA; padded sizes only grow, so XLA compiles a handful of buckets."""

    def __init__(self, K: np.ndarray, cfg: SlamConfig):
        self.K = np.asarray(K, np.float32)
        self.cfg = cfg
        self.ba = BAConfig(max_iterations=cfg.local_ba_iterations)
        # start at a bucket that holds a typical local window (two compiles at most on a clip)
        self.sizes: dict[str, int] = dict(INITIAL_SIZES)
        self.last: dict | None = None  # summary of the latest solve

    def __call__(self, mp: Map, free: list[int], fixed: list[int] | None = None) -> dict:
        """Optimise free keyframes and their points; keyframes in `fixed` (default: every other
        keyframe observing those points) are held. Returns the solve summary."""
        pts = np.unique(np.concatenate([mp.keyframe_points(mp.keyframes[k])[1] for k in free]))
        if fixed is None:
            seen = {k for p in pts for k in mp.obs[p]}
            fixed = sorted(seen - set(free))
        cams = list(free) + [k for k in fixed if k not in free]
        col = {k: i for i, k in enumerate(cams)}
        ci, pi, uv, w, obs = [], [], [], [], []
        for j, p in enumerate(pts):
            for k, f in mp.obs[p].items():
                if k in col:
                    kf = mp.keyframes[k]
                    ci.append(col[k])
                    pi.append(j)
                    uv.append(kf.features.uv[f])
                    w.append(self.cfg.scale_factor ** (-2.0 * kf.features.octave[f]))
                    obs.append((p, k))
        if not obs:
            return {}
        origin = mp.keyframes[free[0]].T_wc[:3, 3].copy()  # keep float32 digits near the window
        T = np.stack([mp.keyframes[k].T_wc for k in cams]).copy()
        T[:, :3, 3] -= origin
        fixed_cam = np.arange(len(cams)) >= len(free)
        if fixed_cam.all() or not fixed_cam.any():
            fixed_cam[0] = True  # the gauge: at least one camera held
        prob = make_problem(T.astype(np.float32), (mp.xyz[pts] - origin).astype(np.float32),
                            np.asarray(ci, np.int32), np.asarray(pi, np.int32),
                            np.asarray(uv, np.float32), self.K,
                            weight=np.asarray(w, np.float32), fixed_cam=fixed_cam,
                            min_sizes=self.sizes)
        self.sizes = {k: max(v, self.sizes.get(k, 0)) for k, v in problem_sizes(prob).items()}
        out, info = solve(prob, self.ba)
        T_new = np.asarray(out.T_wc[: len(cams)], np.float64)
        X_new = np.asarray(out.points[: len(pts)], np.float64)
        if not (np.all(np.isfinite(T_new)) and np.all(np.isfinite(X_new))):
            return {}
        for i, k in enumerate(cams):
            if not fixed_cam[i]:
                T_new[i, :3, 3] += origin
                mp.keyframes[k].T_wc = T_new[i]
        mp.xyz[pts] = X_new + origin
        chi2, z = (np.asarray(a)[: len(obs)] for a in observation_chi2(out, self.ba))
        bad = (chi2 > self.cfg.chi2_threshold) | (z <= 0)
        for (p, k) in (obs[i] for i in np.flatnonzero(bad)):
            mp.erase_observation(p, k)
        self.last = info.summary()
        self.last["outliers"] = int(bad.sum())
        return self.last

