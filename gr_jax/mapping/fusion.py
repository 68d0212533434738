"""`TSDFFusion`: the small stateful driver: a fixed device pool, eviction, incremental meshing."""

from __future__ import annotations

import dataclasses
import functools
import warnings

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from gr_jax.mapping import eviction
from gr_jax.mapping.blocks import check_reach
from gr_jax.mapping.extract import IncrementalMesh, to_trimesh
from gr_jax.mapping.integration import as_frame, step_donated
from gr_jax.mapping.volume import STATS, TSDFVolume, create_volume, from_blocks

EVICT = ("host", "drop", None)


@functools.partial(jax.jit, donate_argnums=0)
def _clean(volume: TSDFVolume) -> TSDFVolume:
    return dataclasses.replace(volume, dirty=jnp.zeros_like(volume.dirty))


def auto_touch_stride(K: np.ndarray, volume: TSDFVolume) -> int:
    """2 when a block at depth_max spans >= 4 pixels of the camera K (so rays 2 pixels apart
    reach it), else 1."""
    span = min(float(K[0, 0]), float(K[1, 1])) * volume.voxel_size * volume.block_size \
        / volume.depth_max
    return 2 if span >= 4.0 else 1


class TSDFFusion:
    """Fuse frames with `.integrate(depth, rgb, T_wc, K)`, mesh with `.extract_mesh()`.

    capacity_blocks: device pool slots (memory is fixed: capacity * block_size^3 * 20 bytes).
    When fewer than `headroom` slots (or twice the most new blocks a frame has added) are
    free, the blocks farthest from the camera leave the pool until `evict_fraction` of it (and
    at least twice that trigger) is free: evict="host" keeps them in host memory (merged
    back for meshing), "drop" discards them (counted in `.stats["evicted_dropped"]`), None never
    evicts: blocks that find no slot are counted in `.stats["overflow_blocks"]` and warned about.
    Other keyword arguments go to `create_volume`; touch_stride allocates blocks from every
    n-th pixel in each direction (the voxel update still reads every pixel). None (default):
    2 where a block at depth_max still spans >= 4 pixels (`auto_touch_stride`; rays 2 pixels
    apart then reach every block but grazing ones), else 1. At 320x240 with 2 cm voxels that
    is 2: on ground-truth depth of test/handheld, test/mav, test/fast and val/mav the
    F-score@5cm moved by at most 3e-4 (2739 against 2748 blocks on handheld) and integration
    ran 1.15-1.3x faster (bench_tsdf.py --compare-stride 1). The pool is updated in place
    (donated): `.volume` is the only live handle.
    """

    def __init__(self, voxel_size: float = 0.02, truncation: float | None = None, *,
                 capacity_blocks: int | None = None, evict: str | None = "host",
                 evict_fraction: float = 0.25, headroom: int | None = None,
                 touch_stride: int | None = None, **volume_kwargs) -> None:
        if touch_stride is not None and touch_stride < 1:
            raise ValueError(f"touch_stride: must be >= 1, got {touch_stride}")
        if evict not in EVICT:
            raise ValueError(f"evict: expected one of {EVICT}, got {evict!r}")
        if not 0 < evict_fraction <= 1:
            raise ValueError(f"evict_fraction: must be in (0, 1], got {evict_fraction}")
        if capacity_blocks is not None:
            if "capacity" in volume_kwargs:
                raise ValueError("capacity_blocks/capacity: give one of them")
            volume_kwargs["capacity"] = capacity_blocks
        self.volume: TSDFVolume = create_volume(voxel_size, truncation, **volume_kwargs)
        check_reach(self.volume)
        self.touch_stride = None if touch_stride is None else int(touch_stride)
        self.evict, self.evict_fraction = evict, float(evict_fraction)
        C = self.volume.capacity
        self.headroom = min(C // 16, 1024) if headroom is None else int(headroom)
        self.store = eviction.HostStore(max_weight=self.volume.max_weight)
        self.frames = 0
        self.evictions = 0
        self.evicted_dropped = 0
        self._lagged = None  # (n_free, stats) of the previous frame, copied to host async
        self._last_free, self._max_new = None, 0
        self._reported = np.zeros(len(STATS), np.int64)
        self._mesh = IncrementalMesh()
        self._pending: set[tuple[int, int, int]] = set()

    def integrate(self, depth, rgb, T_wc, K) -> None:
        """Fuse depth [H, W] and rgb [H, W, 3] seen from T_wc [4, 4] with K [3, 3] / Intrinsics."""
        depth, rgb, T_wc, K = as_frame(depth, rgb, T_wc, K)
        if self.touch_stride is None:  # fixed by the first frame's camera
            self.touch_stride = auto_touch_stride(np.asarray(K), self.volume)
        lagged = self._lagged
        self.volume, *counts = step_donated(self.volume, depth, rgb, T_wc, K,
                                            stride=self.touch_stride)
        self._snapshot(counts)
        self.frames += 1
        if lagged is not None:
            self._check(int(lagged[0]), np.asarray(lagged[1]), T_wc)

    def _snapshot(self, counts=None) -> None:
        """Copy the pool's scalars (n_free, stats; copies of the volume's own unless given) to
        host, to be read one frame late: no stall per frame."""
        self._lagged = tuple(counts) if counts is not None else (
            jnp.copy(self.volume.n_free), jnp.copy(self.volume.stats))
        for a in self._lagged:
            a.copy_to_host_async()

    def _check(self, n_free: int, stats: np.ndarray, T_wc) -> None:
        """Report new overflow counts; evict when the pool is nearly full."""
        new = stats - self._reported
        if np.any(new > 0):
            what = ", ".join(f"{STATS[i]} +{int(n)}" for i, n in enumerate(new) if n > 0)
            warnings.warn(f"TSDFFusion: blocks not fused ({what}); see .stats", stacklevel=3)
            self._reported = stats.astype(np.int64)
        # n_free is one frame old: leave room for two frames of the most new blocks seen.
        if self._last_free is not None:
            self._max_new = max(self._max_new, self._last_free - n_free)
        self._last_free = n_free
        C = self.volume.capacity
        # Capped so that a pool not much larger than a frame's blocks does not evict its map
        # every frame: beyond that, blocks that find no slot are counted (overflow).
        trigger = min(max(self.headroom, 2 * self._max_new), C // 4)
        if self.evict is not None and n_free < trigger:
            free = max(int(self.evict_fraction * C), min(2 * trigger, C // 2))
            self.evict_farthest(T_wc, int(self.volume.num_blocks) - (C - free))
            self._last_free = None

    def evict_farthest(self, T_wc, n: int) -> int:
        """Move the n blocks farthest from camera T_wc out of the pool; returns how many."""
        slots = eviction.farthest(self.volume, T_wc, n)
        if len(slots) == 0:
            return 0
        self.volume, coords, voxels = eviction.remove(self.volume, slots)
        self._snapshot()
        self.evictions += 1
        if self.evict == "host":
            self.store.add(coords, voxels)
        else:
            self.evicted_dropped += len(slots)
        # Pending blocks are remeshed (stored ones: they may be unmeshed or changed since) or,
        # dropped, lose their surface at the next extraction. A dropped block is remembered
        # only where it can alter the mesh extracted so far, so a long run that does not
        # extract keeps bounded memory with evict="drop" (host keys grow with the store).
        keep = slice(None) if self.evict == "host" else self._mesh.affected(coords)
        self._pending.update(map(tuple, coords[keep].tolist()))
        return len(slots)

    def _source(self) -> tuple[TSDFVolume, np.ndarray, np.ndarray]:
        """(volume holding every block, their coords [K, 3], slots [K] in it): the pool merged
        with the store."""
        v = self.volume
        used = np.flatnonzero(np.asarray(v.used))
        coords = np.asarray(v.block_coords)[used]
        if not len(self.store):
            return v, coords, used
        dev = np.asarray(v.voxels)[used]
        rows = self.store.rows(coords)
        both = rows >= 0
        dev[both] = eviction.merge(self.store.voxels[rows[both]], dev[both], v.max_weight)
        host_only = np.setdiff1d(np.arange(len(self.store)), rows[both])
        coords = np.concatenate([coords, self.store.coords[host_only]])
        voxels = np.concatenate([dev, self.store.voxels[host_only]])
        cap = 1 << int(np.ceil(np.log2(max(len(coords), 64))))
        src = from_blocks(v, coords, voxels, cap)
        return src, coords, np.arange(len(coords))

    def extract_mesh(self, *, full: bool = False) -> trimesh.Trimesh:
        """Mesh of the fused surface. Remeshes only blocks changed since the last call (and
        the blocks below them, whose cubes read them) unless full=True; same mesh either way."""
        src, coords, slots = self._source()
        dirty = np.flatnonzero(np.asarray(self.volume.dirty))
        changed = np.concatenate([np.asarray(self.volume.block_coords)[dirty],
                                  np.array(sorted(self._pending), np.int64).reshape(-1, 3)])
        mesh = self._mesh.update(src, coords, slots, changed, full=full)
        self.volume = _clean(self.volume)
        self._pending.clear()
        return to_trimesh(mesh, self.volume.origin, self.volume.voxel_size)

    @property
    def num_blocks(self) -> int:
        """Blocks in the device pool."""
        return int(self.volume.num_blocks)

    @property
    def stats(self) -> dict[str, int]:
        """Counters of what could not be fused, and of evictions."""
        out = dict(zip(STATS, np.asarray(self.volume.stats).tolist(), strict=True))
        return {**out, "evictions": self.evictions, "evicted_dropped": self.evicted_dropped,
                "host_blocks": len(self.store), "device_blocks": self.num_blocks}
