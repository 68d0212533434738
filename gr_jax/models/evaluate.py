"""Depth evaluation of a model on frames or sequences, with and without median scaling."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from gr_jax.data.sequence import Sequence
from gr_jax.eval.depth_metrics import depth_metrics


def predict_frames(predict: Callable, rgb: np.ndarray, batch_size: int = 8) -> np.ndarray:
    """Run `predict(images [b, H, W, 3] float32) -> depth [b, H, W]` over rgb [N, H, W, 3]
    (uint8 or float); the last chunk is padded so one compiled batch size serves all."""
    out = []
    batch_size = min(batch_size, len(rgb))
    for i in range(0, len(rgb), batch_size):
        chunk = np.asarray(rgb[i:i + batch_size])
        n = len(chunk)
        if n < batch_size:
            chunk = np.concatenate([chunk, np.repeat(chunk[-1:], batch_size - n, axis=0)])
        if chunk.dtype == np.uint8:
            chunk = chunk.astype(np.float32) / 255.0
        out.append(np.asarray(predict(chunk))[:n])
    return np.concatenate(out)


def metrics_pair(pred: np.ndarray, gt: np.ndarray, min_depth: float,
                 max_depth: float) -> dict[str, dict[str, float]]:
    """{'raw': metrics, 'median_scaled': metrics} of pred vs gt [N, H, W]."""
    kw = dict(min_depth=min_depth, max_depth=max_depth)
    return {"raw": depth_metrics(pred, gt, **kw),
            "median_scaled": depth_metrics(pred, gt, median_scaling=True, **kw)}


def sequence_frames(seq: Sequence, stride: int) -> tuple[np.ndarray, np.ndarray]:
    """Every stride-th frame of seq: (rgb [N, H, W, 3] float32, depth [N, H, W] float32)."""
    rgb, depth = [], []
    for i in range(0, len(seq), stride):
        f = seq[i]
        if f.depth is None:
            raise ValueError(f"sequence {seq.name}: frame {i} has no ground-truth depth")
        rgb.append(np.asarray(f.rgb, np.float32))
        depth.append(np.asarray(f.depth, np.float32))
    if not rgb:
        raise ValueError(f"sequence {seq.name}: no frames")
    return np.stack(rgb), np.stack(depth)


def evaluate_sequence(model, seq: Sequence, stride: int = 5, min_depth: float = 0.1,
                      max_depth: float = 10.0) -> dict:
    """Metrics of `model.predict` on every stride-th frame at the sequence's own resolution."""
    rgb, gt = sequence_frames(seq, stride)
    pred = predict_frames(model.predict, rgb)
    return {"frames": len(rgb), "stride": stride,
            **metrics_pair(pred, gt, min_depth, max_depth)}
