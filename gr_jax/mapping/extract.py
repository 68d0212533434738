"""Mesh extraction: vectorised marching cubes on the TSDF zero level, per block, and export.

A cube is meshed only if all eight corner voxels were observed (weight > 0). Block b owns the
cubes whose lowest corner is one of its voxels; they read the first voxel layer of b's upper
neighbours. A jitted kernel gathers each block's (B+1)^3 corners (neighbours found in the
device hash table) and classifies its cubes; the host turns the crossing cubes into triangles
with one table lookup. Vertices are named by their lattice edge (voxel, axis): the same edge
seen from two blocks gives the same key and bitwise the same position, so welding is exact.
Meshing a set of blocks (the dirty ones, incrementally) gives each block's triangles, and a
mesh is the union of blocks' triangles: incremental and full extraction agree.
"""

from __future__ import annotations

import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import trimesh

from gr_jax.mapping import hashing
from gr_jax.mapping.integration import materialise
from gr_jax.mapping.mc_tables import CORNERS, EDGE_AXIS, EDGES, triangle_table
from gr_jax.mapping.volume import DenseTSDF, TSDFVolume

_KEY_BITS = 20  # per axis, for edge keys: voxel indices within +-2^19


def _bucket(n: int) -> int:
    """Padded batch size >= n (powers of two from 64): the kernel compiles rarely."""
    return max(64, 1 << int(np.ceil(np.log2(max(n, 1)))))


