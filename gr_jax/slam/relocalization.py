"""Relocalisation after tracking loss: brute-force descriptor search over recent keyframes'
map points (standing in for DBoW place recognition), EPnP in RANSAC, then the usual pose
optimisation rounds."""

from __future__ import annotations

import cv2
import numpy as np

from gr_jax.slam.config import SlamConfig
from gr_jax.slam.map import Map
from gr_jax.slam.matching import match_brute_force
from gr_jax.slam.tracking import Frame, PoseOptimizer, optimize_frame


def candidate_keyframes(mp: Map, last_ref: int | None, n: int) -> list[int]:
    """The n most recent keyframes, the last reference keyframe and its covisibles first."""
    out = []
    if last_ref is not None and last_ref in mp.keyframes:
        out = [last_ref] + mp.covisible(last_ref, n)
    out += [k for k in sorted(mp.keyframes, reverse=True) if k not in out]
    return out[:n]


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
