"""TSDF integration: projective update values, repeat frames, invalid / out-of-volume depth,
block-sparse vs the dense reference."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest
from mapping_helpers import plane_frame

from gr_jax.mapping import (
    DenseTSDF,
    TSDFFusion,
    bounds_from_frames,
    create_dense,
    create_volume,
    extract_mesh,
    integrate,
)
from gr_jax.mapping import blocks as bl

VS = 0.05
ORIGIN = (-0.4, -0.4, -0.4)


def plane_grid(z0: float = 0.2, **kwargs) -> DenseTSDF:
    """Dense grid of one fixed shape (compiled once) in front of the plane camera, z from z0."""
    return create_dense(((-1.0, -1.0, z0), (1.0, 1.0, z0 + 2.8)), VS, **kwargs)


def dense_axis_voxels(vol: DenseTSDF):
    """Indices and camera z of the dense voxels on the optical axis (x = y = 0)."""
    o = np.asarray(vol.origin)
    i, j = [int(round(-o[a] / VS)) for a in (0, 1)]
    z = o[2] + np.arange(vol.tsdf.shape[2]) * VS
    return i, j, z


def test_projective_tsdf_values_on_a_wall():
    depth, rgb, T, K = plane_frame(z=2.01)  # off the voxel lattice: no sdf exactly at -trunc
    vol = integrate(plane_grid(), depth, rgb, T, K)
    i, j, z = dense_axis_voxels(vol)
    t, w = np.asarray(vol.tsdf[i, j]), np.asarray(vol.weight[i, j])
    sdf = 2.01 - z
    seen = sdf >= -3 * VS
    np.testing.assert_allclose(t[seen], np.minimum(sdf[seen] / (3 * VS), 1.0), atol=1e-5)
    assert np.all(w[seen] == 1) and np.all(w[~seen] == 0)
    np.testing.assert_allclose(np.asarray(vol.colour[i, j])[seen], 0.25, atol=1e-6)


def test_weight_saturates_and_average_runs():
    depth, rgb, T, K = plane_frame(z=2.0)
    vol = plane_grid(max_weight=2.0)
    for _ in range(4):
        vol = integrate(vol, depth, rgb, T, K)
    vol = integrate(vol, depth + 0.05, rgb, T, K)
    i, j, z = dense_axis_voxels(vol)
    k = int(np.argmin(np.abs(z - 2.0)))
    assert float(vol.weight[i, j, k]) == 2.0
    # capped weight 2: new value = (2 * old + obs) / 3
    np.testing.assert_allclose(float(vol.tsdf[i, j, k]), (2 * 0.0 + 0.05 / 0.15) / 3, atol=1e-5)


@pytest.mark.parametrize("layout", ["dense", "sparse"])
def test_same_frame_twice_changes_weight_not_surface(box_clip, layout):
    d, c, T, K = box_clip["depths"][0], box_clip["rgbs"][0], box_clip["poses"][0], box_clip["K"]
    if layout == "dense":
        vol = create_dense((ORIGIN, (4.4, 3.4, 2.9)), VS)
    else:
        vol = create_volume(VS, origin=ORIGIN, capacity=1024)
    once = integrate(vol, d, c, T, K)
    twice = integrate(once, d, c, T, K)
    w1, w2 = np.asarray(once.weight), np.asarray(twice.weight)
    assert w1.max() == 1 and np.all(w2 == 2 * w1)
    np.testing.assert_allclose(np.asarray(twice.tsdf), np.asarray(once.tsdf), atol=1e-6)
    m1, m2 = extract_mesh(once), extract_mesh(twice)
    assert len(m1.faces) > 100 and len(m1.faces) == len(m2.faces)
    np.testing.assert_allclose(m2.vertices, m1.vertices, atol=1e-5)


@pytest.mark.parametrize("bad", [0.0, np.nan, np.inf, -1.0, 50.0])
def test_invalid_depth_is_ignored(bad):
    depth, rgb, T, K = plane_frame(z=2.0)
    vol = plane_grid()
    ref = integrate(vol, depth, rgb, T, K)
    bad_depth = depth.copy()
    bad_depth[:, : depth.shape[1] // 2] = bad  # left half of the image
    out = integrate(vol, bad_depth, rgb, T, K)
    assert np.all(np.isfinite(np.asarray(out.tsdf)))
    x = np.asarray(out.origin)[0] + np.arange(out.tsdf.shape[0]) * VS
    left, right = x < -0.1, x > 0.1  # voxels seen only by the left / right half
    assert np.all(np.asarray(out.weight)[left] == 0)
    np.testing.assert_array_equal(np.asarray(out.weight)[right], np.asarray(ref.weight)[right])
    all_bad = np.full_like(depth, bad)
    untouched = integrate(vol, all_bad, rgb, T, K)
    assert float(untouched.weight.max()) == 0.0
    assert len(extract_mesh(untouched).faces) == 0


def test_out_of_volume_depth_is_ignored():
    depth, rgb, T, K = plane_frame(z=2.0)
    dense = integrate(plane_grid(z0=3.0), depth, rgb, T, K)
    assert float(dense.weight.max()) == 0.0  # the whole grid is behind the wall
    assert len(extract_mesh(dense).faces) == 0
    sparse = create_volume(VS, bounds=((-1, -1, 3.0), (1, 1, 4.0)), capacity=1024)
    sparse = integrate(sparse, depth, rgb, T, K)
    assert int(sparse.num_blocks) == 0
    assert len(extract_mesh(sparse).faces) == 0
    inside = integrate(create_volume(VS, bounds=((-1, -1, 1.0), (1, 1, 3.0)), capacity=1024),
                       depth, rgb, T, K)
    assert int(inside.num_blocks) > 0


def _sparse_as_dense(sparse, dims):
    """(global voxel indices [M, 3], tsdf [M], weight [M], colour [M, 3]) of allocated voxels."""
    used = np.flatnonzero(np.asarray(sparse.used))
    B = sparse.block_size
    r = np.arange(B)
    local = np.stack(np.meshgrid(r, r, r, indexing="ij"), -1).reshape(-1, 3)
    g = (np.asarray(sparse.block_coords)[used][:, None] * B + local).reshape(-1, 3)
    ok = np.all((g >= 0) & (g < dims), axis=1)
    take = lambda a, k: np.asarray(a)[used].reshape((-1,) + k)[ok]
    return g[ok], take(sparse.tsdf, ()), take(sparse.weight, ()), take(sparse.colour, (3,))


def test_block_sparse_equals_dense_on_one_frame(box_clip):
    d, c, T, K = box_clip["depths"][0], box_clip["rgbs"][0], box_clip["poses"][0], box_clip["K"]
    dense = integrate(create_dense((ORIGIN, (4.4, 3.4, 2.9)), VS), d, c, T, K)
    sparse = integrate(create_volume(VS, origin=ORIGIN, capacity=1024), d, c, T, K)
    dims = np.array(dense.tsdf.shape)
    g, t, w, col = _sparse_as_dense(sparse, dims)
    idx = tuple(g.T)
    np.testing.assert_allclose(t, np.asarray(dense.tsdf)[idx], atol=1e-4)
    np.testing.assert_array_equal(w, np.asarray(dense.weight)[idx])
    np.testing.assert_allclose(col, np.asarray(dense.colour)[idx], atol=1e-5)
    # Near-surface voxels of the dense reference lie in allocated blocks (ray sampling may miss
    # the odd block corner, as Open3D's does).
    allocated = np.zeros(dims, bool)
    allocated[idx] = True
    band = (np.asarray(dense.weight) > 0) & (np.abs(np.asarray(dense.tsdf)) < 1)
    assert band.sum() > 1000 and (band & ~allocated).sum() <= 0.002 * band.sum()


def test_block_sparse_matches_dense_on_a_clip(box_clip):
    K = box_clip["K"]
    dense = create_dense((ORIGIN, (4.4, 3.4, 2.9)), VS)
    fusion = TSDFFusion(VS, origin=ORIGIN, capacity=1024)
    for d, c, T in zip(box_clip["depths"], box_clip["rgbs"], box_clip["poses"], strict=True):
        dense = integrate(dense, d, c, T, K)
        fusion.integrate(d, c, T, K)
    g, t, w, _ = _sparse_as_dense(fusion.volume, np.array(dense.tsdf.shape))
    idx = tuple(g.T)
    near = (np.abs(t) < 1) & (w > 0)
    # A block only sees frames that touch it, so free-space (+1) observations from earlier
    # frames can be missing; near the surface the two agree.
    close = np.abs(t[near] - np.asarray(dense.tsdf)[idx][near]) < 1e-4
    assert near.sum() > 10000 and close.mean() > 0.995
    ms, md = fusion.extract_mesh(), extract_mesh(dense)
    assert abs(len(ms.faces) - len(md.faces)) <= 0.01 * len(md.faces)


def test_functional_integrate_leaves_input_intact(box_clip):
    d, c, T, K = box_clip["depths"][0], box_clip["rgbs"][0], box_clip["poses"][0], box_clip["K"]
    vol = create_volume(VS, origin=ORIGIN, capacity=1024)
    out = integrate(vol, d, c, T, K)
    assert int(vol.num_blocks) == 0 and float(vol.weight.max()) == 0
    assert int(out.num_blocks) > 0


def test_full_pool_counts_what_it_could_not_fuse(box_clip):
    d, c, T, K = box_clip["depths"][0], box_clip["rgbs"][0], box_clip["poses"][0], box_clip["K"]
    big = integrate(create_volume(VS, origin=ORIGIN, capacity=1024), d, c, T, K)
    small = integrate(create_volume(VS, origin=ORIGIN, capacity=8), d, c, T, K)
    n = int(big.num_blocks)
    assert n > 8 and int(small.num_blocks) == 8
    assert small.stats.tolist() == [n - 8, 0, 0, 0] and big.stats.tolist() == [0, 0, 0, 0]
    # the eight blocks it kept were fused as in the big pool
    for slot in range(8):
        other = int(np.flatnonzero(np.all(np.asarray(big.block_coords) ==
                                          np.asarray(small.block_coords)[slot], 1))[0])
        np.testing.assert_allclose(np.asarray(small.voxels[slot]), np.asarray(big.voxels[other]),
                                   rtol=1e-6, atol=1e-7)
    few = integrate(create_volume(VS, origin=ORIGIN, capacity=1024, frame_blocks=16), d, c, T, K)
    assert int(few.num_blocks) == 16 and int(few.stats[1]) == n - 16


def test_fusion_driver_matches_functional(box_clip):
    K = box_clip["K"]
    vol = create_volume(VS, origin=ORIGIN, capacity=1024)
    fusion = TSDFFusion(VS, origin=ORIGIN, capacity=1024)
    for d, c, T in zip(box_clip["depths"][:3], box_clip["rgbs"][:3], box_clip["poses"][:3],
                       strict=True):
        vol = integrate(vol, d, c, T, K)
        fusion.integrate(d, c, T, K)
    assert fusion.num_blocks == int(vol.num_blocks) > 0
    snap = jax.tree.map(jnp.copy, fusion.volume)
    for a in ("block_coords", "used", "table", "free", "n_free", "weight"):
        np.testing.assert_array_equal(np.asarray(getattr(snap, a)), np.asarray(getattr(vol, a)))
    # Separately compiled (donated or not): equal up to float32 rounding.
    for a in ("tsdf", "colour"):
        np.testing.assert_allclose(np.asarray(getattr(snap, a)), np.asarray(getattr(vol, a)),
                                   rtol=1e-6, atol=1e-7)


def test_uint8_rgb_is_scaled():
    depth, rgb, T, K = plane_frame(z=2.0)
    vol = plane_grid()
    a = integrate(vol, depth, rgb, T, K)
    b = integrate(vol, depth, np.full(rgb.shape, 64, np.uint8), T, K)
    np.testing.assert_allclose(np.asarray(b.colour), np.asarray(a.colour) * (64 / 255) / 0.25,
                               atol=1e-6)
    # frames that are not NumPy arrays: nested lists
    c = integrate(vol, depth.tolist(), np.full(rgb.shape, 64, np.uint8).tolist(), T, K)
    np.testing.assert_array_equal(np.asarray(c.colour), np.asarray(b.colour))


def test_torch_frames_are_read():
    """A dtype NumPy does not know (a torch uint8 tensor) raised TypeError in the uint8 test."""
    torch = pytest.importorskip("torch")
    depth, rgb, T, K = plane_frame(z=2.0)
    vol = plane_grid()
    b = integrate(vol, depth, np.full(rgb.shape, 64, np.uint8), T, K)
    d = integrate(vol, torch.from_numpy(depth), torch.full(rgb.shape, 64, dtype=torch.uint8),
                  T, K)
    np.testing.assert_array_equal(np.asarray(d.colour), np.asarray(b.colour))


BAD_FRAMES = {
    "depth_rank": (lambda f: dict(f, depth=f["depth"][None]), "depth"),
    "rgb_shape": (lambda f: dict(f, rgb=f["rgb"][:-1]), "rgb"),
    "pose_shape": (lambda f: dict(f, T_wc=f["T_wc"][:3]), "T_wc"),
    "pose_nan": (lambda f: dict(f, T_wc=np.full((4, 4), np.nan)), "T_wc"),
    "K_shape": (lambda f: dict(f, K=f["K"][:2]), "K"),
}


@pytest.mark.parametrize("case", sorted(BAD_FRAMES))
def test_bad_input_raises(case):
    depth, rgb, T, K = plane_frame()
    edit, name = BAD_FRAMES[case]
    frame = edit(dict(depth=depth, rgb=rgb, T_wc=T, K=K))
    for vol in (create_volume(VS, capacity=8), plane_grid()):
        with pytest.raises(ValueError, match=name):
            integrate(vol, **frame)
    with pytest.raises(ValueError, match=name):
        TSDFFusion(VS, capacity=8).integrate(**frame)


@pytest.mark.parametrize("kwargs", [dict(voxel_size=0.0), dict(truncation=-1.0),
                                    dict(depth_min=2.0, depth_max=1.0), dict(capacity=0)])
def test_bad_volume_parameters_raise(kwargs):
    with pytest.raises(ValueError):
        create_volume(**{"voxel_size": 0.05, **kwargs})


def _touched(vol, d, T, K, stride=1):
    """Set of block coordinates a frame allocates."""
    out, *_ = jax.jit(bl.allocate, static_argnames="stride")(
        vol, jnp.asarray(d), jnp.asarray(T, jnp.float32), jnp.asarray(K, jnp.float32), stride)
    return {tuple(c) for c in np.asarray(out.block_coords)[np.asarray(out.used)].tolist()}


def test_touched_blocks_match_a_host_reference(box_clip):
    d, T, K = box_clip["depths"][0], box_clip["poses"][0], box_clip["K"]
    vol = create_volume(VS, origin=ORIGIN, capacity=1024)
    # Host reference: the same ray samples, deduplicated by np.unique.
    keys = np.asarray(jax.jit(lambda d, T: bl.sample_keys(
        vol, d, T, jnp.asarray(K, jnp.float32),
        bl.camera_block(T, vol.origin, vol.voxel_size, vol.block_size), 1))(
            jnp.asarray(d), jnp.asarray(T, jnp.float32)))
    cam = np.asarray(bl.camera_block(jnp.asarray(T, jnp.float32), vol.origin, VS, 8))
    keys = np.unique(keys[keys >= 0])
    ref = {tuple(c) for c in (np.stack([keys >> 20, keys >> 10 & 1023, keys & 1023], -1)
                              - 512 + cam).tolist()}
    assert len(ref) > 50 and _touched(vol, d, T, K) == ref


def test_touch_stride_allocates_a_subset(box_clip):
    d, T, K = box_clip["depths"][0], box_clip["poses"][0], box_clip["K"]
    vol = create_volume(VS, origin=ORIGIN, capacity=1024)
    full = _touched(vol, d, T, K)
    half = _touched(vol, d, T, K, stride=2)
    assert half <= full and len(half) >= 0.9 * len(full) > 50
    with pytest.raises(ValueError, match="depth_max"):
        TSDFFusion(0.001, block_size=4, depth_max=10.0)


def test_bounds_from_frames(box_clip):
    lo, hi = bounds_from_frames(box_clip["depths"], box_clip["poses"], box_clip["K"], margin=0.0)
    room_lo, room_hi = (np.array(b) for b in box_clip["scene"].room)
    assert np.all(np.array(lo) >= room_lo - 1e-3) and np.all(np.array(hi) <= room_hi + 1e-3)
    assert np.all(np.array(hi) - np.array(lo) > 1.5)
