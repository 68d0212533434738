"""Domain-randomised training rooms: deterministic, disjoint from val/test, valid views,
rendered once and read back from the cache."""

import dataclasses

import numpy as np
import pytest

from gr_jax.data.synthetic import randomize as R
from gr_jax.data.synthetic.primitives import scene_clearance
from gr_jax.data.synthetic.scenes import make_scene
from gr_jax.data.synthetic.splits import get_spec, list_sequences


def test_room_params_deterministic_varied_and_disjoint_from_splits():
    assert R.room_params(7) == R.room_params(7)
    ps = [R.room_params(i) for i in range(200)]
    assert {p.size_class for p in ps} == set(R.ROOM_CLASSES)
    assert {p.style for p in ps} == {"furnished", "lowtex", "open"}
    sizes = np.array([p.room_size for p in ps])
    assert sizes[:, 0].min() < 4.0 and sizes[:, 0].max() > 12.0
    assert sizes[:, 2].min() < 2.6 and sizes[:, 2].max() > 4.5
    split_seeds = {get_spec(s, n).room_seed for s in ("train", "val", "test")
                   for n in list_sequences(s)}
    assert not split_seeds & {p.seed for p in ps}


def test_clutter_one_is_the_split_room_and_more_clutter_adds_items():
    a, b = make_scene(1003), make_scene(1003, clutter=1.0)
    for f in dataclasses.fields(a):
        if f.name != "tex_size":
            np.testing.assert_array_equal(getattr(a, f.name), getattr(b, f.name))
    busy = make_scene(1003, room_size=(9.0, 8.0, 3.5), clutter=2.5)
    calm = make_scene(1003, room_size=(9.0, 8.0, 3.5), clutter=0.5)
    assert int(np.sum(busy.active)) > int(np.sum(calm.active))


def test_views_inside_free_space_with_varied_heights():
    p = R.room_params(5)
    scene = R.room_scene(p)
    rng = np.random.default_rng(0)
    views = [R.sample_view(rng, scene) for _ in range(30)]
    room = np.asarray(scene.room)
    pos = np.array([T[:3, 3] for T, _ in views])
    assert np.all(pos > 0) and np.all(pos < room)
    assert np.all(scene_clearance(scene, pos) >= 0.15 - 1e-9)
    for T, _ in views:
        np.testing.assert_allclose(T[:3, :3] @ T[:3, :3].T, np.eye(3), atol=1e-9)
    assert len({m for _, m in views}) >= 3
    assert pos[:, 2].max() - pos[:, 2].min() > 1.0


def test_load_room_renders_once_then_reads_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GR_JAX_CACHE", str(tmp_path))
    seq = R.load_room("dr_0003", 32, 16, 2)
    assert len(seq) == 2
    f = seq[1]
    assert f.rgb.shape == (16, 32, 3) and f.depth.shape == (16, 32)
    assert np.all(f.depth > 0) and np.all(np.isfinite(f.depth))
    assert f.rgb.dtype == np.float32 and 0 <= f.rgb.min() and f.rgb.max() <= 1
    folder = R.room_folder("dr_0003", 32, 16, 2)
    stamp = (folder / "rgb.npy").stat().st_mtime_ns
    again = R.load_room("dr_0003", 32, 16, 2)
    assert (folder / "rgb.npy").stat().st_mtime_ns == stamp  # read, not re-rendered
    np.testing.assert_array_equal(again[1].rgb, f.rgb)
    src = R.RandomizedSource(rooms=3, views=2)
    assert src.list_sequences("train") == ["dr_0000", "dr_0001", "dr_0002"]
    assert src.list_sequences("test") == list_sequences("test")
    with pytest.raises(ValueError, match="dr_NNNN"):
        R.load_room("room_000", 32, 16, 2)
