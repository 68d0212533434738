"""Mesh extraction: marching cubes on the TSDF zero level, block by block, welded, and export.

`mc_blocks.mesh_blocks` meshes a set of blocks with one vertex per crossing lattice edge,
named by the edge (voxel, axis): the same edge seen from two blocks gives bitwise the same
position, so welding by edge key is exact. A mesh is the union of its blocks' triangles, welded
at the block faces: meshing the dirty blocks only (`IncrementalMesh`) and meshing every block
give the same mesh. A `DenseTSDF` is cut into blocks and meshed the same way.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from gr_jax.mapping.mc_blocks import BlockMesh, groups, mesh_blocks
from gr_jax.mapping.mc_tables import CORNERS
from gr_jax.mapping.volume import CHANNELS, DenseTSDF, TSDFVolume, create_volume, from_blocks


def merge(meshes: list[BlockMesh]) -> BlockMesh:
    """One mesh of several (each with every vertex used): shared vertices welded by key."""
    meshes = [m for m in meshes if len(m.faces)]
    if len(meshes) <= 1:
        return meshes[0] if meshes else BlockMesh.empty()
    offset = np.cumsum([0] + [len(m.pos) for m in meshes[:-1]])
    faces = np.concatenate([m.faces + o for m, o in zip(meshes, offset, strict=True)])
    key = np.concatenate([m.key for m in meshes])
    used = np.zeros(len(key), bool)
    used[faces] = True
    remap = np.arange(len(key))
    sh = np.flatnonzero(used & (key >= 0))
    first, inv = groups(key[sh])
    remap[sh] = sh[first][inv]
    keep = used & (remap == np.arange(len(key)))
    new = np.cumsum(keep) - 1
    cat = lambda name: np.concatenate([getattr(m, name) for m in meshes])  # noqa: E731
    return BlockMesh(cat("pos")[keep], cat("colour")[keep], key[keep], new[remap[faces]],
                     cat("face_block"))


def select_faces(mesh: BlockMesh, keep: np.ndarray) -> BlockMesh:
    """The faces where keep [F], and the vertices they use."""
    if np.all(keep):
        return mesh
    faces = mesh.faces[keep]
    used = np.zeros(len(mesh.pos), bool)
    used[faces] = True
    new = np.cumsum(used) - 1
    return BlockMesh(mesh.pos[used], mesh.colour[used], mesh.key[used], new[faces],
                     mesh.face_block[keep])


def to_trimesh(mesh: BlockMesh, origin, voxel_size: float) -> trimesh.Trimesh:
    """World-frame trimesh with uint8 vertex colours (an empty mesh for no faces)."""
    if len(mesh.faces) == 0:
        return trimesh.Trimesh()
    rgba = np.full((len(mesh.pos), 4), 255, np.uint8)
    rgba[:, :3] = np.clip(mesh.colour * 255.0 + 0.5, 0, 255)
    world = np.asarray(origin, np.float64) + mesh.pos * voxel_size
    return trimesh.Trimesh(world, mesh.faces, vertex_colors=rgba, process=False)


def block_codes(coords) -> np.ndarray:
    """[K] int64 code of block coordinates [K, 3] (each within +-2^20)."""
    c = np.asarray(coords, np.int64).reshape(-1, 3) + (1 << 20)
    return (c[:, 0] << 42) | (c[:, 1] << 21) | c[:, 2]


class IncrementalMesh:
    """The mesh of a changing set of blocks, remeshing only what changed.

    A block's cubes read its own voxels and its upper neighbours' first layer, so a changed
    block remeshes itself and the seven blocks below it. Faces carry their block's code; the
    cached mesh keeps the faces of unchanged blocks and is merged with the new blocks' mesh.
    """

    def __init__(self) -> None:
        self.mesh = BlockMesh.empty()
        self._blocks = np.zeros(0, np.int64)  # codes of the blocks with faces

    def affected(self, changed: np.ndarray) -> np.ndarray:
        """[D] bool: whether a change of the block at changed [D, 3] can alter the cached mesh
        (it or a block below it, whose cubes read it, has faces). Blocks that cannot need not
        be remembered until the next update."""
        if not len(self._blocks) or not len(changed):
            return np.zeros(len(changed), bool)
        below = block_codes(np.asarray(changed, np.int64).reshape(-1, 1, 3) - CORNERS)
        return np.isin(below, self._blocks).reshape(len(changed), -1).any(1)

    def update(self, volume: TSDFVolume, coords: np.ndarray, slots: np.ndarray,
               changed: np.ndarray, *, full: bool = False) -> BlockMesh:
        """Mesh of every block of volume (coords [K, 3] at pool slots [K]) after the blocks at
        changed [D, 3] (any, present or gone) changed; full=True remeshes every block."""
        code = block_codes(coords)
        if full:
            todo = np.arange(len(code))
            kept = BlockMesh.empty()
        else:
            below = np.unique(block_codes(np.asarray(changed, np.int64).reshape(-1, 1, 3)
                                          - CORNERS))
            todo = np.flatnonzero(np.isin(code, below))
            kept = select_faces(self.mesh, ~np.isin(self.mesh.face_block, below))
        new = mesh_blocks(volume, np.asarray(slots)[todo])
        new = BlockMesh(new.pos, new.colour, new.key, new.faces, code[todo][new.face_block])
        self.mesh = merge([kept, new])
        self._blocks = np.unique(self.mesh.face_block)
        return self.mesh


def _dense_blocks(volume: DenseTSDF, B: int = 8) -> TSDFVolume:
    """The dense grid cut into B^3 blocks (padding never observed), blocks with no weight
    dropped: the same cubes meshed, with the same voxel values."""
    dims = np.asarray(volume.tsdf.shape)
    nb = -(-dims // B)
    grid = np.zeros((CHANNELS, *(nb * B)), np.float32)
    grid[0] = 1.0
    X, Y, Z = dims
    grid[0, :X, :Y, :Z] = np.asarray(volume.tsdf)
    grid[1, :X, :Y, :Z] = np.asarray(volume.weight)
    grid[2:, :X, :Y, :Z] = np.moveaxis(np.asarray(volume.colour), -1, 0)
    blocks = grid.reshape(CHANNELS, nb[0], B, nb[1], B, nb[2], B).transpose(1, 3, 5, 0, 2, 4, 6)
    blocks = blocks.reshape(-1, CHANNELS, B**3)
    coords = np.stack(np.meshgrid(*[np.arange(n) for n in nb], indexing="ij"), -1).reshape(-1, 3)
    keep = np.flatnonzero(np.any(blocks[:, 1] > 0, 1))
    like = create_volume(volume.voxel_size, volume.truncation, capacity=1, block_size=B,
                         max_weight=volume.max_weight, origin=volume.origin)
    return from_blocks(like, coords[keep], blocks[keep],
                       capacity=1 << int(np.ceil(np.log2(max(len(keep), 64)))))


def extract_mesh(volume: TSDFVolume | DenseTSDF) -> trimesh.Trimesh:
    """Zero-level mesh of the volume with vertex colours; an empty volume gives an empty mesh."""
    if isinstance(volume, DenseTSDF):
        if min(volume.tsdf.shape) < 2:
            return trimesh.Trimesh()
        volume = _dense_blocks(volume)
    elif not isinstance(volume, TSDFVolume):
        raise ValueError(f"volume: expected TSDFVolume or DenseTSDF, got {type(volume).__name__}")
    mesh = mesh_blocks(volume, np.flatnonzero(np.asarray(volume.used)))
    return to_trimesh(mesh, volume.origin, volume.voxel_size)


def save_mesh(mesh: trimesh.Trimesh, path) -> Path:
    """Write the mesh as PLY or OBJ (by suffix, vertex colours kept); returns the path."""
    path = Path(path)
    fmt = path.suffix.lower().lstrip(".")
    if fmt not in ("ply", "obj"):
        raise ValueError(f"path: expected a .ply or .obj file, got {path}")
    path.parent.mkdir(parents=True, exist_ok=True)
    mesh.export(path, file_type=fmt)
    return path
