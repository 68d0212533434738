"""Supervised depth losses for pretraining: scale-invariant log, L1 on log depth, and multi-scale
gradient matching (MiDaS), all over the valid ground-truth mask (gt 0 / non-finite is invalid).

pred, gt: [B, H, W] metres; pred > 0 everywhere (the network's output range guarantees it).
"""

from __future__ import annotations

import jax
import jax.numpy as jnp


def valid_mask(gt: jax.Array, max_depth: float) -> jax.Array:
    """[B, H, W] float mask of finite ground truth in (0, max_depth]."""
    return (jnp.isfinite(gt) & (gt > 0) & (gt <= max_depth)).astype(jnp.float32)


def log_residual(pred: jax.Array, gt: jax.Array, mask: jax.Array) -> jax.Array:
    """log(pred) - log(gt) where valid, 0 elsewhere (no NaN, no inf gradient)."""
    gt_safe = jnp.where(mask > 0, gt, 1.0)
    return jnp.where(mask > 0, jnp.log(pred) - jnp.log(gt_safe), 0.0)


def silog_loss(d: jax.Array, mask: jax.Array, lam: float = 0.85) -> jax.Array:
    """Eigen's scale-invariant log loss mean(d^2) - lam mean(d)^2 per image, batch mean."""
    n = jnp.sum(mask, axis=(1, 2))
    n_safe = jnp.maximum(n, 1.0)
    mean_d = jnp.sum(d * mask, axis=(1, 2)) / n_safe
    mean_d2 = jnp.sum(d * d * mask, axis=(1, 2)) / n_safe
    per_image = mean_d2 - lam * mean_d**2
    has = (n > 0).astype(jnp.float32)
    return jnp.sum(per_image * has) / jnp.maximum(jnp.sum(has), 1.0)


def log_l1_loss(d: jax.Array, mask: jax.Array) -> jax.Array:
    """Mean |log pred - log gt| over valid pixels of the batch."""
    return jnp.sum(jnp.abs(d) * mask) / jnp.maximum(jnp.sum(mask), 1.0)


def gradient_matching_loss(d: jax.Array, mask: jax.Array, scales: int = 4) -> jax.Array:
    """MiDaS gradient matching on the log residual: sum over scales of mean |grad d|.

    Scale k subsamples every 2^k-th pixel; a gradient counts where both pixels are valid.
    """
    total = 0.0
    for k in range(scales):
        s = 2**k
        dk, mk = d[:, ::s, ::s], mask[:, ::s, ::s]
        gx = jnp.abs(dk[:, :, 1:] - dk[:, :, :-1]) * mk[:, :, 1:] * mk[:, :, :-1]
        gy = jnp.abs(dk[:, 1:] - dk[:, :-1]) * mk[:, 1:] * mk[:, :-1]
        total = total + (jnp.sum(gx) + jnp.sum(gy)) / jnp.maximum(jnp.sum(mk), 1.0)
    return total


def pretrain_loss(pred: jax.Array, gt: jax.Array, *, max_depth: float, silog_weight: float,
                  l1_log_weight: float, grad_weight: float, silog_lambda: float,
                  grad_scales: int) -> tuple[jax.Array, dict[str, jax.Array]]:
    """Weighted sum of the three terms; returns (loss, {term: value})."""
    mask = valid_mask(gt, max_depth)
    d = log_residual(pred, gt, mask)
    parts = {
        "silog": silog_loss(d, mask, silog_lambda),
        "l1_log": log_l1_loss(d, mask),
        "grad": gradient_matching_loss(d, mask, grad_scales),
    }
    loss = (silog_weight * parts["silog"] + l1_log_weight * parts["l1_log"]
            + grad_weight * parts["grad"])
    return loss, parts
