"""Incremental extraction (dirty blocks only) gives exactly the full extraction's mesh."""

import numpy as np
import pytest

from gr_jax.mapping import TSDFFusion, extract_mesh
from gr_jax.mapping.extract import block_codes

VS = 0.05


def triangles(mesh) -> np.ndarray:
    """Faces as sorted rows of their three vertex positions: comparable across meshes."""
    t = mesh.vertices[mesh.faces]  # [F, 3, 3]
    t = np.sort(t.view([("", t.dtype)] * 3).reshape(len(t), 3), axis=1).view(t.dtype)
    t = t.reshape(len(mesh.faces), 9)
    return t[np.lexsort(t.T[::-1])]


@pytest.mark.parametrize("evict", ["host", "drop"])
def test_incremental_equals_full_extraction(box_clip, evict):
    K = box_clip["K"]
    fusion = TSDFFusion(VS, capacity_blocks=1024, evict=evict)
    sizes = []
    for i, (d, c, T) in enumerate(zip(box_clip["depths"], box_clip["rgbs"], box_clip["poses"],
                                      strict=True)):
        fusion.integrate(d, c, T, K)
        if i in (0, 4):  # before any extraction, and after one: dropped surface must go
            fusion.evict_farthest(T, n=fusion.num_blocks // 4)
        if i % 2 == 1:
            sizes.append(len(fusion.extract_mesh().faces))
    inc = fusion.extract_mesh()
    full = fusion.extract_mesh(full=True)
    assert sizes[0] > 100 and len(inc.faces) == len(full.faces)
    # The incremental mesh is built from each block's cached triangles; the host merges and
    # welds with the same numpy code either way, so equality is exact.
    np.testing.assert_array_equal(triangles(inc), triangles(full))
    assert inc.is_watertight == full.is_watertight


def test_driver_mesh_equals_functional_mesh(box_clip):
    K = box_clip["K"]
    fusion = TSDFFusion(VS, capacity_blocks=1024)
    for d, c, T in zip(box_clip["depths"][:3], box_clip["rgbs"][:3], box_clip["poses"][:3],
                       strict=True):
        fusion.integrate(d, c, T, K)
    np.testing.assert_array_equal(triangles(fusion.extract_mesh()),
                                  triangles(extract_mesh(fusion.volume)))


def test_only_evictions_that_touch_the_mesh_are_remembered(box_clip):
    """Blocks evicted before any extraction (or far from every face) are not kept pending, so
    a long run that never extracts keeps bounded memory; those beside faces are."""
    K = box_clip["K"]
    fusion = TSDFFusion(VS, capacity_blocks=1024, evict="drop")
    d, c, T = box_clip["depths"][0], box_clip["rgbs"][0], box_clip["poses"][0]
    fusion.integrate(d, c, T, K)
    assert fusion.evict_farthest(T, n=fusion.num_blocks // 4) > 0
    assert not fusion._pending
    mesh = fusion._mesh
    fusion.extract_mesh()
    faces = np.unique(mesh.mesh.face_block)
    used = np.flatnonzero(np.asarray(fusion.volume.used))
    coords = np.asarray(fusion.volume.block_coords)[used].astype(np.int64)
    with_faces = np.isin(block_codes(coords), faces)
    assert with_faces.any()
    far = coords[:1] + 10_000
    assert mesh.affected(coords[with_faces]).all() and not mesh.affected(far).any()
