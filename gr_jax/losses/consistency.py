"""Occlusion-aware depth consistency (paper Eqs. 5-6): min_j |1 - D~_i^{(j)} / D_i|."""

from __future__ import annotations

import jax
import jax.numpy as jnp

from gr_jax.geometry.warp import safe_depth, transform_depth
from gr_jax.losses.photometric import BIG, masked_mean


def consistency_errors(depth, source_depths, T_src_tgt, K):
    """Per-source |1 - D~/D| maps [B, S, H, W] and validity; source_depths [B, S, H, W]."""
    def one(d_src, T):
        d_tilde, valid = transform_depth(d_src, depth, T, K)
        return jnp.abs(1.0 - d_tilde / safe_depth(depth)), valid

    return jax.vmap(one, in_axes=(1, 1), out_axes=1)(source_depths, T_src_tgt)


def depth_consistency_loss(depth, source_depths, T_src_tgt, K, reduce: str = "min",
                           source_mask: jax.Array | None = None) -> jax.Array:
    """reduce='min' is the paper's per-pixel minimum (Eq. 6); 'mean' averages the sources.

    source_mask [B, S]: False marks padding sources.
    """
    err, valid = consistency_errors(depth, source_depths, T_src_tgt, K)
    if source_mask is not None:
        valid = valid & source_mask[:, :, None, None]
    if reduce == "min":
        return masked_mean(jnp.min(jnp.where(valid, err, BIG), axis=1), jnp.any(valid, axis=1))
    if reduce == "mean":
        return masked_mean(err, valid)
    raise ValueError(f"reduce: expected 'min' or 'mean', got {reduce!r}")
