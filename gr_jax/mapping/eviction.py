"""Bounded memory: move the blocks farthest from the camera out of the fixed device pool.

`farthest(volume, T_wc, n)` picks the n used slots whose block centres are farthest from the
camera; `remove(volume, slots)` frees them (their voxels reset to empty, the hash table rebuilt
from the slots still in use). Kept blocks are not touched, so their fused values are exactly
what they would have been without eviction. `HostStore` keeps evicted blocks in host memory; a
block evicted and later observed again on device is merged with its stored copy by weight
(the fused average of two disjoint sets of observations).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.mapping import hashing
from gr_jax.mapping.volume import STATS, TSDFVolume


@jax.jit
def _distances(volume: TSDFVolume, T_wc) -> jax.Array:
    """[C] squared distance (voxels^2) from the camera to each used block centre (-1 = free)."""
    B = volume.block_size
    cam = (T_wc[:3, 3] - jnp.asarray(volume.origin, jnp.float32)) / volume.voxel_size
    centre = volume.block_coords.astype(jnp.float32) * B + (B - 1) / 2
    d2 = jnp.sum((centre - cam) ** 2, -1)
    return jnp.where(volume.used, d2, -1.0)


def farthest(volume: TSDFVolume, T_wc, n: int) -> np.ndarray:
    """Slots [min(n, used)] of the used blocks farthest from camera T_wc [4, 4]."""
    d2 = np.asarray(_distances(volume, jnp.asarray(T_wc, jnp.float32)))
    n = min(int(n), int(np.sum(d2 >= 0)))
    if n <= 0:
        return np.zeros(0, np.int64)
    # Ties broken by slot so the choice is deterministic.
    return np.lexsort((np.arange(len(d2)), -d2))[:n]


@functools.partial(jax.jit, donate_argnums=0)
def _remove(volume: TSDFVolume, gone: jax.Array) -> TSDFVolume:
    C = volume.capacity
    slots = jnp.where(gone, jnp.arange(C), C)
    empty = jnp.zeros(volume.voxels.shape[1:], jnp.float32).at[0].set(1.0)
    voxels = volume.voxels.at[slots].set(empty, mode="drop")
    used = volume.used & ~gone
    table, placed = hashing.build(volume.block_coords, used, volume.table.shape[0])
    # Free slots first (in slot order), so the top of the stack is the highest free slot.
    free = jnp.argsort(used, stable=True).astype(jnp.int32)
    lost = jnp.sum(used & ~placed).astype(jnp.int32)
    stats = volume.stats.at[STATS.index("hash_failures")].add(lost)
    return dataclasses.replace(volume, voxels=voxels, used=used & placed,
                               dirty=volume.dirty & ~gone, table=table, free=free,
                               n_free=C - jnp.sum(used & placed).astype(jnp.int32), stats=stats)


def remove(volume: TSDFVolume, slots: np.ndarray):
    """(volume without the blocks at slots, their coords [E, 3] and voxels [E, 5, B^3] numpy).

    Consumes (donates) the input volume.
    """
    slots = np.asarray(slots, np.int64)
    # Host-side gathers: a device gather of len(slots) rows compiled anew for every eviction
    # size (time, and executables piling up in memory over a long run).
    coords = np.asarray(volume.block_coords)[slots]
    voxels = np.asarray(volume.voxels)[slots]
    gone = np.zeros(volume.capacity, bool)
    gone[slots] = True
    return _remove(volume, jnp.asarray(gone)), coords, voxels


def merge(a: np.ndarray, b: np.ndarray, max_weight: float) -> np.ndarray:
    """Blocks [..., 5, V] fused from two disjoint sets of observations, weighted by weight."""
    wa, wb = a[..., 1:2, :], b[..., 1:2, :]
    w = wa + wb
    mean = np.where(w > 0, (a * wa + b * wb) / np.where(w > 0, w, 1.0), a)
    mean[..., 1, :] = np.minimum(w[..., 0, :], max_weight)
    return mean.astype(np.float32)


class HostStore:
    """Evicted blocks in host memory: coords [E, 3] int32 and voxels [E, 5, B^3] float32."""

    def __init__(self, max_weight: float = 64.0) -> None:
        self.max_weight = max_weight
        self.row: dict[tuple[int, int, int], int] = {}
        self._coords = np.zeros((0, 3), np.int32)
        self._voxels: np.ndarray | None = None

    def __len__(self) -> int:
        return len(self.row)

    @property
    def coords(self) -> np.ndarray:
        return self._coords[: len(self)]

    @property
    def voxels(self) -> np.ndarray:
        return self._voxels[: len(self)]

    def rows(self, coords: np.ndarray) -> np.ndarray:
        """[M] row of each block coords [M, 3] in the store (-1 = absent)."""
        return np.array([self.row.get(c, -1) for c in map(tuple, coords.tolist())], np.int64)

    def add(self, coords: np.ndarray, voxels: np.ndarray) -> None:
        """Store blocks coords [E, 3] with voxels [E, 5, V], merging with stored copies."""
        rows = self.rows(coords)
        old = rows >= 0
        if old.any():
            self._voxels[rows[old]] = merge(self._voxels[rows[old]], voxels[old],
                                            self.max_weight)
        new = np.flatnonzero(~old)
        n, k = len(self), len(new)
        if self._voxels is None or n + k > len(self._voxels):  # amortised doubling
            cap = max(1024, 2 * (n + k))
            vox = np.zeros((cap,) + voxels.shape[1:], np.float32)
            crd = np.zeros((cap, 3), np.int32)
            if self._voxels is not None:
                vox[:n], crd[:n] = self._voxels[:n], self._coords[:n]
            self._voxels, self._coords = vox, crd
        self._voxels[n:n + k] = voxels[new]
        self._coords[n:n + k] = coords[new]
        self.row.update(zip(map(tuple, coords[new].tolist()), range(n, n + k), strict=True))

    def nbytes(self) -> int:
        return 0 if self._voxels is None else int(self.voxels.nbytes)
