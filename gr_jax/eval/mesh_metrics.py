"""Mesh metrics by point sampling: accuracy, completeness, precision, recall, F-score, chamfer.

Both meshes are sampled uniformly by area (seeded). By default each gets 9 * area / tau^2 points
(spacing ~tau / 3, clamped to [50k, 2M]): sparser ground-truth samples alone push precision
down (a 100 m^2 room with 30k samples, ~6 cm apart, scores ~0.8 against itself at 5 cm).
accuracy = mean distance
from predicted samples to the nearest ground-truth sample, completeness = mean distance from
ground-truth samples to the nearest predicted sample; precision / recall = fraction of those
distances below tau; F-score = 2PR / (P + R); chamfer = (accuracy + completeness) / 2 (the
"Chamfer-L1" of Atlas / NICE-SLAM).

The ground-truth mesh of a scene also holds surfaces no camera saw. Pass `views` (the depth maps
and poses of the fused frames) to score completeness and recall only on ground-truth samples
visible in at least one view; accuracy and precision always use the whole ground truth.

An empty predicted mesh gives precision = recall = fscore = 0 and accuracy, completeness and
chamfer = None (JSON null: the distance is undefined). An empty ground truth is a ValueError.
"""

from __future__ import annotations

import numpy as np
import trimesh
from scipy.spatial import cKDTree

MESH_METRIC_NAMES = ("accuracy", "completeness", "precision", "recall", "fscore", "chamfer", "tau")


MIN_POINTS, MAX_POINTS = 50_000, 2_000_000


def default_num_points(mesh: trimesh.Trimesh, tau: float) -> int:
    """9 * area / tau^2 (sample spacing ~tau / 3), clamped to [MIN_POINTS, MAX_POINTS]."""
    n = 9.0 * float(mesh.area) / tau**2 if len(mesh.faces) else 0.0
    return int(np.clip(np.ceil(n), MIN_POINTS, MAX_POINTS))


def sample_points(mesh: trimesh.Trimesh, num_points: int, seed: int = 0) -> np.ndarray:
    """[num_points, 3] points uniform by area on the mesh ([0, 3] for an empty mesh)."""
    if len(mesh.faces) == 0 or mesh.area <= 0:
        return np.zeros((0, 3))
    pts, _ = trimesh.sample.sample_surface(mesh, int(num_points), seed=seed)
    return np.asarray(pts, np.float64)


def visible_mask(points: np.ndarray, depths, T_wcs, K, tol: float) -> np.ndarray:
    """[P] bool: point seen by some view (nearest-pixel depth within tol of the point's z).

    points [P, 3] world; depths [N, H, W] z-depth (0 / non-finite invalid); T_wcs [N, 4, 4].
    """
    depths = np.asarray(depths, np.float64)
    T_wcs = np.asarray(T_wcs, np.float64)
    K = np.asarray(K, np.float64)
    if depths.ndim != 3 or T_wcs.shape != (len(depths), 4, 4) or K.shape != (3, 3):
        raise ValueError(f"views: need depths [N, H, W], T_wcs [N, 4, 4], K [3, 3]; got "
                         f"{depths.shape}, {T_wcs.shape}, {K.shape}")
    H, W = depths.shape[1:]
    seen = np.zeros(len(points), bool)
    for depth, T in zip(depths, T_wcs, strict=True):
        p = (points - T[:3, 3]) @ T[:3, :3]
        z = p[:, 2]
        front = z > 1e-6
        zs = np.where(front, z, 1.0)
        u = np.floor(K[0, 0] * p[:, 0] / zs + K[0, 2] + 0.5)
        v = np.floor(K[1, 1] * p[:, 1] / zs + K[1, 2] + 0.5)
        ok = front & (u >= 0) & (u <= W - 1) & (v >= 0) & (v <= H - 1)
        d = np.zeros(len(points))
        d[ok] = depth[v[ok].astype(np.int64), u[ok].astype(np.int64)]
        seen |= ok & np.isfinite(d) & (d > 0) & (np.abs(d - z) <= tol)
    return seen


