"""Named splits and the cached `load_sequence` (small images, few frames)."""

import numpy as np
import pytest
import trimesh

from gr_jax.data.sequence import Sequence
from gr_jax.data.synthetic import list_sequences, load_sequence, scene_mesh
from gr_jax.data.synthetic.dataset import sequence_folder, spec_scene
from gr_jax.data.synthetic.splits import get_spec
from gr_jax.data.synthetic.textures import PHOTO_GROUPS

REQUIRED = {"handheld", "mav", "fast", "lowtex", "degenerate_rotation", "degenerate_static"}


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv("GR_JAX_CACHE", str(tmp_path))
    return tmp_path


def test_splits_are_named_and_disjoint():
    assert REQUIRED <= set(list_sequences("test"))
    assert len(list_sequences("train")) >= 40
    # val holds one sequence of each kind test has, under the same names; the demo's is first
    assert set(list_sequences("val")) == set(list_sequences("test"))
    assert list_sequences("val")[0] == "mav"
    specs = {s: [get_spec(s, n) for n in list_sequences(s)] for s in ("train", "val", "test")}
    rooms = {s: {x.room_seed for x in v} for s, v in specs.items()}
    assert not rooms["train"] & rooms["test"] and not rooms["val"] & rooms["test"]
    assert all(x.texture_group == s for s, v in specs.items() for x in v)
    assert not set(PHOTO_GROUPS["train"]) & set(PHOTO_GROUPS["test"])
    assert all(300 <= x.num_frames <= 600 for x in specs["test"] + specs["val"])
    for name in list_sequences("val"):  # the same kind of motion and room as its test twin
        v, t = get_spec("val", name), get_spec("test", name)
        assert (v.motion, v.style, v.exposure > 0) == (t.motion, t.style, t.exposure > 0)
        assert v.motion_seed != t.motion_seed and (v.mav_start != t.mav_start
                                                   or v.motion != "mav")


def test_unknown_names_raise():
    with pytest.raises(ValueError, match="split"):
        list_sequences("nope")
    with pytest.raises(ValueError, match="name"):
        load_sequence("test", "nope")


def test_load_sequence_renders_caches_and_reads_back(cache):
    seq = load_sequence("test", "degenerate_static", width=64, height=48, num_frames=6,
                        progress=False)
    assert isinstance(seq, Sequence) and len(seq) == 6
    folder = sequence_folder("test", "degenerate_static", 64, 48, 6)
    assert (folder / "rgb.npy").is_file() and (folder / "meta.json").is_file()
    assert not list(folder.parent.glob("*.tmp-*"))
    np.testing.assert_allclose(np.diff(seq.timestamps), 1 / 30.0)
    f = seq[3]
    assert f.rgb.shape == (48, 64, 3) and f.rgb.dtype == np.float32
    assert 0 <= f.rgb.min() and f.rgb.max() <= 1 and f.rgb.std() > 0.02
    assert f.depth.shape == (48, 64) and np.all(f.depth > 0)
    np.testing.assert_allclose(f.T_wc[:3, :3] @ f.T_wc[:3, :3].T, np.eye(3), atol=1e-9)
    assert f.imu.shape[1] == 7 and np.all(f.imu[:, 0] <= f.timestamp)
    np.testing.assert_allclose(np.diff(seq.imu[:, 0]), 1 / 200.0)
    assert seq.T_cam_imu.shape == (4, 4) and isinstance(seq.gt_mesh, trimesh.Trimesh)
    # bit equality below: the cache stores the rendered arrays, and a fresh render runs the
    # same per-frame jitted kernel on the same poses
    again = load_sequence("test", "degenerate_static", width=64, height=48, num_frames=6)
    assert np.array_equal(np.asarray(again.images), np.asarray(seq.images))
    assert np.array_equal(again.gt_poses, seq.gt_poses)
    fresh = load_sequence("test", "degenerate_static", width=64, height=48, num_frames=6,
                          cache=False, progress=False)
    assert np.array_equal(np.asarray(fresh.depths), np.asarray(seq.depths))


def test_shorter_sequence_is_a_prefix(cache):
    long = load_sequence("train", "room_001", width=64, height=48, num_frames=5, progress=False)
    short = load_sequence("train", "room_001", width=64, height=48, num_frames=2,
                          progress=False)
    assert np.array_equal(short.gt_poses, long.gt_poses[:2])
    assert np.array_equal(np.asarray(short.depths), np.asarray(long.depths[:2]))
    # the sensor (gain, vignetting, noise) and the IMU too, not only the geometry: one grey
    # level of slack for the rounding of separately dispatched renders
    diff = np.abs(np.asarray(short.images, int) - np.asarray(long.images[:2], int))
    assert diff.max() <= 1, diff.max()
    np.testing.assert_array_equal(short.imu, long.imu[: len(short.imu)])
    assert short.imu[-1, 0] <= short.timestamps[-1] + 0.1 + 1e-9


def test_short_cache_from_before_the_prefix_rule_is_rerendered(cache):
    import json
    seq = load_sequence("train", "room_003", width=64, height=48, num_frames=2, progress=False)
    folder = sequence_folder("train", "room_003", 64, 48, 2)
    info = json.loads((folder / "meta.json").read_text())
    assert info["canonical_prefix"] is True
    del info["canonical_prefix"]
    (folder / "meta.json").write_text(json.dumps(info))
    np.save(folder / "rgb.npy", np.zeros_like(np.asarray(seq.images)))  # marks the old render
    again = load_sequence("train", "room_003", width=64, height=48, num_frames=2,
                          progress=False)
    assert np.asarray(again.images).any()
    assert json.loads((folder / "meta.json").read_text())["canonical_prefix"] is True


def test_stale_cache_is_rerendered(cache):
    seq = load_sequence("train", "room_002", width=64, height=48, num_frames=2, progress=False)
    folder = sequence_folder("train", "room_002", 64, 48, 2)
    (folder / "meta.json").write_text('{"version": -1}')
    again = load_sequence("train", "room_002", width=64, height=48, num_frames=2,
                          progress=False)
    assert np.array_equal(np.asarray(again.images), np.asarray(seq.images))
    assert '"version": -1' not in (folder / "meta.json").read_text()


def test_gt_mesh_spans_the_room():
    scene = spec_scene(get_spec("test", "handheld"))
    mesh = scene_mesh(scene)
    np.testing.assert_allclose(mesh.bounds[1], np.asarray(scene.room), atol=1e-5)
    np.testing.assert_allclose(mesh.bounds[0], 0.0, atol=1e-5)
