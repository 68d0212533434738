"""Seeded +-1 grey-level noise on a frame: the same run once more as chance would have it.

A monocular SLAM run is chaotic: it moves in the last bit between CPUs, and then by tens of
percent. Running a sequence again with its frames dithered by a seeded +-1 grey level is
another sample of that chance, so a change (or a comparison of two systems) can be weighed
against the spread of a few seeds (`experiments/slam_diagnose.py --dither`,
`benchmarks/bench_slam.py --dither`).
"""

from __future__ import annotations

import numpy as np

from gr_jax.slam.frontend import to_uint8


def dithered(image: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """uint8 image (gray, or RGB as uint8 or float in [0, 1]) with -1 / 0 / +1 grey level
    added per pixel (clipped; in RGB, the same step in every channel, so its grey value moves
    by the same +-1 where no channel clips)."""
    image = to_uint8(image)  # as the SLAM would round it
    step = rng.integers(-1, 2, image.shape[:2], dtype=np.int16)
    if image.ndim == 3:
        step = step[..., None]
    return np.clip(image.astype(np.int16) + step, 0, 255).astype(np.uint8)
