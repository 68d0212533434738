"""Relocalisation after tracking loss: brute-force descriptor search over recent keyframes'
map points (standing in for DBoW place recognition), EPnP in RANSAC, then the usual pose
optimisation rounds."""

from __future__ import annotations

import cv2
import numpy as np

from gr_jax.slam.config import SlamConfig
from gr_jax.slam.map import Map
from gr_jax.slam.matching import hamming_matrix, match_brute_force
from gr_jax.slam.tracking import Frame, PoseOptimizer, optimize_frame


def candidate_keyframes(mp: Map, last_ref: int | None, n: int) -> list[int]:
    """The n most recent keyframes, the last reference keyframe and its covisibles first."""
    out = []
    if last_ref is not None and last_ref in mp.keyframes:
        out = [last_ref] + mp.covisible(last_ref, n)
    out += [k for k in sorted(mp.keyframes, reverse=True) if k not in out]
    return out[:n]


def align_candidates(mp: Map, desc: np.ndarray, n: int, threshold: int,
                     sample: int = 128) -> list[int]:
    """The n keyframes of map mp that observe the best matches (within `threshold` bits) of
    most of (up to `sample`, evenly spread) descriptors desc [N, 32]: place recognition over
    a whole earlier map, standing in for a DBoW query (one brute-force pass of the sample
    over the map's points)."""
    ids = mp.all_points()[0]
    if n <= 0 or len(desc) == 0 or ids.size == 0:
        return []
    q = desc[np.linspace(0, len(desc) - 1, min(sample, len(desc))).astype(np.int64)]
    d = hamming_matrix(q, mp.desc[ids])
    best = d.argmin(1)
    hit = d[np.arange(len(q)), best] <= threshold
    score: dict[int, int] = {}
    for pid in ids[best[hit]].tolist():
        for k in mp.obs[pid]:
            score[k] = score.get(k, 0) + 1
    return sorted(score, key=lambda k: (-score[k], -k))[:n]


def relocalize(frame: Frame, mp: Map, K: np.ndarray, cfg: SlamConfig, opt: PoseOptimizer,
               candidates: list[int]) -> int | None:
    """Pose frame against the first candidate keyframe that gives enough inliers; returns that
    keyframe's id (frame.T_wc and frame.point_ids set) or None (frame left untied)."""
    for k in candidates:
        kf = mp.keyframes[k]
        _, pid = mp.keyframe_points(kf)
        if pid.size < cfg.relocalize_min_inliers or len(frame.features) == 0:
            continue
        m = match_brute_force(mp.desc[pid], frame.features.desc, cfg.match_threshold, 0.75)
        hit = np.flatnonzero(m >= 0)
        if hit.size < cfg.relocalize_min_inliers // 2:
            continue
        X = mp.xyz[pid[hit]].astype(np.float64)
        uv = frame.features.uv[m[hit]].astype(np.float64)
        ok, rvec, tvec, inl = cv2.solvePnPRansac(X, uv, K, None, iterationsCount=200,
                                                 reprojectionError=np.sqrt(cfg.chi2_threshold)
                                                 * 2.0, confidence=0.99,
                                                 flags=cv2.SOLVEPNP_EPNP)
        if not ok or inl is None or len(inl) < cfg.relocalize_min_inliers // 2:
            continue
        R, _ = cv2.Rodrigues(rvec)
        T_cw = np.eye(4)
        T_cw[:3, :3], T_cw[:3, 3] = R, tvec.ravel()
        inl = inl.ravel()
        frame.point_ids[:] = -1
        frame.point_ids[m[hit[inl]]] = pid[hit[inl]]
        frame.T_wc = np.linalg.inv(T_cw)
        if optimize_frame(frame, mp, opt) >= cfg.relocalize_min_inliers:
            return k
        frame.point_ids[:] = -1
    return None
