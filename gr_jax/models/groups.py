"""Parameter groups (`encoder` / `decoder`) and freezing them with `optax.multi_transform`."""

from __future__ import annotations

from collections.abc import Iterable

import jax
import optax

GROUPS = ("encoder", "decoder")


def param_group_labels(params) -> dict:
    """params {'encoder': ..., 'decoder': ...} -> the same pytree with each leaf its group name.

    A tree wrapped as {'params': {...}} (flax variables) is labelled inside the wrapper.
    """
    if set(params) == {"params"}:
        return {"params": param_group_labels(params["params"])}
    unknown = set(params) - set(GROUPS)
    if unknown:
        raise ValueError(f"params: top-level keys must be in {GROUPS}, got {sorted(params)}")
    return {k: jax.tree.map(lambda _, k=k: k, v) for k, v in params.items()}


def freeze(optimizer: optax.GradientTransformation, params, groups: str | Iterable[str],
           labels=None) -> optax.GradientTransformation:
    """`optimizer` on every group except `groups`, whose updates are exactly zero.

    labels: pytree of group names matching params (a plugged-in model's `param_groups`);
    defaults to `param_group_labels(params)`.
    """
    labels = param_group_labels(params) if labels is None else labels
    names = set(jax.tree.leaves(labels))
    frozen = {groups} if isinstance(groups, str) else set(groups)
    if frozen - names:
        raise ValueError(f"groups: {sorted(frozen - names)} not among {sorted(names)}")
    # sorted: set order follows PYTHONHASHSEED and would change the HLO (and its cache key)
    transforms = {g: optax.set_to_zero() if g in frozen else optimizer for g in sorted(names)}
    return optax.multi_transform(transforms, labels)