@functools.lru_cache(maxsize=8)
def _corner_index(B: int) -> tuple[np.ndarray, np.ndarray]:
    """(neighbour [(B+1)^3] in 0..7, voxel [(B+1)^3]) of each corner of a block's cube grid."""
    r = np.arange(B + 1)
    g = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    nb = (g // B) @ np.array([1, 2, 4])
    v = g % B
    return nb, (v[:, 0] * B + v[:, 1]) * B + v[:, 2]


@functools.partial(jax.jit, static_argnames=("block_size",))
def _block_cubes(voxels, table, block_coords, coords, valid, *, block_size: int):
    """Per block [N]: (config [N, B^3] uint8, 0 = nothing to mesh; corner slots [N, 8]).

    corner slots: the pool slots of the block and its seven upper neighbours (-1 = none).
    """
    B = block_size
    N = coords.shape[0]
    nbc = coords[:, None, :] + jnp.asarray(CORNERS, jnp.int32)
    nslot = hashing.lookup(table, block_coords, nbc.reshape(-1, 3),
                           jnp.repeat(valid, 8)).reshape(N, 8)
    nb, vox = _corner_index(B)
    s = nslot[:, nb]
    V = B**3
    # Flat gathers of the two channels needed: one index per element, no window.
    flat = voxels.reshape(-1)
    at = jnp.maximum(s, 0) * (5 * V) + vox
    # Materialised: fused into the eight corner slices, each gather ran eight times.
    tsdf, seen = materialise(nslot[0, 0] >= -1, lambda at, s: (  # always true; opaque
        flat[at].reshape(N, B + 1, B + 1, B + 1),
        ((s >= 0) & (flat[at + V] > 0)).reshape(N, B + 1, B + 1, B + 1)), at, s)
    config = jnp.zeros((N, B, B, B), jnp.int32)
    ok = jnp.ones((N, B, B, B), bool)
    for i, (dx, dy, dz) in enumerate(CORNERS.tolist()):
        sl = (slice(None), slice(dx, dx + B), slice(dy, dy + B), slice(dz, dz + B))
        config = config | ((tsdf[sl] < 0).astype(jnp.int32) << i)
        ok = ok & seen[sl]
    config = jnp.where(ok & (config != 0) & (config != 255), config, 0).astype(jnp.uint8)
    return config.reshape(N, -1), nslot


def _triangles(f: np.ndarray, col: np.ndarray, base: np.ndarray, config: np.ndarray):
    """Triangle soup of crossing cubes: (keys [T, 3] int64, pos [T, 3, 3], colour [T, 3, 3],
    cube [T] index of the triangle's cube).

    f [K, 8] corner TSDF, col [K, 8, 3] corner colours, base [K, 3] global voxel index of the
    cube's corner 0, config [K] in 1..254. Positions are in voxel units.
    """
    table, count = triangle_table()
    n = count[config]
    cube = np.repeat(np.arange(len(config)), n)
    slot = np.arange(len(cube)) - np.repeat(np.cumsum(n) - n, n)
    edges = table[config[cube], slot].reshape(-1)  # [3T], vertex by vertex
    row = np.repeat(cube, 3) * 8
    ia, ib = row + EDGES[edges, 0], row + EDGES[edges, 1]
    f = f.reshape(-1)
    f0, f1 = f[ia].astype(np.float64), f[ib].astype(np.float64)
    den = f0 - f1
    t = np.clip(np.where(den != 0, f0 / np.where(den != 0, den, 1.0), 0.0), 0.0, 1.0)
    # Keys are linear in the voxel index (no field overflows): key(base + d) = key(base) + key(d).
    base_key = _edge_key(base + (1 << (_KEY_BITS - 1)), 0)
    keys = base_key[np.repeat(cube, 3)] + _EDGE_KEY[edges]
    pos = base[np.repeat(cube, 3)] + _EDGE_START[edges] + t[:, None] * _EDGE_DIR[edges]
    col = col.reshape(-1, 3)
    colour = col[ia] + t[:, None] * (col[ib] - col[ia])
    T = len(cube)
    return keys.reshape(T, 3), pos.reshape(T, 3, 3), colour.reshape(T, 3, 3), cube


def _edge_key(start: np.ndarray, axis) -> np.ndarray:
    """int64 key of the lattice edge from voxel start [..., 3] (biased >= 0) along axis."""
    s = start.astype(np.int64)
    return (((s[..., 0] << _KEY_BITS | s[..., 1]) << _KEY_BITS | s[..., 2]) << 2) | axis


_EDGE_START = CORNERS[EDGES[:, 0]]
_EDGE_DIR = np.eye(3)[EDGE_AXIS]
_EDGE_KEY = _edge_key(_EDGE_START, EDGE_AXIS)


def mesh_blocks(volume: TSDFVolume, slots: np.ndarray):
    """Triangle soups of the blocks at pool slots [M]: (keys, pos, colour, block [T] in 0..M-1)."""
    M = len(slots)
    N = _bucket(M)
    coords = np.zeros((N, 3), np.int32)
    coords[:M] = np.asarray(volume.block_coords)[slots]
    valid = np.arange(N) < M
    config, nslot = _block_cubes(volume.voxels, volume.table, volume.block_coords,
                                 jnp.asarray(coords), jnp.asarray(valid),
                                 block_size=volume.block_size)
    config = np.asarray(config)[:M]
    nslot = np.asarray(nslot)
    idx = np.flatnonzero(config)
    B = volume.block_size
    blk, cell = np.divmod(idx, B**3)
    local = np.stack([cell // (B * B), cell // B % B, cell % B], -1)
    # Each corner: which of the 8 blocks holds it, and the voxel inside that block.
    g = local[:, None, :] + CORNERS
    which = (g // B) @ np.array([1, 2, 4])
    v = g % B
    vox = (v[..., 0] * B + v[..., 1]) * B + v[..., 2]
    V = B**3
    at = nslot[blk[:, None], which].astype(np.int64) * (5 * V) + vox
    pool = np.asarray(volume.voxels).reshape(-1)
    f = pool[at]
    col = np.stack([pool[at + (2 + k) * V] for k in range(3)], -1)
    base = coords[blk].astype(np.int64) * B + local
    keys, pos, colour, cube = _triangles(f, col, base, config.reshape(-1)[idx].astype(np.int64))
    return keys, pos, colour, blk[cube]


def weld(keys: np.ndarray, pos: np.ndarray, colour: np.ndarray, origin, voxel_size: float):
    """Mesh from a triangle soup keyed by lattice edge (keys [T, 3]); positions to world."""
    if len(keys) == 0:
        return trimesh.Trimesh()
    uniq, first, faces = np.unique(keys.reshape(-1), return_index=True, return_inverse=True)
    verts = pos.reshape(-1, 3)[first]
    cols = colour.reshape(-1, 3)[first]
    rgba = np.concatenate([np.clip(cols * 255.0 + 0.5, 0, 255), np.full((len(cols), 1), 255)], 1)
    world = np.asarray(origin, np.float64) + verts * voxel_size
    return trimesh.Trimesh(world, faces.reshape(-1, 3), vertex_colors=rgba.astype(np.uint8),
                           process=False)


def _dense_soup(volume: DenseTSDF):
    tsdf = np.asarray(volume.tsdf)
    seen = np.asarray(volume.weight) > 0
    colour = np.asarray(volume.colour)
    if min(tsdf.shape) < 2:
        return None
    X, Y, Z = (n - 1 for n in tsdf.shape)
    config = np.zeros((X, Y, Z), np.int64)
    ok = np.ones((X, Y, Z), bool)
    for i, (dx, dy, dz) in enumerate(CORNERS.tolist()):
        sl = (slice(dx, dx + X), slice(dy, dy + Y), slice(dz, dz + Z))
        config |= (tsdf[sl] < 0).astype(np.int64) << i
        ok &= seen[sl]
    idx = np.flatnonzero(ok & (config != 0) & (config != 255))
    base = np.stack(np.unravel_index(idx, (X, Y, Z)), -1)
    g = base[:, None, :] + CORNERS
    f = tsdf[g[..., 0], g[..., 1], g[..., 2]]
    col = colour[g[..., 0], g[..., 1], g[..., 2]]
    return _triangles(f, col, base, config.reshape(-1)[idx])[:3]


def extract_mesh(volume: TSDFVolume | DenseTSDF) -> trimesh.Trimesh:
    """Zero-level mesh of the volume with vertex colours; an empty volume gives an empty mesh."""
    if isinstance(volume, DenseTSDF):
        soup = _dense_soup(volume)
    elif isinstance(volume, TSDFVolume):
        soup = mesh_blocks(volume, np.flatnonzero(np.asarray(volume.used)))[:3]
    else:
        raise ValueError(f"volume: expected TSDFVolume or DenseTSDF, got {type(volume).__name__}")
    if soup is None:
        return trimesh.Trimesh()
    return weld(*soup, volume.origin, volume.voxel_size)


def save_mesh(mesh: trimesh.Trimesh, path) -> Path:
    """Write the mesh as PLY or OBJ (by suffix, vertex colours kept); returns the path."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("ply", "obj"):
        raise ValueError(f"path: expected a .ply or .obj file, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path, file_type=fmt)
    return path
