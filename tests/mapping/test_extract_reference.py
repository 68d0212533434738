"""Block-wise extraction equals a straightforward marching cubes written out cube by cube.

The reference meshes every cube of a dense grid whose eight corners were observed, one table
triangle at a time, each corner's vertex interpolated on its lattice edge and named by it
(a dict), so it shares no code with the block path but the triangle table.
"""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
from scipy.spatial import cKDTree

from gr_jax.mapping import TSDFFusion, create_dense, create_volume, extract_mesh
from gr_jax.mapping.mc_tables import CORNERS, EDGE_AXIS, EDGES, triangle_table
from gr_jax.mapping.volume import from_blocks

VS = 0.05
B = 8


def reference_mesh(tsdf, seen, colour, lo):
    """(vertices [V, 3] voxel units, colours [V, 3], faces [F, 3]) of the dense grid whose
    voxel (0, 0, 0) is global voxel lo."""
    table, count = triangle_table()
    index, verts, cols, faces = {}, [], [], []

    def vertex(c, e):
        a, b = EDGES[e]
        pa, pb = c + CORNERS[a], c + CORNERS[b]
        name = (*(pa + lo), EDGE_AXIS[e])
        if name not in index:
            f0, f1 = float(tsdf[tuple(pa)]), float(tsdf[tuple(pb)])
            t = min(max(f0 / (f0 - f1), 0.0), 1.0) if f0 != f1 else 0.0
            p = (pa + lo).astype(np.float64)
            p[EDGE_AXIS[e]] += t
            ca, cb = colour[tuple(pa)], colour[tuple(pb)]
            index[name] = len(verts)
            verts.append(p)
            cols.append(ca.astype(np.float64) + t * (cb - ca).astype(np.float64))
        return index[name]

    X, Y, Z = (n - 1 for n in tsdf.shape)
    for c in np.ndindex(X, Y, Z):
        c = np.array(c)
        corner = [tuple(c + d) for d in CORNERS]
        if not all(seen[p] for p in corner):
            continue
        config = sum(int(tsdf[p] < 0) << i for i, p in enumerate(corner))
        for k in range(count[config]):
            faces.append([vertex(c, e) for e in table[config, k]])
    return np.array(verts).reshape(-1, 3), np.array(cols).reshape(-1, 3), \
        np.array(faces, np.int64).reshape(-1, 3)


