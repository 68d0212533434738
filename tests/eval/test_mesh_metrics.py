"""Mesh metrics: identical / shifted meshes, empty prediction, visibility cropping."""

import numpy as np
import pytest
import trimesh

from gr_jax.eval.mesh_metrics import (
    MAX_POINTS,
    MESH_METRIC_NAMES,
    MIN_POINTS,
    default_num_points,
    mesh_metrics,
    point_metrics,
    sample_points,
    visible_mask,
)


def square(z=0.0, size=1.0) -> trimesh.Trimesh:
    """Unit square in the plane z."""
    v = np.array([[0, 0, z], [size, 0, z], [size, size, z], [0, size, z]], np.float64)
    return trimesh.Trimesh(v, [[0, 1, 2], [0, 2, 3]], process=False)


def test_identical_meshes_score_perfectly():
    m = mesh_metrics(square(), square(), num_points=20_000)
    assert set(m) == set(MESH_METRIC_NAMES)
    assert m["fscore"] == 1.0 and m["precision"] == 1.0 and m["recall"] == 1.0
    assert m["accuracy"] < 0.01 and m["completeness"] < 0.01 and m["tau"] == 0.05


def test_shift_against_tau():
    near = mesh_metrics(square(0.02), square(), num_points=20_000)
    assert near["fscore"] == 1.0
    np.testing.assert_allclose(near["accuracy"], 0.02, atol=0.003)
    np.testing.assert_allclose(near["chamfer"], 0.5 * (near["accuracy"] + near["completeness"]))
    far = mesh_metrics(square(0.08), square(), num_points=20_000)
    assert far["fscore"] == 0.0 and far["accuracy"] > 0.079


def test_partial_prediction_hurts_recall_not_precision():
    half = trimesh.Trimesh([[0, 0, 0], [0.5, 0, 0], [0.5, 1, 0], [0, 1, 0]],
                           [[0, 1, 2], [0, 2, 3]], process=False)
    m = mesh_metrics(half, square(), num_points=20_000)
    assert m["precision"] == 1.0
    np.testing.assert_allclose(m["recall"], 0.5 + 0.05, atol=0.02)  # tau band past the edge
    np.testing.assert_allclose(m["fscore"], 2 * m["recall"] / (1 + m["recall"]))


def test_point_metrics_exact():
    gt = np.array([[0.0, 0, 0], [1, 0, 0]])
    pred = np.array([[0.0, 0, 0.01], [0, 0, 0.2]])
    m = point_metrics(pred, gt, tau=0.05)
    assert m["precision"] == 0.5 and m["recall"] == 0.5 and m["fscore"] == 0.5
    np.testing.assert_allclose(m["accuracy"], (0.01 + 0.2) / 2)
    np.testing.assert_allclose(m["completeness"], (0.01 + np.hypot(1, 0.01)) / 2)


def test_empty_prediction_and_ground_truth():
    m = mesh_metrics(trimesh.Trimesh(), square())
    assert m["fscore"] == 0.0 and m["precision"] == 0.0 and m["recall"] == 0.0
    assert m["accuracy"] is None and m["completeness"] is None and m["chamfer"] is None
    with pytest.raises(ValueError, match="gt"):
        mesh_metrics(square(), trimesh.Trimesh())
    with pytest.raises(ValueError, match="tau"):
        point_metrics(np.zeros((1, 3)), np.zeros((1, 3)), tau=0.0)


def test_default_sampling_density_follows_area_and_tau():
    big = square(size=20.0)  # 400 m^2
    assert default_num_points(big, 0.05) == min(MAX_POINTS, int(np.ceil(9 * 400 / 0.05**2)))
    assert default_num_points(square(size=10.0), 0.1) == 90_000
    assert default_num_points(square(), 0.05) == MIN_POINTS
    assert default_num_points(trimesh.Trimesh(), 0.05) == MIN_POINTS


def test_sparse_gt_sampling_would_bias_precision():
    # The reason for the default: 2k samples on 25 m^2 (~11 cm apart) wreck precision at 5 cm.
    room = square(size=5.0)
    assert mesh_metrics(room, room, num_points=2_000)["precision"] < 0.7
    assert mesh_metrics(room, room)["precision"] > 0.999


def test_sampling_is_seeded():
    a, b = sample_points(square(), 100, seed=3), sample_points(square(), 100, seed=3)
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sample_points(square(), 100, seed=4))


def test_visibility_crop_restricts_completeness():
    # The camera at z = 2 looks down -z (OpenCV: R flips y and z) at the square z = 0 only over
    # x < 0.5; a second square at z = 0 far away is never seen.
    W, H, f = 40, 40, 40.0
    K = np.array([[f, 0, (W - 1) / 2], [0, f, (H - 1) / 2], [0, 0, 1]])
    T = np.eye(4)
    T[:3, :3] = np.diag([1.0, -1.0, -1.0])
    T[:3, 3] = [0.25, 0.5, 2.0]
    depth = np.full((H, W), 2.0, np.float32)
    u = np.arange(W)
    x_world = 0.25 + (u - K[0, 2]) / f * 2.0
    depth[:, x_world > 0.5] = 0.0  # invalid beyond x = 0.5
    pts = np.array([[0.25, 0.5, 0.0], [0.75, 0.5, 0.0], [0.25, 0.5, 1.0], [0.25, 0.5, -0.5]])
    assert list(visible_mask(pts, depth[None], T[None], K, tol=0.05)) == [True, False, False,
                                                                          False]
    gt = trimesh.util.concatenate([square(), square(size=1.0).apply_translation([5, 0, 0])])
    half = trimesh.Trimesh([[0, 0, 0], [0.5, 0, 0], [0.5, 1, 0], [0, 1, 0]],
                           [[0, 1, 2], [0, 2, 3]], process=False)
    m = mesh_metrics(half, gt, num_points=20_000, views=(depth[None], T[None], K))
    assert m["recall"] > 0.95 and m["fscore"] > 0.95
    assert mesh_metrics(half, gt, num_points=20_000)["recall"] < 0.3
    with pytest.raises(ValueError, match="views"):
        mesh_metrics(half, gt, views=(depth, T, K))


def test_cloud_metrics_scores_a_mesh_against_a_scan():
    """A ground-truth point cloud (EuRoC's pointcloud0) stands in for the mesh: a mesh against
    a dense scan of itself scores ~1; moved by 2 tau it scores ~0."""
    import trimesh as tm

    from gr_jax.eval.mesh_metrics import cloud_metrics

    box = tm.creation.box(extents=(2.0, 1.5, 1.0))
    scan, _ = tm.sample.sample_surface(box, 200_000, seed=3)
    m = cloud_metrics(box, scan, tau=0.05)
    assert m["fscore"] > 0.99 and m["accuracy"] < 0.02
    moved = box.copy()
    moved.apply_translation((0.1, 0.0, 0.0))
    far = cloud_metrics(moved, scan + np.array([0.0, 0.0, 0.3]), tau=0.05)
    assert far["fscore"] < 0.5
    with pytest.raises(ValueError, match="empty"):
        cloud_metrics(box, np.zeros((0, 3)))
