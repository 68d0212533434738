"""Edge-aware smoothness (paper Eq. 3) on mean-normalized inverse depth."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax.geometry.image import image_gradients
from gr_jax.geometry.warp import safe_depth, valid_depth


def smoothness_loss(depth: jax.Array, image: jax.Array) -> jax.Array:
    """|dx d*| e^{-|dx I|} + |dy d*| e^{-|dy I|}, d* = d / mean(d), d = 1/depth.

    depth [B, H, W], image [B, H, W, C]; invalid depth contributes no gradient pairs.
    """
    ok = valid_depth(depth)
    disp = jnp.where(ok, 1.0 / safe_depth(depth), 0.0)
    mean = jnp.sum(disp, (1, 2), keepdims=True) / jnp.maximum(jnp.sum(ok, (1, 2), keepdims=True), 1)
    d = (disp / jnp.maximum(mean, 1e-7))[..., None]
    ddx, ddy = image_gradients(d)
    idx, idy = image_gradients(image)
    mx = (ok[:, :, 1:] & ok[:, :, :-1]).astype(d.dtype)
    my = (ok[:, 1:, :] & ok[:, :-1, :]).astype(d.dtype)
    wx = jnp.exp(-jnp.abs(idx).mean(-1))
    wy = jnp.exp(-jnp.abs(idy).mean(-1))
    sx = jnp.sum(jnp.abs(ddx[..., 0]) * wx * mx) / jnp.maximum(jnp.sum(mx), 1.0)
    sy = jnp.sum(jnp.abs(ddy[..., 0]) * wy * my) / jnp.maximum(jnp.sum(my), 1.0)
    return sx + sy
