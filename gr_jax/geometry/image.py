"""Image ops: SSIM (Monodepth2's), gradients, RGB -> gray, resize with intrinsics."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax._checks import check_rank, check_same
from gr_jax.geometry.camera import Intrinsics, rescale

SSIM_C1 = 0.01**2
SSIM_C2 = 0.03**2


def _avg_pool3(x: jax.Array) -> jax.Array:
    """3x3 mean over H, W of [B, H, W, C] with reflection padding (same size out)."""
    xp = jnp.pad(x, ((0, 0), (1, 1), (1, 1), (0, 0)), mode="reflect")
    s = jax.lax.reduce_window(xp, 0.0, jax.lax.add, (1, 3, 3, 1), (1, 1, 1, 1), "VALID")
    return s / 9.0


def ssim(x: jax.Array, y: jax.Array) -> jax.Array:
    """SSIM index map [B, H, W, C] of images [B, H, W, C] (3x3 window, reflection padding)."""
    check_rank("x", x, (4,))
    check_same(("x", "y"), x.shape, y.shape)
    mu_x, mu_y = _avg_pool3(x), _avg_pool3(y)
    sigma_x = _avg_pool3(x * x) - mu_x**2
    sigma_y = _avg_pool3(y * y) - mu_y**2
    sigma_xy = _avg_pool3(x * y) - mu_x * mu_y
    num = (2 * mu_x * mu_y + SSIM_C1) * (2 * sigma_xy + SSIM_C2)
    den = (mu_x**2 + mu_y**2 + SSIM_C1) * (sigma_x + sigma_y + SSIM_C2)
    return num / den


def dssim(x: jax.Array, y: jax.Array) -> jax.Array:
    """Structural dissimilarity clip((1 - SSIM) / 2, 0, 1), [B, H, W, C]."""
    return jnp.clip((1.0 - ssim(x, y)) / 2.0, 0.0, 1.0)


def image_gradients(img: jax.Array) -> tuple[jax.Array, jax.Array]:
    """Forward differences of [..., H, W, C]: (dx [..., H, W-1, C], dy [..., H-1, W, C])."""
    dx = img[..., :, 1:, :] - img[..., :, :-1, :]
    dy = img[..., 1:, :, :] - img[..., :-1, :, :]
    return dx, dy


def rgb_to_gray(img: jax.Array) -> jax.Array:
    """[..., H, W, 3] RGB -> [..., H, W] luma (ITU-R BT.601 weights, as OpenCV)."""
    if img.shape[-1] != 3:
        raise ValueError(f"img: expected [..., H, W, 3], got {tuple(img.shape)}")
    return img @ jnp.array([0.299, 0.587, 0.114], img.dtype)


def resize(images: jax.Array, new_size: tuple[int, int], intrinsics: Intrinsics | None = None,
           method: str = "linear") -> tuple[jax.Array, Intrinsics | None]:
    """Resize [B, H, W, C] to new_size = (width, height); returns (images, rescaled intrinsics).

    Half-pixel-centre sampling (antialiased when shrinking), matching `camera.rescale`.
    """
    check_rank("images", images, (4,))
    B, _, _, C = images.shape
    w2, h2 = int(new_size[0]), int(new_size[1])
    out = jax.image.resize(images, (B, h2, w2, C), method=method, antialias=True)
    return out, None if intrinsics is None else rescale(intrinsics, (w2, h2))
