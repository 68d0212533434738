"""Seeded dither of frames (gr_jax.eval.perturb)."""

import numpy as np

from gr_jax.eval.perturb import dithered


def test_dither_moves_each_pixel_by_at_most_one_grey_level():
    gray = np.array([[0, 255, 128, 7]] * 50, np.uint8)
    a = dithered(gray, np.random.default_rng(3))
    b = dithered(gray, np.random.default_rng(3))
    assert a.dtype == np.uint8 and np.array_equal(a, b)  # seeded
    d = a.astype(int) - gray
    assert np.abs(d).max() == 1 and (d[:, 2:] != 0).mean() > 0.5  # ~2/3 move, unclipped
    assert a[:, 0].min() == 0 and a[:, 1].max() == 255  # clipped, no wrap-around


def test_dither_of_a_float_rgb_frame_moves_its_channels_together():
    """The panel feeds RGB frames (float in [0, 1], as the sequences give them): dithered to
    uint8 with one step per pixel in all three channels, the same steps as its grey image's."""
    gray = np.array([[0, 255, 128, 7]] * 50, np.uint8)
    rgb = np.repeat(gray[..., None], 3, axis=2).astype(np.float32) / 255.0
    a = dithered(rgb, np.random.default_rng(3))
    assert a.dtype == np.uint8 and a.shape == rgb.shape
    for c in range(3):
        assert np.array_equal(a[..., c], dithered(gray, np.random.default_rng(3)))
