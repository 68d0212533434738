"""Contact sheet of sequences: one column per sequence, RGB above a colour-coded depth map."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gr_jax.data.sequence import Sequence


def depth_to_colour(depth: np.ndarray, max_depth: float) -> np.ndarray:
    """[H, W] metres -> [H, W, 3] uint8 RGB (turbo colour map, near = red; invalid = black)."""
    valid = np.isfinite(depth) & (depth > 0)
    x = np.clip(np.where(valid, depth, 0) / max_depth, 0, 1)
    bgr = cv2.applyColorMap(np.uint8(255 * (1 - x)), cv2.COLORMAP_TURBO)
    return np.where(valid[..., None], bgr[..., ::-1], 0).astype(np.uint8)


def _label(img: np.ndarray, text: str) -> np.ndarray:
    out = img.copy()
    scale = max(img.shape[1] / 640, 0.35)
    for colour, width in (((0, 0, 0), 3), ((255, 255, 255), 1)):
        cv2.putText(out, text, (6, int(22 * scale) + 4), cv2.FONT_HERSHEY_SIMPLEX, scale,
                    colour, width, cv2.LINE_AA)
    return out


def _telling_frame(seq: Sequence):
    """Of five evenly spaced frames, the one with the widest depth spread (the most scene)."""
    frames = [seq[int(r * (len(seq) - 1))] for r in (0.2, 0.35, 0.5, 0.65, 0.8)]
    spread = [np.std(f.depth[f.depth > 0]) if f.depth is not None and np.any(f.depth > 0)
              else 0.0 for f in frames]
    return frames[int(np.argmax(spread))]


def preview_grid(sequences: list[Sequence], out_png, max_depth: float = 6.0) -> Path:
    """Write one telling frame of each sequence (RGB over colour-coded depth) to a PNG."""
    if not sequences:
        raise ValueError("sequences: nothing to preview")
    columns = []
    for seq in sequences:
        f = _telling_frame(seq)
        rgb = np.uint8(np.clip(np.rint(np.asarray(f.rgb) * 255), 0, 255))
        depth = (depth_to_colour(np.asarray(f.depth), max_depth) if f.depth is not None
                 else np.zeros_like(rgb))
        columns.append(np.concatenate([_label(rgb, seq.name.split("/")[-1]), depth], axis=0))
    h = min(c.shape[0] for c in columns)
    grid = np.concatenate([c[:h] for c in columns], axis=1)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), grid[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise ValueError(f"out_png: could not write {out}")
    return out
