"""End-of-run sub-pixel alignment of each map point's keyframe observations, before a final BA.

A point's observations are ORB keypoints (FAST corners, whole pixels of their pyramid level)
and features carried by the dense flow; seen from another keyframe, neither lands on the very
pixel the point was first seen at. Measured on val/handheld (150 frames, ground truth read by the
diagnosis alone), the observations of one point scatter by 0.8 px median and 2.4 px at the 90th
percentile, and triangulated with the ground-truth poses they put a point's depth 4.3 % off at
the median, a quarter of the points over 10 %: within the parallax of a hand-held camera that
scatter, not the poses, limits the map points handed to refinement.

Here every observation is aligned to one reference observation of its point, the one at the
finest pyramid level (earliest frame on ties), by pyramidal Lucas-Kanade (OpenCV,
translation-only) from the observation's own position, with a forward-backward check: an
observation whose aligned position does not map back to the reference within `max_fb_px`, or
which moved more than `max_shift_px`, keeps its position. Aligning to one reference, not frame
to frame, leaves no drift to accumulate. The final BA over every keyframe of the current map
then moves points and poses onto the aligned observations (`Slam.finish`).
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from gr_jax.slam.map import Map


def reference_observations(mp: Map, pids: np.ndarray) -> dict[int, int]:
    """point id -> keyframe id of its reference observation: the finest pyramid level, the
    earliest frame on ties (a backfill makes keyframes going back in time, so not by id)."""
    out = {}
    for p in pids.tolist():
        best = None
        for k, f in mp.obs[p].items():
            kf = mp.keyframes[k]
            key = (int(kf.features.octave[f]), kf.frame_index, k)
            if best is None or key < best:
                best = key
        if best is not None:
            out[p] = best[2]
    return out


def lk_align(ref_img: np.ndarray, img: np.ndarray, ref_uv: np.ndarray, uv: np.ndarray,
             window: int, levels: int, max_fb_px: float, max_shift_px: float
             ) -> tuple[np.ndarray, np.ndarray]:
    """(aligned [N, 2], ok [N]): ref_uv [N, 2] of ref_img tracked into img from uv [N, 2],
    checked backwards; where not ok, aligned is uv."""
    p0 = np.ascontiguousarray(ref_uv, np.float32).reshape(-1, 1, 2)
    p1 = np.ascontiguousarray(uv, np.float32).reshape(-1, 1, 2)
    crit = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)
    kw = dict(winSize=(window, window), maxLevel=levels, criteria=crit,
              flags=cv2.OPTFLOW_USE_INITIAL_FLOW)
    q, st, _ = cv2.calcOpticalFlowPyrLK(ref_img, img, p0, p1.copy(), **kw)
    back, st2, _ = cv2.calcOpticalFlowPyrLK(img, ref_img, q, p0.copy(), **kw)
    q, back = q.reshape(-1, 2), back.reshape(-1, 2)
    H, W = img.shape
    ok = (st.reshape(-1) == 1) & (st2.reshape(-1) == 1) & np.all(np.isfinite(q), 1) \
        & (np.linalg.norm(back - p0.reshape(-1, 2), axis=1) < max_fb_px) \
        & (np.linalg.norm(q - p1.reshape(-1, 2), axis=1) < max_shift_px) \
        & (q[:, 0] >= 0) & (q[:, 0] <= W - 1) & (q[:, 1] >= 0) & (q[:, 1] <= H - 1)
    return np.where(ok[:, None], q, uv).astype(np.float32), ok


def align_observations(mp: Map, images: dict[int, np.ndarray], window: int = 11,
                       levels: int = 1, max_fb_px: float = 0.3, max_shift_px: float = 3.0,
                       drop_above: float = 2.0) -> dict[str, int]:
    """Move every valid point's keyframe observations onto its reference observation by
    Lucas-Kanade; images: frame index -> [H, W] uint8 gray of the keyframes (a keyframe
    without one is left alone). Each keyframe gets a new `features` holding the moved pixels
    (frames that shared the old one keep theirs). Observations with depth (pRGBD: the depth
    was read at their pixel, and it holds them) are left where they are. A point's unaligned
    observations leave the map where at least drop_above of its tried ones aligned. Returns
    counts: observations tried, aligned and dropped."""
    pids = np.flatnonzero(mp.valid[: mp.size])
    ref = reference_observations(mp, pids)
    pairs: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for p, r in ref.items():
        for k, f in mp.obs[p].items():
            depth = mp.keyframes[k].depth
            if k != r and (depth is None or not depth[f] > 0):
                pairs.setdefault((r, k), []).append((p, f))
    uv = {k: kf.features.uv.copy() for k, kf in mp.keyframes.items()}
    tried = moved = 0
    failed: list[tuple[int, int]] = []
    n_ok: dict[int, int] = {}
    n_try: dict[int, int] = {}
    for (r, k), lst in sorted(pairs.items()):
        a, b = mp.keyframes[r], mp.keyframes[k]
        ia, ib = images.get(a.frame_index), images.get(b.frame_index)
        if ia is None or ib is None:
            continue
        p = np.array([x[0] for x in lst])
        f = np.array([x[1] for x in lst])
        ref_uv = a.features.uv[[mp.obs[q][r] for q in p.tolist()]]
        new, ok = lk_align(ia, ib, ref_uv, b.features.uv[f], window, levels, max_fb_px,
                           max_shift_px)
        uv[k][f] = new
        for q, good in zip(p.tolist(), ok.tolist(), strict=True):
            n_ok[q] = n_ok.get(q, 0) + good
            n_try[q] = n_try.get(q, 0) + 1
            if not good:
                failed.append((q, k))
        tried += len(f)
        moved += int(ok.sum())
    for k, kf in mp.keyframes.items():
        kf.features = dataclasses.replace(kf.features, uv=uv[k])
    dropped = 0
    for q, k in failed:
        if n_ok[q] >= drop_above * n_try[q] and mp.valid[q]:
            mp.erase_observation(q, k)
            dropped += 1
    return {"observations": tried, "aligned": moved, "dropped": dropped}


def point_depth_error(mp: Map, pids: np.ndarray, K: np.ndarray, min_residual_px: float
                      ) -> np.ndarray:
    """[P] predicted relative depth error of points pids [P]: sqrt(2) sigma / (fx theta), the
    error of a disparity of fx theta px measured twice with sigma px, where theta (rad) is the
    widest angle between the point's keyframe rays and sigma the RMS reprojection error of its
    keyframe observations, at least min_residual_px (a few observations fit BA too well).
    inf for a point with fewer than two observations or one behind a keyframe.

    Measured on val/handheld (150 frames, 46k frame points, after final alignment; scratch
    diagnosis against ground truth): points predicted within 0.03 had a median depth error of
    1.3 % and 4.5 % over 10 %; those predicted above, 5.0 % at the median. On val/mav, whose
    parallax is wide, 96 % of the points are predicted within 0.03."""
    P = len(pids)
    out = np.full(P, np.inf)
    pairs = [(i, k, f) for i, p in enumerate(pids.tolist()) for k, f in mp.obs[p].items()]
    if not pairs:
        return out
    row = np.array([a[0] for a in pairs])
    T = np.stack([mp.keyframes[a[1]].T_wc for a in pairs])
    uv = np.stack([mp.keyframes[a[1]].features.uv[a[2]] for a in pairs]).astype(np.float64)
    ray = mp.xyz[pids[row]] - T[:, :3, 3]
    Xc = np.einsum("oji,oj->oi", T[:, :3, :3], ray)  # R^T (X - c): camera coordinates
    behind = np.bincount(row, Xc[:, 2] <= 1e-9, P) > 0
    z = np.where(Xc[:, 2] > 1e-9, Xc[:, 2], 1.0)
    pix = np.stack([K[0, 0] * Xc[:, 0] / z + K[0, 2], K[1, 1] * Xc[:, 1] / z + K[1, 2]], 1)
    n = np.bincount(row, minlength=P)
    sigma = np.sqrt(np.bincount(row, np.sum((pix - uv) ** 2, 1), P) / np.maximum(n, 1))
    sigma = np.maximum(sigma, min_residual_px)
    # widest angle between two rays of a point: from the ray farthest from their mean
    # direction to the ray farthest from it (exact when the rays lie in a fan, as a camera
    # translating along a path sees them; never wider than the widest pair)
    d = ray / np.linalg.norm(ray, axis=1, keepdims=True)
    mean = np.zeros((P, 3))
    np.add.at(mean, row, d)
    mean /= np.maximum(np.linalg.norm(mean, axis=1, keepdims=True), 1e-12)
    dev = np.sum(d * mean[row], 1)
    order = np.lexsort((dev, row))  # per point, the smallest cosine (farthest ray) first
    first = order[np.searchsorted(row[order], np.arange(P))[n > 0]]
    far = np.zeros((P, 3))
    far[row[first]] = d[first]
    theta = np.zeros(P)
    np.maximum.at(theta, row, np.arccos(np.clip(np.sum(d * far[row], 1), -1.0, 1.0)))
    ok = (n >= 2) & ~behind & (theta > 0)
    out[ok] = np.sqrt(2.0) * sigma[ok] / (K[0, 0] * theta[ok])
    return out
