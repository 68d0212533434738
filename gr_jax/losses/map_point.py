"""Map-point loss (paper Eq. 4): mean |D_i(x_n) - D^slam_{i,n}| over filtered map points."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax.geometry.warp import bilinear_sample, safe_depth, valid_depth


def map_point_loss(depth: jax.Array, uv: jax.Array, slam_depth: jax.Array,
                   mask: jax.Array) -> jax.Array:
    """depth [B, H, W]; uv [B, N, 2] pixels; slam_depth [B, N]; mask [B, N] (padding = False).

    Points whose bilinear footprint touches invalid predicted depth are left out.
    """
    stacked = jnp.stack([safe_depth(depth), valid_depth(depth).astype(depth.dtype)], -1)
    sampled, inside = jax.vmap(bilinear_sample)(stacked, uv)
    ok = mask & inside & (sampled[..., 1] > 1.0 - 1e-4) & valid_depth(slam_depth)
    err = jnp.where(ok, jnp.abs(sampled[..., 0] - jnp.where(ok, slam_depth, 0.0)), 0.0)
    return jnp.sum(err) / jnp.maximum(jnp.sum(ok), 1)
