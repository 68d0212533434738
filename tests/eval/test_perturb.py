"""Seeded perturbations of frames (gr_jax.eval.perturb): dither and another camera."""

import numpy as np
import pytest

from gr_jax.eval.perturb import OtherCamera, dithered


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


def test_other_camera_is_seeded_and_keeps_shape_and_dtype():
    rgb = np.random.default_rng(0).uniform(0, 1, (24, 32, 3)).astype(np.float32)
    a, b, c = OtherCamera(5), OtherCamera(5), OtherCamera(6)
    fa = [a(rgb) for _ in range(3)]
    fb = [b(rgb) for _ in range(3)]
    assert all(np.array_equal(x, y) for x, y in zip(fa, fb, strict=True))
    assert fa[0].dtype == np.uint8 and fa[0].shape == rgb.shape
    assert not np.array_equal(fa[0], c(rgb))
    gray = (rgb[..., 0] * 255).astype(np.uint8)
    assert OtherCamera(5)(gray).shape == gray.shape


def test_other_camera_darkens_the_corners_and_its_gain_wanders_within_bounds():
    """Without noise and gamma, a flat grey frame keeps its centre at the gain and falls to
    (1 - vignette) x the gain at the corners; the gain moves each frame, within +-gain_max."""
    flat = np.full((41, 61), 128, np.uint8)
    cam = OtherCamera(1, gamma_max=1.0, vignette=0.4, gain_step=0.05, gain_max=0.1, noise=0.0)
    gains = []
    for _ in range(200):
        out = cam(flat).astype(float)
        g = np.exp(cam.log_gain)
        gains.append(g)
        centre = 128 * g
        # rounding, plus float32's relative 2^-23 on values below 255
        assert abs(out[20, 30] - min(centre, 255)) <= 0.5 + 1e-3
        assert abs(out[0, 0] - min(128 * (1 - cam.vignette) * g, 255)) <= 0.5 + 1e-3
    assert 0.2 <= cam.vignette <= 0.4
    assert np.ptp(np.log(gains)) > 0.05 and np.abs(np.log(gains)).max() <= 0.1 + 1e-12


def test_other_camera_read_noise_has_its_sigma():
    flat = np.full((200, 200), 100, np.uint8)
    cam = OtherCamera(2, gamma_max=1.0, vignette=0.0, gain_step=0.0, noise=3.0)
    out = cam(flat).astype(float)
    # rounding adds 1/12 to the variance; 40000 samples put the std within a few percent
    assert abs(out.std() - np.sqrt(9 + 1 / 12)) < 0.15 and abs(out.mean() - 100) < 0.1


def test_other_camera_rejects_bad_settings():
    with pytest.raises(ValueError, match="OtherCamera"):
        OtherCamera(1, vignette=1.0)
    with pytest.raises(ValueError, match="OtherCamera"):
        OtherCamera(1, gamma_max=0.5)
