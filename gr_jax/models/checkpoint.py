"""Checkpoints with `flax.serialization` (msgpack): parameters and resumable training state."""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

import flax.serialization
import flax.struct
import jax


@flax.struct.dataclass
class TrainState:
    """What pretraining resumes from: params, optimizer state, step, RNG key (uint32[2])."""

    params: Any
    opt_state: Any
    step: jax.Array
    rng: jax.Array


def save(path: str | os.PathLike, tree) -> Path:
    """Write a pytree as msgpack atomically (temp file + rename); returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    data = flax.serialization.to_bytes(jax.device_get(tree))
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)
    return path


def load(path: str | os.PathLike, target=None):
    """Read a msgpack pytree; with `target` (arrays or jax.ShapeDtypeStruct leaves, e.g. a
    TrainState) restore into its structure, checking every leaf's shape."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"checkpoint {path} does not exist")
    data = path.read_bytes()
    try:
        if target is None:
            return flax.serialization.msgpack_restore(data)
        tree = flax.serialization.from_bytes(target, data)
    except (ValueError, KeyError, TypeError) as e:
        raise ValueError(f"checkpoint {path}: cannot restore ({e})") from e
    for (where, want), got in zip(jax.tree_util.tree_leaves_with_path(target),
                                  jax.tree.leaves(tree), strict=True):
        if hasattr(want, "shape") and tuple(want.shape) != tuple(getattr(got, "shape", ())):
            raise ValueError(f"checkpoint {path}: {jax.tree_util.keystr(where)} has shape "
                             f"{getattr(got, 'shape', ())}, expected {tuple(want.shape)}")
    return tree
