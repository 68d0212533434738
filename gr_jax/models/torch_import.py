"""Import path for PyTorch depth networks: a state_dict -> the params pytree of a Flax
`DepthNetwork`, leaf by leaf, with every key and shape checked.

How to bring a PyTorch model (DPT, Monodepth2, your own) into gr_jax:

1. Write its architecture in Flax (linen) with parameters under `encoder` / `decoder`, convs
   padded explicitly as in PyTorch (`padding=((p, p), (p, p))`; Flax's 'SAME' pads stride-2
   convs asymmetrically), norms with PyTorch's eps (GroupNorm / LayerNorm 1e-5), and the same
   channel orders wherever tensors are reshaped; wrap it as a `DepthNetwork` (see
   `gr_jax.models.depth_model`), folding input normalisation and the output -> metric depth
   conversion into `apply`.
2. Give a `rename(flax module path) -> torch module name` function (how the two name their
   submodules); `base_rename` is the one for `BaseDepthNet` / `torch_reference.TorchBaseDepthNet`.
3. `params = from_torch_state_dict(network, torch_model.state_dict(), rename)`, then
   `DepthModel(network, params).save("my_model")` writes a .msgpack + manifest that
   `DepthModel.load` (and `refine`) read like the shipped models.

Leaf conventions: conv `weight` [O, I, kh, kw] -> `kernel` [kh, kw, I, O]; linear `weight`
[O, I] -> `kernel` [I, O]; norm `weight` -> `scale`; `bias` -> `bias`. Buffers such as
BatchNorm running statistics map to a Flax `batch_stats` collection, which this converter does
not cover (the gr_jax networks use GroupNorm); fold BatchNorm into the preceding conv first.
The equivalence is tested on `BaseDepthNet` with random weights (tests/models/test_torch_import.py).
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping
from typing import Any

import jax
import numpy as np

LEAF_NAMES = {"kernel": "weight", "scale": "weight", "bias": "bias"}


def base_rename(path: tuple[str, ...]) -> str:
    """Flax module path of BaseDepthNet -> PyTorch module name of TorchBaseDepthNet:
    ('encoder', 'stage1_0', 'Conv_1') -> 'encoder.stage1_0.conv1', GroupNorm_k -> norm{k}."""
    parts = []
    for p in path:
        p = re.sub(r"^Conv_(\d+)$", r"conv\1", p)
        parts.append(re.sub(r"^GroupNorm_(\d+)$", r"norm\1", p))
    return ".".join(parts)


def _to_numpy(x: Any) -> np.ndarray:
    if hasattr(x, "detach"):  # torch.Tensor, without importing torch here
        x = x.detach().cpu().numpy()
    return np.asarray(x, np.float32)


def convert_leaf(leaf: str, value: np.ndarray, shape: tuple[int, ...]) -> np.ndarray:
    """One PyTorch tensor -> the Flax leaf `leaf` of the expected `shape`."""
    if leaf == "kernel":
        if value.ndim == 4:  # conv [O, I, kh, kw] -> [kh, kw, I, O]
            value = value.transpose(2, 3, 1, 0)
        elif value.ndim == 2:  # linear [O, I] -> [I, O]
            value = value.T
    if tuple(value.shape) != tuple(shape):
        raise ValueError(f"{leaf}: converted shape {value.shape} != expected {tuple(shape)}")
    return np.ascontiguousarray(value, np.float32)


def from_torch_state_dict(network, state_dict: Mapping[str, Any],
                          rename: Callable[[tuple[str, ...]], str] = base_rename,
                          strict: bool = True):
    """A PyTorch state_dict -> params for `network` (a FlaxDepthNetwork or anything with
    `param_shapes()`), same pytree structure as `network.init`'s.

    strict: every state_dict entry must be used (missing ones are always an error)."""
    template = network.param_shapes()
    used = set()

    def convert(path, spec):
        keys = tuple(getattr(k, "key", str(k)) for k in path)
        name = f"{rename(keys[:-1])}.{LEAF_NAMES[keys[-1]]}"
        if name not in state_dict:
            raise KeyError(f"state_dict: no {name!r} for Flax param {'/'.join(keys)}")
        used.add(name)
        try:
            return convert_leaf(keys[-1], _to_numpy(state_dict[name]), spec.shape)
        except ValueError as e:
            raise ValueError(f"state_dict[{name!r}] -> {'/'.join(keys)}: {e}") from e

    params = jax.tree_util.tree_map_with_path(convert, template)
    unused = sorted(set(state_dict) - used)
    if strict and unused:
        raise ValueError(f"state_dict: entries without a Flax param: {unused[:8]}"
                         f"{' ...' if len(unused) > 8 else ''}")
    return params
