"""Mesh extraction (scikit-image marching cubes on the TSDF zero level) and mesh export.

A cube is meshed only if all eight corner voxels were observed (weight > 0). Block-sparse
volumes are meshed in chunks of `chunk_blocks^3` blocks; each chunk also reads the first voxel
layer of its upper neighbours, so every cube is meshed exactly once and the vertices on chunk
faces coincide and are merged: no cracks.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh
from skimage.measure import marching_cubes

from gr_jax.mapping.volume import DenseTSDF, TSDFVolume

_MERGE_SCALE = 1 << 12


def _cube_mask(observed: np.ndarray) -> np.ndarray:
    """Mask in skimage's convention: entry (x, y, z) enables the cube with upper corner there."""
    m = np.zeros_like(observed)
    c = observed[1:, 1:, 1:] & observed[:-1, 1:, 1:] & observed[1:, :-1, 1:]
    c &= observed[1:, 1:, :-1] & observed[:-1, :-1, 1:] & observed[:-1, 1:, :-1]
    c &= observed[1:, :-1, :-1] & observed[:-1, :-1, :-1]
    m[1:, 1:, 1:] = c
    return m


def _march(tsdf: np.ndarray, weight: np.ndarray, colour: np.ndarray, start: np.ndarray):
    """(vertices [V, 3] in global voxel units, faces [F, 3], colours [V, 3]) or None."""
    if min(tsdf.shape) < 2:
        return None
    mask = _cube_mask(weight > 0)
    vol = np.where(weight > 0, tsdf, 1.0).astype(np.float32)
    if not mask.any() or vol.min() > 0.0 or vol.max() < 0.0:
        return None
    try:
        verts, faces, _, _ = marching_cubes(vol, 0.0, mask=mask, allow_degenerate=False)
    except RuntimeError:  # no crossing inside the mask
        return None
    return verts.astype(np.float64) + start, faces, _vertex_colours(colour, verts)


def _vertex_colours(colour: np.ndarray, verts: np.ndarray) -> np.ndarray:
    """Trilinear colour at vertex positions (index units) from colour [X, Y, Z, 3]."""
    i0 = np.floor(verts).astype(np.int64)
    hi = np.array(colour.shape[:3]) - 1
    i0 = np.minimum(i0, hi)
    f = verts - i0
    out = np.zeros((len(verts), 3), np.float64)
    for corner in np.ndindex(2, 2, 2):
        c = np.array(corner)
        idx = np.minimum(i0 + c, hi)
        w = np.prod(np.where(c, f, 1.0 - f), axis=1)
        out += w[:, None] * colour[idx[:, 0], idx[:, 1], idx[:, 2]]
    return out


def _to_mesh(parts, origin: np.ndarray, voxel_size: float) -> trimesh.Trimesh:
    """Concatenate chunk meshes, merge coincident vertices, convert to world units."""
    parts = [p for p in parts if p is not None]
    if not parts:
        return trimesh.Trimesh()
    verts = np.concatenate([p[0] for p in parts])
    cols = np.concatenate([p[2] for p in parts])
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    faces = np.concatenate([p[1] + o for p, o in zip(parts, offsets, strict=True)])
    key = np.round(verts * _MERGE_SCALE).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    faces = inverse.reshape(-1)[faces]
    # A vertex exactly on a voxel (TSDF == 0) is shared by several edges; merging makes the
    # triangles around it degenerate, as skimage itself drops them within one chunk.
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2])]
    verts, cols = verts[first], cols[first]
    rgba = np.concatenate([np.clip(cols * 255.0 + 0.5, 0, 255), np.full((len(cols), 1), 255)], 1)
    world = np.asarray(origin, np.float64) + verts * voxel_size
    return trimesh.Trimesh(world, faces, vertex_colors=rgba.astype(np.uint8), process=False)


def _chunks_sparse(volume: TSDFVolume, chunk_blocks: int):
    n = int(volume.num_blocks)
    if n == 0:
        return
    B = volume.block_size
    coords = np.asarray(volume.block_coords[:n], np.int64)
    tsdf = np.asarray(volume.tsdf[:n])
    weight = np.asarray(volume.weight[:n])
    colour = np.asarray(volume.colour[:n])
    r = np.arange(B)
    local = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    chunk_of = np.floor_divide(coords, chunk_blocks)
    for c in np.unique(chunk_of, axis=0):
        lo = c * chunk_blocks
        sel = np.flatnonzero(np.all((coords >= lo) & (coords <= lo + chunk_blocks), axis=1))
        cb = coords[sel]
        start = cb.min(0) * B
        stop = np.minimum(cb.max(0) * B + B, (lo + chunk_blocks) * B + 1)
        shape = tuple(stop - start)
        g = (cb[:, None, :] * B + local[None]).reshape(-1, 3) - start
        keep = np.all(g < stop - start, axis=1)
        flat = np.ravel_multi_index(tuple(g[keep].T), shape)
        t = np.ones(shape, np.float32)
        w = np.zeros(shape, np.float32)
        col = np.zeros(shape + (3,), np.float32)
        t.reshape(-1)[flat] = tsdf[sel].reshape(-1)[keep]
        w.reshape(-1)[flat] = weight[sel].reshape(-1)[keep]
        col.reshape(-1, 3)[flat] = colour[sel].reshape(-1, 3)[keep]
        yield _march(t, w, col, start)


def extract_mesh(volume: TSDFVolume | DenseTSDF, *, chunk_blocks: int = 16) -> trimesh.Trimesh:
    """Zero-level mesh of the volume with vertex colours; an empty volume gives an empty mesh."""
    if not isinstance(volume, TSDFVolume | DenseTSDF):
        raise ValueError(f"volume: expected TSDFVolume or DenseTSDF, got {type(volume).__name__}")
    origin = np.asarray(volume.origin, np.float64)
    if isinstance(volume, DenseTSDF):
        part = _march(np.asarray(volume.tsdf), np.asarray(volume.weight),
                      np.asarray(volume.colour), np.zeros(3))
        return _to_mesh([part], origin, volume.voxel_size)
    if chunk_blocks < 1:
        raise ValueError(f"chunk_blocks: must be >= 1, got {chunk_blocks}")
    return _to_mesh(_chunks_sparse(volume, chunk_blocks), origin, volume.voxel_size)


def save_mesh(mesh: trimesh.Trimesh, path) -> Path:
    """Write the mesh as PLY or OBJ (by suffix, vertex colours kept); returns the path."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("ply", "obj"):
        raise ValueError(f"path: expected a .ply or .obj file, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path, file_type=fmt)
    return path
