"""Tiny network config and a fake synthetic data source shared by the models tests (a module
with a unique name: `from conftest import` resolves to whichever conftest was imported last)."""

from __future__ import annotations

import numpy as np

from gr_jax.data.sequence import InMemorySequence
from gr_jax.geometry.camera import Intrinsics
from gr_jax.models.depth_model import FlaxDepthNetwork
from gr_jax.models.network import DepthNetConfig

TINY = DepthNetConfig(height=16, width=24, encoder_widths=(8, 8, 8),
                      decoder_widths=(4, 8, 8), norm_groups=4)
TINY_NET = FlaxDepthNetwork(TINY)  # one instance, so its jitted init compiles once


def images(n: int, seed: int = 1, cfg: DepthNetConfig = TINY) -> np.ndarray:
    """[n, H, W, 3] uniform random float32 images at the network size."""
    return np.random.default_rng(seed).uniform(0, 1, (n, cfg.height, cfg.width, 3)).astype(
        np.float32)


class FakeSource:
    """`list_sequences` / `load_sequence` over planar scenes whose shading encodes depth."""

    splits = {"train": ["a", "b"], "val": ["v"], "test": ["t0", "t1"]}

    def list_sequences(self, split: str) -> list[str]:
        return list(self.splits[split])

    def load_sequence(self, split, name, width=48, height=40, num_frames=6):
        seed = sum(map(ord, split + name))
        rng = np.random.default_rng(seed)
        v = np.arange(height, dtype=np.float32)[:, None] / height
        u = np.arange(width, dtype=np.float32)[None, :] / width
        depth, rgb = [], []
        for _ in range(num_frames):
            a, b, c = rng.uniform(1.0, 4.0), rng.uniform(-0.5, 2.0), rng.uniform(-0.5, 0.5)
            d = np.maximum(a + b * v + c * u, 0.3).astype(np.float32)
            shade = 1.0 / d
            d[0, :3] = 0.0  # invalid ground truth
            tex = rng.uniform(0.0, 0.2, (height, width))
            rgb.append(np.clip(np.stack([shade, 0.5 * shade + tex, tex], -1), 0, 1))
            depth.append(d)
        intr = Intrinsics.create(0.8 * width, 0.8 * width, width / 2 - 0.5, height / 2 - 0.5,
                                 width, height)
        return InMemorySequence(f"{split}/{name}", intr, np.arange(num_frames) / 30.0,
                                np.stack(rgb).astype(np.float32), np.stack(depth))
