"""Argument checks that run before jit, so bad input fails with a clear ValueError."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def shape_of(x) -> tuple[int, ...]:
    return tuple(np.shape(x))


def check_rank(name: str, x, ranks: Sequence[int]) -> tuple[int, ...]:
    """Raise ValueError unless `x` has one of the given ranks; return its shape."""
    s = shape_of(x)
    if len(s) not in ranks:
        raise ValueError(f"{name}: expected rank in {tuple(ranks)}, got shape {s}")
    return s


def check_trailing(name: str, x, trailing: tuple[int, ...]) -> tuple[int, ...]:
    """Raise ValueError unless the last dims of `x` equal `trailing`."""
    s = shape_of(x)
    if len(s) < len(trailing) or s[len(s) - len(trailing):] != trailing:
        raise ValueError(f"{name}: expected shape [..., {', '.join(map(str, trailing))}], got {s}")
    return s


def check_float(name: str, x) -> None:
    """Raise ValueError unless `x` has a floating dtype."""
    dtype = x.dtype if hasattr(x, "dtype") else np.asarray(x).dtype
    if not np.issubdtype(dtype, np.floating):
        raise ValueError(f"{name}: expected a floating dtype, got {dtype}")


def check_same(names: tuple[str, str], a: tuple[int, ...], b: tuple[int, ...]) -> None:
    """Raise ValueError unless two shapes (or shape parts) agree."""
    if tuple(a) != tuple(b):
        raise ValueError(f"{names[0]} {tuple(a)} and {names[1]} {tuple(b)} must match")
