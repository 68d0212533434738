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


def _march(tsdf: np.ndarray, observed: np.ndarray, colour_at, start: np.ndarray):
    """(vertices [V, 3] in global voxel units, faces [F, 3], colours [V, 3]) or None.

    colour_at(idx [V, 3] int) -> [V, 3] reads voxel colours by index into this array.
    """
    if min(tsdf.shape) < 2:
        return None
    mask = _cube_mask(observed)
    vol = np.where(observed, tsdf, 1.0).astype(np.float32)
    if not mask.any() or vol.min() > 0.0 or vol.max() < 0.0:
        return None
    try:
        verts, faces, _, _ = marching_cubes(vol, 0.0, mask=mask, allow_degenerate=False)
    except RuntimeError:  # no crossing inside the mask
        return None
    pos, cols = _on_edges(verts, vol, colour_at)
    return pos + start, faces, cols


def _on_edges(verts: np.ndarray, vol: np.ndarray, colour_at):
    """(positions [V, 3] float64, colours [V, 3]) recomputed on each vertex's lattice edge.

    skimage's float32 positions depend on the chunk offset in their last bits; recomputed from
    the two edge voxels they are bitwise equal in both chunks of a seam, so seams merge exactly.
    """
    rows = np.arange(len(verts))
    r = np.round(verts)
    axis = np.argmax(np.abs(verts - r), axis=1)
    i0 = r.astype(np.int64)
    i0[rows, axis] = np.floor(verts[rows, axis])
    i1 = i0.copy()
    i1[rows, axis] += 1
    i1 = np.minimum(i1, np.array(vol.shape) - 1)
    f0 = vol[i0[:, 0], i0[:, 1], i0[:, 2]].astype(np.float64)
    f1 = vol[i1[:, 0], i1[:, 1], i1[:, 2]].astype(np.float64)
    den = f0 - f1
    t = np.clip(np.where(den != 0, f0 / np.where(den != 0, den, 1.0), 0.0), 0.0, 1.0)
    pos = i0.astype(np.float64)
    pos[rows, axis] += t
    return pos, (1.0 - t)[:, None] * colour_at(i0) + t[:, None] * colour_at(i1)


def _merge_seams(verts: np.ndarray, faces: np.ndarray, seam: int | None):
    """Merge the duplicate vertices chunks emit on their shared faces (planes x = k * seam).

    Positions agree bitwise except next to lattice points, where rounding to 1/4096 voxel
    (lattice points lie on that grid) still merges them.
    """
    if seam is None:
        return np.arange(len(verts)), faces
    on_seam = np.flatnonzero(np.any(np.mod(verts, seam) == 0, axis=1))
    key = np.round(verts[on_seam] * _MERGE_SCALE).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    rep = np.arange(len(verts))
    rep[on_seam] = on_seam[first[inverse.reshape(-1)]]
    keep = rep == np.arange(len(verts))
    new_index = np.cumsum(keep) - 1
    return np.flatnonzero(keep), new_index[rep[faces]]


def _to_mesh(parts, origin, voxel_size: float, seam: int | None) -> trimesh.Trimesh:
    """Concatenate chunk meshes, merge seam vertices, drop degenerate faces, to world units."""
    parts = [p for p in parts if p is not None]
    if not parts:
        return trimesh.Trimesh()
    verts = np.concatenate([p[0] for p in parts])
    cols = np.concatenate([p[2] for p in parts])
    offsets = np.cumsum([0] + [len(p[0]) for p in parts[:-1]])
    faces = np.concatenate([p[1] + o for p, o in zip(parts, offsets, strict=True)])
    kept, faces = _merge_seams(verts, faces, seam)
    # A vertex exactly on a voxel (TSDF == 0) is shared by several edges; merging makes the
    # triangles around it degenerate, as skimage itself drops them within one chunk.
    faces = faces[(faces[:, 0] != faces[:, 1]) & (faces[:, 1] != faces[:, 2])
                  & (faces[:, 0] != faces[:, 2])]
    verts, cols = verts[kept], cols[kept]
    rgba = np.concatenate([np.clip(cols * 255.0 + 0.5, 0, 255), np.full((len(cols), 1), 255)], 1)
    world = np.asarray(origin, np.float64) + verts * voxel_size
    return trimesh.Trimesh(world, faces, vertex_colors=rgba.astype(np.uint8), process=False)


