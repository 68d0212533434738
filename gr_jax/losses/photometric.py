"""Photometric loss (paper Eq. 2): alpha (1-SSIM)/2 + (1-alpha) L1, min over sources."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax.geometry.image import dssim
from gr_jax.geometry.warp import inverse_warp

BIG = 1e3  # stands in for "no valid source" inside the per-pixel minimum


def photometric_error(pred: jax.Array, target: jax.Array, alpha: float = 0.85) -> jax.Array:
    """pe(I_a, I_b) per pixel: [B, H, W, C] x2 -> [B, H, W]."""
    l1 = jnp.abs(pred - target).mean(-1)
    return alpha * dssim(pred, target).mean(-1) + (1.0 - alpha) * l1


def warped_errors(target, sources, depth, T_src_tgt, K, alpha=0.85):
    """Per-source photometric error maps [B, S, H, W] and validity [B, S, H, W].

    target [B, H, W, 3], sources [B, S, H, W, 3], depth [B, H, W], T_src_tgt [B, S, 4, 4].
    """
    def one(src, T):
        warped, valid = inverse_warp(src, depth, T, K)
        return photometric_error(warped, target, alpha), valid

    pe, valid = jax.vmap(one, in_axes=(1, 1), out_axes=1)(sources, T_src_tgt)
    return pe, valid


def masked_mean(x: jax.Array, mask: jax.Array) -> jax.Array:
    m = mask.astype(x.dtype)
    return jnp.sum(x * m) / jnp.maximum(jnp.sum(m), 1.0)


def photometric_loss(target, sources, depth, T_src_tgt, K, alpha: float = 0.85,
                     automask: bool = False, source_mask: jax.Array | None = None) -> jax.Array:
    """Mean over pixels of min_j pe(I_i, I_{j->i}); pixels with no valid source are left out.

    automask (Monodepth2): pixels where an unwarped source already matches better than every
    warped one (static scene, object moving with the camera) are left out too.
    source_mask [B, S]: False marks padding sources (a snippet with fewer real sources).
    """
    pe, valid = warped_errors(target, sources, depth, T_src_tgt, K, alpha)
    if source_mask is not None:
        valid = valid & source_mask[:, :, None, None]
    best = jnp.min(jnp.where(valid, pe, BIG), axis=1)
    keep = jnp.any(valid, axis=1)
    if automask:
        identity = jax.vmap(lambda s: photometric_error(s, target, alpha), 1, 1)(sources)
        if source_mask is not None:
            identity = jnp.where(source_mask[:, :, None, None], identity, BIG)
        keep = keep & (best < jnp.min(identity, axis=1))
    return masked_mean(best, keep)
