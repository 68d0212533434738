"""Loss registry: terms by name, total L = sum_k lambda_k L_k from config (paper Eq. 7).

A term is a function `(inputs: LossInputs, cfg: LossConfig) -> scalar`; register a new one with
`@register_loss("name")` and give it a weight in the config. Dropping a term = weight 0 or
leaving it out of `weights`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping

import jax
import jax.numpy as jnp

from gr_jax.losses.consistency import depth_consistency_loss
from gr_jax.losses.map_point import map_point_loss
from gr_jax.losses.photometric import photometric_loss
from gr_jax.losses.smoothness import smoothness_loss

PAPER_WEIGHTS = {"photometric": 1.0, "smoothness": 1e-4, "map_point": 5e-2, "consistency": 1e-1}


@jax.tree_util.register_dataclass
@dataclasses.dataclass(frozen=True)
class LossInputs:
    """One batch of snippets: target i, sources j in A_i (S of them), map points of i.

    target [B, H, W, 3]; sources [B, S, H, W, 3]; depth [B, H, W] (of the target);
    source_depths [B, S, H, W]; T_src_tgt [B, S, 4, 4]; K [3, 3];
    mp_uv [B, N, 2]; mp_depth [B, N]; mp_mask [B, N] (padding False);
    source_mask [B, S] or None (False marks padding sources).
    """

    target: jax.Array
    sources: jax.Array
    depth: jax.Array
    source_depths: jax.Array
    T_src_tgt: jax.Array
    K: jax.Array
    mp_uv: jax.Array
    mp_depth: jax.Array
    mp_mask: jax.Array
    source_mask: jax.Array | None = None


@dataclasses.dataclass(frozen=True)
class LossConfig:
    """Static (hashable) loss configuration; `weights` is a tuple of (name, lambda) pairs."""

    weights: tuple[tuple[str, float], ...] = tuple(PAPER_WEIGHTS.items())
    alpha: float = 0.85
    automask: bool = False
    consistency_reduce: str = "min"

    @classmethod
    def from_dict(cls, d: Mapping) -> LossConfig:
        d = dict(d)
        if "weights" in d:
            w = d["weights"]
            unknown = set(w) - set(LOSSES)
            if unknown:
                raise ValueError(f"losses.weights: unknown terms {sorted(unknown)}; "
                                 f"registered: {sorted(LOSSES)}")
            d["weights"] = tuple((k, float(v)) for k, v in w.items())
        return cls(**d)


LossFn = Callable[[LossInputs, LossConfig], jax.Array]
LOSSES: dict[str, LossFn] = {}


def register_loss(name: str) -> Callable[[LossFn], LossFn]:
    def deco(fn: LossFn) -> LossFn:
        LOSSES[name] = fn
        return fn
    return deco


@register_loss("photometric")
def _photometric(x: LossInputs, cfg: LossConfig) -> jax.Array:
    return photometric_loss(x.target, x.sources, x.depth, x.T_src_tgt, x.K, cfg.alpha,
                            cfg.automask, x.source_mask)


@register_loss("smoothness")
def _smoothness(x: LossInputs, cfg: LossConfig) -> jax.Array:
    return smoothness_loss(x.depth, x.target)


@register_loss("map_point")
def _map_point(x: LossInputs, cfg: LossConfig) -> jax.Array:
    return map_point_loss(x.depth, x.mp_uv, x.mp_depth, x.mp_mask)


@register_loss("consistency")
def _consistency(x: LossInputs, cfg: LossConfig) -> jax.Array:
    return depth_consistency_loss(x.depth, x.source_depths, x.T_src_tgt, x.K,
                                  cfg.consistency_reduce, x.source_mask)


def total_loss(inputs: LossInputs, cfg: LossConfig) -> tuple[jax.Array, dict[str, jax.Array]]:
    """(sum_k lambda_k L_k, {name: L_k}) over the terms with non-zero weight."""
    terms = {}
    total = jnp.zeros((), inputs.depth.dtype)
    for name, w in cfg.weights:
        if w == 0.0:
            continue
        if name not in LOSSES:
            raise ValueError(f"loss term {name!r} is not registered ({sorted(LOSSES)})")
        terms[name] = LOSSES[name](inputs, cfg)
        total = total + w * terms[name]
    return total, terms
