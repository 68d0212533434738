"""Ground-truth checks of a SLAM map's points (evaluation only: ground truth never enters the
SLAM)."""

from __future__ import annotations

import numpy as np


def triangulated_depth_errors(mp, seq, min_keyframes: int = 3) -> tuple[np.ndarray, np.ndarray]:
    """(point ids [P], relative depth error [P]) of map mp's valid points seen by at least
    min_keyframes keyframes, each triangulated (DLT) with seq's ground-truth poses from its own
    keyframe observations and compared with the true depth at its first observation's pixel
    (NaN where that depth is missing). The poses drop out: what is left is what the observed
    pixels allow."""
    K = np.asarray(seq.intrinsics.K)
    ids, errs = [], []
    for p in np.flatnonzero(mp.valid[: mp.size]):
        obs = [(mp.keyframes[k].frame_index, mp.keyframes[k].features.uv[f])
               for k, f in mp.obs[p].items()]
        if len(obs) < min_keyframes:
            continue
        A = []
        for fi, uv in obs:
            P = K @ np.linalg.inv(seq[fi].T_wc)[:3]
            A += [uv[0] * P[2] - P[0], uv[1] * P[2] - P[1]]
        X = np.linalg.svd(np.array(A))[2][-1]
        fi, uv = obs[0]
        c = np.linalg.inv(seq[fi].T_wc) @ (X / X[3])
        g = np.asarray(seq[fi].depth)
        u = np.clip(np.rint(uv).astype(int), 0, [g.shape[1] - 1, g.shape[0] - 1])
        ids.append(p)
        errs.append(abs(c[2] / g[u[1], u[0]] - 1) if g[u[1], u[0]] > 0 else np.nan)
    return np.array(ids, np.int64), np.array(errs)
