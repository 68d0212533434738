"""Contact sheet of sequences: one column per sequence, RGB above a colour-coded depth map."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from gr_jax.data.sequence import Sequence
from gr_jax.eval.figures import colour_bar, colour_depth, put_label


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
        depth = (colour_depth(np.asarray(f.depth), max_depth) if f.depth is not None
                 else np.zeros_like(rgb))
        columns.append(np.concatenate([put_label(rgb, seq.name.split("/")[-1]), depth], axis=0))
    h = min(c.shape[0] for c in columns)
    grid = np.concatenate([c[:h] for c in columns], axis=1)
    bar = colour_bar(h // 2, max_depth)  # beside the depth half of each column
    bar = np.concatenate([np.full((h - bar.shape[0], *bar.shape[1:]), 255, np.uint8), bar])
    grid = np.concatenate([grid, bar], axis=1)
    out = Path(out_png)
    out.parent.mkdir(parents=True, exist_ok=True)
    if not cv2.imwrite(str(out), grid[..., ::-1], [cv2.IMWRITE_PNG_COMPRESSION, 9]):
        raise ValueError(f"out_png: could not write {out}")
    return out