def random_field(shape, seed):
    """(tsdf, seen, colour) of a few truncated spheres and a plane, with holes never seen."""
    rng = np.random.default_rng(seed)
    g = np.stack(np.meshgrid(*[np.arange(n) for n in shape], indexing="ij"), -1).astype(float)
    sdf = g[..., 2] - shape[2] * 0.3 + 0.7 * np.sin(g[..., 0] / 2.3)
    for _ in range(4):
        centre, radius = rng.uniform(0, shape), rng.uniform(2.5, 6.0)
        sdf = np.minimum(sdf, np.linalg.norm(g - centre, axis=-1) - radius)
    tsdf = np.clip(sdf / 3.0 + rng.normal(0, 0.02, shape), -1, 1).astype(np.float32)
    tsdf[rng.random(shape) < 0.02] = 0.0  # exact zeros: t = 0 and f0 == f1 edges
    seen = rng.random(shape) > 0.03
    seen[: shape[0] // 4, : shape[1] // 3] = False
    colour = rng.random(shape + (3,)).astype(np.float32)
    return tsdf, seen, colour


def block_volume(tsdf, seen, colour, lo, seed, drop=0.1, B=B):
    """The grid (voxel (0, 0, 0) at global voxel lo, a multiple of B) as blocks in shuffled
    slots, a fraction of the blocks never allocated (and cleared in the returned grid)."""
    rng = np.random.default_rng(seed)
    nb = np.array(tsdf.shape) // B
    coords = np.stack(np.meshgrid(*[np.arange(n) for n in nb], indexing="ij"), -1).reshape(-1, 3)
    coords = coords[rng.permutation(len(coords))]
    coords = coords[rng.random(len(coords)) >= drop]
    seen = seen.copy()
    kept = np.zeros(nb, bool)
    kept[tuple(coords.T)] = True
    seen &= np.repeat(np.repeat(np.repeat(kept, B, 0), B, 1), B, 2)
    vox = []
    for c in coords:
        sl = tuple(slice(k * B, (k + 1) * B) for k in c)
        chans = [tsdf[sl], seen[sl].astype(np.float32)] + [colour[sl][..., k] for k in range(3)]
        vox.append(np.stack([a.reshape(-1) for a in chans]))
    like = create_volume(VS, capacity=1, block_size=B)
    return from_blocks(like, coords + np.asarray(lo) // B, np.stack(vox),
                       capacity=len(coords) + 5), seen


def assert_same_mesh(mesh, ref_verts, ref_cols, ref_faces):
    """Vertices equal as sets (float32 tolerance, one to one up to vertices that coincide:
    exact zeros put several lattice edges' vertices on one lattice point); faces the same
    triples in the same winding; colours those of the reference vertices."""
    assert len(mesh.vertices) == len(ref_verts) and len(mesh.faces) == len(ref_faces)
    tree = cKDTree(ref_verts)
    point = np.array([min(tree.query_ball_point(p, 1e-5)) for p in ref_verts])
    dist, match = tree.query(mesh.vertices / VS)
    assert dist.max() < 1e-5
    np.testing.assert_array_equal(np.bincount(point[match], minlength=len(ref_verts)),
                                  np.bincount(point, minlength=len(ref_verts)))

    def canonical(f):
        """Faces as rows starting at their smallest vertex (winding kept), rows sorted."""
        f = np.stack([np.roll(f, -k, 1) for k in range(3)], 1)[np.arange(len(f)), np.argmin(f, 1)]
        return f[np.lexsort(f.T[::-1])]
    np.testing.assert_array_equal(canonical(point[match][mesh.faces]),
                                  canonical(point[ref_faces]))
    rgb = np.clip(ref_cols[match] * 255 + 0.5, 0, 255).astype(np.uint8)
    got = mesh.visual.vertex_colors[:, :3].astype(int)
    assert np.abs(got - rgb).max() <= 1


@pytest.mark.parametrize("seed, block", [(0, 8), (1, 8), (2, 4), (3, 16)])
def test_block_extraction_equals_reference(seed, block):
    shape = (32, 16, 32) if block == 16 else (24, 16, 24)
    tsdf, seen, colour = random_field(shape, seed)
    lo = np.array([-2, 1, -3]) * block  # negative block coordinates too
    vol, seen = block_volume(tsdf, seen, colour, lo, seed, B=block)
    ref = reference_mesh(tsdf, seen, colour, lo)
    assert len(ref[2]) > 300
    mesh = extract_mesh(vol)
    assert_same_mesh(mesh, *ref)


def test_dense_extraction_equals_reference():
    shape = (19, 13, 22)  # not multiples of the block size
    tsdf, seen, colour = random_field(shape, 3)
    dense = create_dense(((0, 0, 0), tuple((n - 0.5) * VS for n in shape)), VS)
    assert dense.tsdf.shape == shape
    dense = dataclasses.replace(dense, tsdf=jnp.asarray(tsdf),
                                weight=jnp.asarray(seen.astype(np.float32)),
                                colour=jnp.asarray(colour))
    ref = reference_mesh(tsdf, seen, colour, np.zeros(3, np.int64))
    assert len(ref[2]) > 300
    assert_same_mesh(extract_mesh(dense), *ref)


def test_incremental_cache_equals_reference():
    """Remeshing a changed block (and the blocks below it) through the driver's cache gives
    the reference mesh of the changed grid."""
    shape = (24, 16, 24)
    tsdf, seen, colour = random_field(shape, 5)
    lo = np.zeros(3, np.int64)
    vol, seen = block_volume(tsdf, seen, colour, lo, 5, drop=0.0)
    fusion = TSDFFusion(VS, capacity_blocks=64)
    fusion.volume = vol
    fusion.extract_mesh()
    vol = fusion.volume  # the driver donates the volume it is given
    # Change one block's voxels in place, as fusion would, and mark it dirty.
    slot = 3
    c = np.asarray(vol.block_coords)[slot]
    sl = tuple(slice(k * B, (k + 1) * B) for k in c)
    tsdf2 = tsdf.copy()
    tsdf2[sl] = -tsdf2[sl]
    vox = np.asarray(vol.voxels).copy()
    vox[slot, 0] = tsdf2[sl].reshape(-1)
    fusion.volume = dataclasses.replace(vol, voxels=jnp.asarray(vox),
                                        dirty=jnp.zeros_like(vol.dirty).at[slot].set(True))
    ref = reference_mesh(tsdf2, seen, colour, lo)
    assert_same_mesh(fusion.extract_mesh(), *ref)
    assert_same_mesh(fusion.extract_mesh(full=True), *ref)
