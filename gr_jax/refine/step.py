"""The jitted refinement step: `train_step(state, batch) -> (state, metrics)`."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import jax
import jax.numpy as jnp
import numpy as np
import optax

from gr_jax.geometry.poses import invert
from gr_jax.losses.registry import LossConfig, LossInputs, total_loss
from gr_jax.models.compile import conv_jit
from gr_jax.models.groups import freeze


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class RefineState:
    params: Any
    opt_state: Any
    step: jax.Array


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class SnippetBatch:
    """One snippet at network resolution; frame 0 is the target, 1..S the sources.

    images [1+S, h, w, 3]; T_wc [1+S, 4, 4]; source_mask [S]; K [3, 3];
    mp_uv [N, 2], mp_depth [N], mp_mask [N]: map points of the target.
    """

    images: jax.Array
    T_wc: jax.Array
    source_mask: jax.Array
    K: jax.Array
    mp_uv: jax.Array
    mp_depth: jax.Array
    mp_mask: jax.Array


def make_batch(target, sources: list, n_sources: int, K) -> SnippetBatch:
    """Host-side: frames (with .image, .T_wc, .mp_uv, .mp_depth, .mp_mask) -> a padded batch.

    Missing sources are padded with copies of the target and masked, so the step compiles once.
    """
    if not 1 <= len(sources) <= n_sources:
        raise ValueError(f"sources: expected 1..{n_sources}, got {len(sources)}")
    pad = [target] * (n_sources - len(sources))
    frames = [target, *sources, *pad]
    return SnippetBatch(
        images=jnp.asarray(np.stack([f.image for f in frames]), jnp.float32),
        T_wc=jnp.asarray(np.stack([f.T_wc for f in frames]), jnp.float32),
        source_mask=jnp.asarray([True] * len(sources) + [False] * len(pad)),
        K=jnp.asarray(K, jnp.float32),
        mp_uv=jnp.asarray(target.mp_uv, jnp.float32),
        mp_depth=jnp.asarray(target.mp_depth, jnp.float32),
        mp_mask=jnp.asarray(target.mp_mask),
    )


def snippet_loss(params, apply_fn: Callable, batch: SnippetBatch, cfg: LossConfig):
    """Predict depth for every snippet frame and evaluate the configured loss (Eq. 7)."""
    depth = apply_fn(params, batch.images)
    T_src_tgt = invert(batch.T_wc[1:]) @ batch.T_wc[0]
    x = LossInputs(
        target=batch.images[:1], sources=batch.images[None, 1:], depth=depth[:1],
        source_depths=depth[None, 1:], T_src_tgt=T_src_tgt[None], K=batch.K,
        mp_uv=batch.mp_uv[None], mp_depth=batch.mp_depth[None], mp_mask=batch.mp_mask[None],
        source_mask=batch.source_mask[None])
    return total_loss(x, cfg)


def make_optimizer(lr: float, params, frozen: tuple[str, ...] = (), labels=None):
    """Adam on the trainable groups; frozen groups get exactly zero updates."""
    opt = optax.adam(lr)
    return freeze(opt, params, frozen, labels) if frozen else opt


def init_state(params, optimizer: optax.GradientTransformation) -> RefineState:
    return RefineState(params, optimizer.init(params), jnp.zeros((), jnp.int32))


def make_train_step(apply_fn: Callable, optimizer: optax.GradientTransformation,
                    cfg: LossConfig) -> Callable[[RefineState, SnippetBatch], tuple]:
    """One Adam step on one snippet; jitted, compiled once per snippet shape."""
    def train_step(state: RefineState, batch: SnippetBatch):
        (loss, terms), grads = jax.value_and_grad(snippet_loss, has_aux=True)(
            state.params, apply_fn, batch, cfg)
        updates, opt_state = optimizer.update(grads, state.opt_state, state.params)
        params = optax.apply_updates(state.params, updates)
        metrics = {"loss": loss, **terms, "grad_norm": optax.tree.norm(grads)}
        return RefineState(params, opt_state, state.step + 1), metrics

    return conv_jit(train_step)