def _assemble(blocks: np.ndarray, local: np.ndarray, n: int, B: int, fill: float) -> np.ndarray:
    """Dense [n*B, n*B, n*B, ...] array from blocks [M, B^3, ...] at local block coords [M, 3]."""
    tail = blocks.shape[2:]
    grid = np.full((n, n, n, B, B, B) + tail, fill, blocks.dtype)
    grid[local[:, 0], local[:, 1], local[:, 2]] = blocks.reshape((-1, B, B, B) + tail)
    axes = (0, 3, 1, 4, 2, 5) + tuple(range(6, 6 + len(tail)))
    return grid.transpose(axes).reshape((n * B,) * 3 + tail)


def _chunks_sparse(volume: TSDFVolume, chunk_blocks: int):
    n = int(volume.num_blocks)
    if n == 0:
        return
    B = volume.block_size
    coords = np.asarray(volume.block_coords[:n], np.int64)
    tsdf = np.asarray(volume.tsdf[:n])
    observed = np.asarray(volume.weight[:n]) > 0
    colour = np.asarray(volume.colour[:n])
    for c in np.unique(np.floor_divide(coords, chunk_blocks), axis=0):
        # The chunk's own blocks plus the first voxel layer of the blocks just above it.
        lo = c * chunk_blocks
        sel = np.flatnonzero(np.all((coords >= lo) & (coords <= lo + chunk_blocks), axis=1))
        local = coords[sel] - lo
        b0, b1 = local.min(0), local.max(0) + 1
        local = local - b0
        m = int((b1 - b0).max())
        crop = tuple(slice(0, min(int(e) * B, (chunk_blocks - int(s)) * B + 1))
                     for s, e in zip(b0, b1 - b0, strict=True))
        t = _assemble(tsdf[sel], local, m, B, 1.0)[crop]
        seen = _assemble(observed[sel], local, m, B, False)[crop]
        slot = np.zeros((m, m, m), np.int64)
        slot[local[:, 0], local[:, 1], local[:, 2]] = sel

        def colour_at(idx, slot=slot):
            b = slot[idx[:, 0] // B, idx[:, 1] // B, idx[:, 2] // B]
            v = idx % B
            return colour[b, (v[:, 0] * B + v[:, 1]) * B + v[:, 2]]

        yield _march(t, seen, colour_at, (lo + b0) * B)


def extract_mesh(volume: TSDFVolume | DenseTSDF, *, chunk_blocks: int = 16) -> trimesh.Trimesh:
    """Zero-level mesh of the volume with vertex colours; an empty volume gives an empty mesh."""
    if not isinstance(volume, TSDFVolume | DenseTSDF):
        raise ValueError(f"volume: expected TSDFVolume or DenseTSDF, got {type(volume).__name__}")
    origin = np.asarray(volume.origin, np.float64)
    if isinstance(volume, DenseTSDF):
        colour = np.asarray(volume.colour)
        part = _march(np.asarray(volume.tsdf), np.asarray(volume.weight) > 0,
                      lambda i: colour[i[:, 0], i[:, 1], i[:, 2]], np.zeros(3))
        return _to_mesh([part], origin, volume.voxel_size, None)
    if chunk_blocks < 1:
        raise ValueError(f"chunk_blocks: must be >= 1, got {chunk_blocks}")
    return _to_mesh(_chunks_sparse(volume, chunk_blocks), origin, volume.voxel_size,
                    chunk_blocks * volume.block_size)


def save_mesh(mesh: trimesh.Trimesh, path) -> Path:
    """Write the mesh as PLY or OBJ (by suffix, vertex colours kept); returns the path."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("ply", "obj"):
        raise ValueError(f"path: expected a .ply or .obj file, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path, file_type=fmt)
    return path
