"""Bounded memory: eviction keeps kept blocks exact, meshes still close, overflow is reported."""

import warnings

import numpy as np
import pytest

from gr_jax.mapping import TSDFFusion
from gr_jax.mapping import testing as box

VS = 0.05
ORIGIN = (-0.4, -0.4, -0.4)


@pytest.fixture(scope="module")
def orbit_clip():
    """24 frames at 64x48 circling the box room twice (blocks leave and re-enter the view)."""
    scene = box.BoxRoom()
    K = box.intrinsics(64, 48)
    poses = box.orbit(scene, 24, turns=2.0)
    return [box.render(scene, K, T, 64, 48) + (T,) for T in poses], K, scene


def fuse(frames, K, **kwargs):
    fusion = TSDFFusion(VS, origin=ORIGIN, **kwargs)
    for d, c, T in frames:
        fusion.integrate(d, c, T, K)
    return fusion


def blocks_of(fusion):
    """{block coord: voxels [5, B^3]} of the device pool."""
    v = fusion.volume
    used = np.flatnonzero(np.asarray(v.used))
    return dict(zip(map(tuple, np.asarray(v.block_coords)[used].tolist()),
                    np.asarray(v.voxels)[used], strict=True))


def test_eviction_keeps_kept_blocks_bit_identical(orbit_clip):
    frames, K, _ = orbit_clip
    ref = fuse(frames, K, capacity_blocks=1024, evict=None)
    # Same capacity, so the very same compiled step: bit equality is the right test here.
    fusion = TSDFFusion(VS, origin=ORIGIN, capacity_blocks=1024, evict="host")
    for i, (d, c, T) in enumerate(frames):
        fusion.integrate(d, c, T, K)
        if i in (5, 13):
            assert fusion.evict_farthest(T, n=fusion.num_blocks // 3) > 0
    assert fusion.evictions == 2 and len(fusion.store) > 0
    want, got = blocks_of(ref), blocks_of(fusion)
    kept = [k for k in got if k not in fusion.store.row]
    assert len(kept) > 50
    for k in kept:
        np.testing.assert_array_equal(got[k], want[k])
    # Evicted and re-observed blocks merge back: the mesh is close to the reference's.
    a, b = ref.extract_mesh(), fusion.extract_mesh()
    assert abs(len(a.faces) - len(b.faces)) < 0.05 * len(a.faces)


def test_small_pool_runs_at_fixed_capacity_and_meshes_the_room(orbit_clip):
    frames, K, scene = orbit_clip
    ref = fuse(frames, K, capacity_blocks=1024, evict=None)
    n_ref = ref.num_blocks
    cap = int(0.7 * n_ref)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no overflow warning: eviction made room in time
        small = fuse(frames, K, capacity_blocks=cap)
    s = small.stats
    assert s["evictions"] > 0 and small.num_blocks <= cap and small.volume.capacity == cap
    assert s["overflow_blocks"] == 0 and s["frame_overflow_blocks"] == 0
    assert s["host_blocks"] + s["device_blocks"] >= n_ref
    from gr_jax.eval.mesh_metrics import mesh_metrics

    m = mesh_metrics(small.extract_mesh(), ref.extract_mesh(), tau=VS, num_points=20_000)
    assert m["fscore"] > 0.95, m


def test_overflow_is_reported_never_silent(orbit_clip):
    frames, K, _ = orbit_clip
    with pytest.warns(UserWarning, match="overflow_blocks"):
        fusion = fuse(frames[:4], K, capacity_blocks=16, evict=None)
    assert fusion.stats["overflow_blocks"] > 0 and fusion.num_blocks == 16


def test_drop_mode_counts_dropped_blocks(orbit_clip):
    frames, K, _ = orbit_clip
    fusion = TSDFFusion(VS, origin=ORIGIN, capacity_blocks=1024, evict="drop")
    for i, (d, c, T) in enumerate(frames[:8]):
        fusion.integrate(d, c, T, K)
        if i == 3:
            n = fusion.evict_farthest(T, n=40)
    assert n == 40 and fusion.stats["evicted_dropped"] == 40 and len(fusion.store) == 0


def test_bad_settings_raise():
    with pytest.raises(ValueError, match="evict"):
        TSDFFusion(VS, evict="disk")
    with pytest.raises(ValueError, match="capacity"):
        TSDFFusion(VS, capacity_blocks=8, capacity=8)
