"""Depth metrics (Eigen et al. 2014): MAE, AbsRel, SqRel, RMSE, RMSE-log, delta < 1.25^k.

Host-side numpy in float64. For a stack of frames, metrics are computed per frame and averaged
(the Monodepth2 / paper convention), optionally after per-frame median scaling.
"""

from __future__ import annotations

import numpy as np

METRIC_NAMES = ("mae", "abs_rel", "sq_rel", "rmse", "rmse_log", "delta1", "delta2", "delta3")


def _frame_metrics(pred: np.ndarray, gt: np.ndarray) -> np.ndarray:
    err = pred - gt
    ratio = np.maximum(pred / gt, gt / pred)
    return np.array([
        np.mean(np.abs(err)),
        np.mean(np.abs(err) / gt),
        np.mean(err**2 / gt),
        np.sqrt(np.mean(err**2)),
        np.sqrt(np.mean((np.log(pred) - np.log(gt)) ** 2)),
        np.mean(ratio < 1.25),
        np.mean(ratio < 1.25**2),
        np.mean(ratio < 1.25**3),
    ])


def depth_metrics(pred, gt, mask=None, *, min_depth: float = 0.1, max_depth: float = 10.0,
                  median_scaling: bool = False) -> dict[str, float]:
    """Metrics of pred vs gt, [H, W] or [N, H, W]; frames without valid pixels are skipped.

    Valid pixels: finite gt in (min_depth, max_depth) and `mask`. Predictions are (median
    scaled per frame if asked, then) clipped to [min_depth, max_depth]; an invalid prediction
    (0, NaN) counts as min_depth, so it is penalised rather than hidden.
    """
    pred = np.asarray(pred, np.float64)
    gt = np.asarray(gt, np.float64)
    if pred.shape != gt.shape:
        raise ValueError(f"pred {pred.shape} and gt {gt.shape} must match")
    if pred.ndim == 2:
        pred, gt = pred[None], gt[None]
        mask = None if mask is None else np.asarray(mask)[None]
    if pred.ndim != 3:
        raise ValueError(f"pred: expected [H, W] or [N, H, W], got {pred.shape}")
    rows = []
    for i in range(pred.shape[0]):
        ok = np.isfinite(gt[i]) & (gt[i] > min_depth) & (gt[i] < max_depth)
        if mask is not None:
            ok &= np.asarray(mask[i], bool)
        if not ok.any():
            continue
        p = np.where(np.isfinite(pred[i]) & (pred[i] > 0), pred[i], min_depth)[ok]
        g = gt[i][ok]
        if median_scaling:
            p = p * np.median(g) / np.median(p)
        rows.append(_frame_metrics(np.clip(p, min_depth, max_depth), g))
    if not rows:
        raise ValueError("depth_metrics: no frame has valid ground-truth pixels")
    return dict(zip(METRIC_NAMES, map(float, np.mean(rows, axis=0)), strict=True))
