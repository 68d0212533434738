"""Mesh extraction: analytic sphere, block seams, unobserved voxels, colours, empties, export."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest
import trimesh

from gr_jax.mapping import DenseTSDF, create_dense, create_volume, extract_mesh, save_mesh
from gr_jax.mapping.mc_tables import triangle_table
from gr_jax.mapping.volume import from_blocks

VS = 0.05
N = 32  # voxels per axis; four 8^3 blocks


def sphere_grid(radius=0.5, centre=(0.8, 0.75, 0.8), observed=None) -> DenseTSDF:
    """Dense grid [N]^3 holding the truncated SDF of a sphere; colour = (x, y, z) / 1.6."""
    vol = create_dense(((0, 0, 0), ((N - 1) * VS,) * 3), VS)
    g = np.stack(np.meshgrid(*[np.arange(N) * VS] * 3, indexing="ij"), -1)
    sdf = np.linalg.norm(g - np.array(centre), axis=-1) - radius
    tsdf = np.clip(sdf / vol.truncation, -1, 1).astype(np.float32)
    weight = np.ones(tsdf.shape, np.float32) if observed is None else observed.astype(np.float32)
    colour = (g / 1.6).astype(np.float32)
    return dataclasses.replace(vol, tsdf=jnp.asarray(tsdf), weight=jnp.asarray(weight),
                               colour=jnp.asarray(colour))


def as_blocks(dense: DenseTSDF, B=8):
    """The same voxels as a block-sparse volume (every block of the grid, shuffled slots)."""
    nb = N // B
    coords = np.stack(np.meshgrid(*[np.arange(nb)] * 3, indexing="ij"), -1).reshape(-1, 3)
    coords = coords[np.random.default_rng(0).permutation(len(coords))]

    def blocks(a):
        a = np.asarray(a)
        tail = a.shape[3:]
        a = a.reshape((nb, B, nb, B, nb, B) + tail).transpose((0, 2, 4, 1, 3, 5) + tuple(
            range(6, 6 + len(tail))))
        a = a.reshape((nb, nb, nb, B**3) + tail)
        return jnp.asarray(a[coords[:, 0], coords[:, 1], coords[:, 2]])

    vox = jnp.stack([blocks(dense.tsdf), blocks(dense.weight),
                     *[blocks(dense.colour[..., k]) for k in range(3)]], 1)
    like = create_volume(VS, dense.truncation, capacity=1, block_size=B)
    return from_blocks(like, coords, vox, capacity=len(coords) + 3)


def test_sphere_is_watertight_and_accurate():
    mesh = extract_mesh(sphere_grid())
    assert mesh.is_watertight and len(mesh.faces) > 500
    r = np.linalg.norm(mesh.vertices - np.array([0.8, 0.75, 0.8]), axis=1)
    assert np.abs(r - 0.5).max() < 0.1 * VS
    # normals point to positive TSDF (outside / free space)
    n = mesh.vertex_normals
    assert np.mean(np.sum(n * (mesh.vertices - [0.8, 0.75, 0.8]), 1) > 0) > 0.99


def test_block_sparse_has_no_cracks_and_equals_dense():
    dense = sphere_grid()
    ref = extract_mesh(dense)
    mesh = extract_mesh(as_blocks(dense))
    assert mesh.is_watertight
    assert len(mesh.faces) == len(ref.faces) and len(mesh.vertices) == len(ref.vertices)
    # Same lattice edges, same float64 arithmetic: the same vertices.
    np.testing.assert_array_equal(np.sort(mesh.vertices, axis=0), np.sort(ref.vertices, axis=0))


def test_table_meshes_every_configuration_watertight():
    """A lone cube of each configuration, closed by an outside layer, gives a closed surface."""
    table, count = triangle_table()
    assert count[0] == count[255] == 0 and np.all(count[1:255] > 0)
    for config in range(1, 255):
        vol = create_dense(((0, 0, 0), (3 * VS, 3 * VS, 3 * VS)), VS)
        t = np.ones((4, 4, 4), np.float32)
        for i in range(8):
            if config >> i & 1:
                t[1 + (i & 1), 1 + (i >> 1 & 1), 1 + (i >> 2 & 1)] = -0.5
        vol = dataclasses.replace(vol, tsdf=jnp.asarray(t), weight=jnp.ones((4, 4, 4)))
        mesh = extract_mesh(vol)
        assert mesh.is_watertight, config


def test_unobserved_voxels_make_no_faces():
    observed = np.zeros((N,) * 3, bool)
    observed[: N // 2] = True  # x < 0.75 m observed, the rest never seen
    mesh = extract_mesh(sphere_grid(observed=observed))
    assert len(mesh.faces) > 100
    assert mesh.vertices[:, 0].max() <= (N // 2 - 1) * VS + 1e-6


def test_vertex_colours_interpolate_voxel_colours():
    mesh = extract_mesh(sphere_grid())
    expected = np.clip(mesh.vertices / 1.6, 0, 1) * 255
    got = mesh.visual.vertex_colors[:, :3].astype(np.float64)
    assert np.abs(got - expected).max() <= 1.0


def test_empty_volumes_give_empty_meshes(tmp_path):
    for vol in (create_volume(VS, capacity=8), create_dense(((0, 0, 0), (1, 1, 1)), VS)):
        mesh = extract_mesh(vol)
        assert isinstance(mesh, trimesh.Trimesh) and len(mesh.faces) == 0
    assert save_mesh(extract_mesh(create_volume(VS, capacity=8)), tmp_path / "e.ply").exists()


@pytest.mark.parametrize("suffix", [".ply", ".obj"])
def test_save_mesh_round_trip(tmp_path, suffix):
    mesh = extract_mesh(sphere_grid())
    path = save_mesh(mesh, tmp_path / "sub" / f"m{suffix}")
    back = trimesh.load(path, process=False)
    assert len(back.faces) == len(mesh.faces)
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-5)
    np.testing.assert_array_equal(back.visual.vertex_colors[:, :3],
                                  mesh.visual.vertex_colors[:, :3])


def test_bad_arguments_raise(tmp_path):
    with pytest.raises(ValueError, match="path"):
        save_mesh(trimesh.Trimesh(), tmp_path / "m.stl")
    with pytest.raises(ValueError, match="volume"):
        extract_mesh(np.zeros((4, 4, 4)))