def point_metrics(pred: np.ndarray, gt: np.ndarray, tau: float = 0.05,
                  gt_for_accuracy: np.ndarray | None = None) -> dict:
    """The metrics dict from point sets pred [P, 3] and gt [G, 3] (see module docstring).

    gt_for_accuracy: ground-truth points that predicted points are matched against (default gt).
    """
    if not tau > 0:
        raise ValueError(f"tau: must be > 0, got {tau}")
    if len(gt) == 0:
        raise ValueError("gt: no ground-truth points")
    if len(pred) == 0:
        return dict(accuracy=None, completeness=None, precision=0.0, recall=0.0, fscore=0.0,
                    chamfer=None, tau=float(tau))
    ref = gt if gt_for_accuracy is None else gt_for_accuracy
    d_pred, _ = cKDTree(ref).query(pred, workers=-1)
    d_gt, _ = cKDTree(pred).query(gt, workers=-1)
    precision = float(np.mean(d_pred < tau))
    recall = float(np.mean(d_gt < tau))
    f = 2 * precision * recall / (precision + recall) if precision + recall > 0 else 0.0
    acc, comp = float(np.mean(d_pred)), float(np.mean(d_gt))
    return dict(accuracy=acc, completeness=comp, precision=precision, recall=recall, fscore=f,
                chamfer=0.5 * (acc + comp), tau=float(tau))


def mesh_metrics(pred: trimesh.Trimesh, gt: trimesh.Trimesh, *, tau: float = 0.05,
                 num_points: int | None = None, seed: int = 0, views=None,
                 visibility_tol: float | None = None) -> dict:
    """Metrics dict of pred vs gt meshes; views = (depths [N, H, W], T_wcs, K) crops the gt.

    num_points per mesh: None = `default_num_points`. visibility_tol defaults to tau.
    Returns the keys in MESH_METRIC_NAMES.
    """
    if not tau > 0:
        raise ValueError(f"tau: must be > 0, got {tau}")
    if num_points is not None and num_points < 1:
        raise ValueError(f"num_points: must be >= 1, got {num_points}")
    count = lambda m: default_num_points(m, tau) if num_points is None else num_points
    gt_pts = sample_points(gt, count(gt), seed)
    if len(gt_pts) == 0:
        raise ValueError("gt: empty ground-truth mesh")
    pred_pts = sample_points(pred, count(pred), seed + 1)
    return _score_seen(pred_pts, gt_pts, tau, views, visibility_tol)


def _score_seen(pred_pts: np.ndarray, gt_pts: np.ndarray, tau: float, views,
                visibility_tol: float | None) -> dict:
    """point_metrics with completeness / recall on the gt points some view saw (all without
    views) and accuracy / precision on all of them."""
    gt_seen = gt_pts
    if views is not None:
        depths, T_wcs, K = views
        tol = tau if visibility_tol is None else visibility_tol
        gt_seen = gt_pts[visible_mask(gt_pts, depths, T_wcs, K, tol)]
        if len(gt_seen) == 0:
            raise ValueError("views: no ground-truth point is visible in any view")
    return point_metrics(pred_pts, gt_seen, tau, gt_for_accuracy=gt_pts)


def cloud_metrics(pred: trimesh.Trimesh, gt_points: np.ndarray, *, tau: float = 0.05,
                  num_points: int | None = None, seed: int = 0, views=None,
                  visibility_tol: float | None = None) -> dict:
    """`mesh_metrics` against a ground-truth point cloud (a laser scan such as EuRoC's
    pointcloud0) instead of a mesh: the cloud is used as its samples (a seeded subset of
    MAX_POINTS when larger); the scan's own density bounds how high precision can go."""
    if not tau > 0:
        raise ValueError(f"tau: must be > 0, got {tau}")
    gt_pts = np.asarray(gt_points, np.float64).reshape(-1, 3)
    gt_pts = gt_pts[np.isfinite(gt_pts).all(1)]
    if len(gt_pts) == 0:
        raise ValueError("gt_points: empty ground-truth point cloud")
    if len(gt_pts) > MAX_POINTS:
        gt_pts = gt_pts[np.random.default_rng(seed).choice(len(gt_pts), MAX_POINTS,
                                                           replace=False)]
    n = default_num_points(pred, tau) if num_points is None else num_points
    pred_pts = sample_points(pred, n, seed + 1)
    return _score_seen(pred_pts, gt_pts, tau, views, visibility_tol)
