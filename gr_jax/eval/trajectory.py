"""Trajectory metrics: ATE RMSE after SE3 / Sim3 / no alignment, RPE over a frame delta."""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.geometry.align import umeyama
from gr_jax.geometry.poses_np import invert_poses, orthonormalize, rotation_angle


def _check_traj(est: np.ndarray, gt: np.ndarray) -> None:
    if est.shape != gt.shape or est.ndim != 3 or est.shape[1:] != (4, 4):
        raise ValueError(f"est {est.shape} and gt {gt.shape} must both be [N, 4, 4]")
    if len(est) < 2:
        raise ValueError(f"need at least 2 poses, got {len(est)}")


def align_trajectory(est, gt, align: str = "sim3") -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) taking est positions onto gt positions; align in {sim3, se3, none}."""
    est = np.asarray(est, np.float64)
    gt = np.asarray(gt, np.float64)
    _check_traj(est, gt)
    if align == "none":
        return 1.0, np.eye(3), np.zeros(3)
    if align not in ("sim3", "se3"):
        raise ValueError(f"align: expected sim3, se3 or none, got {align!r}")
    with jax.enable_x64(True):  # evaluation runs in float64 on the host
        s, R, t = umeyama(jnp.asarray(est[:, :3, 3]), jnp.asarray(gt[:, :3, 3]),
                          with_scale=align == "sim3")
    return float(s), np.asarray(R, np.float64), np.asarray(t, np.float64)


def ate(est, gt, align: str = "sim3") -> dict[str, float]:
    """Absolute trajectory error of positions after alignment: rmse, mean, median, max, scale."""
    est = np.asarray(est, np.float64)
    gt = np.asarray(gt, np.float64)
    s, R, t = align_trajectory(est, gt, align)
    p = s * est[:, :3, 3] @ R.T + t
    e = np.linalg.norm(p - gt[:, :3, 3], axis=1)
    return {"rmse": float(np.sqrt(np.mean(e**2))), "mean": float(e.mean()),
            "median": float(np.median(e)), "max": float(e.max()), "scale": s, "align": align}


def rpe(est, gt, delta: int = 1, scale: float = 1.0, frame_ids=None) -> dict[str, float]:
    """Relative pose error over `delta` frames: translation RMSE (m) and rotation RMSE (deg).

    `scale` multiplies estimated translations first (use the Sim3 scale for monocular runs).
    frame_ids [N] (increasing ints): the sequence index of each pose; pairs are then taken only
    where the two frames really are `delta` apart, so a gap (lost frames) is never measured as
    one step. Without frame_ids the poses are consecutive frames.
    """
    est = np.asarray(est, np.float64)
    gt = np.asarray(gt, np.float64)
    _check_traj(est, gt)
    # rotations as nearest rotation matrices: one solver's float32 drift off SO(3) must not
    # read as rotation error (the poses written to a TUM file are re-orthonormalised too)
    est, gt = orthonormalize(est), orthonormalize(gt)
    if delta < 1:
        raise ValueError(f"delta: expected >= 1, got {delta}")
    ids = np.arange(len(est)) if frame_ids is None else np.asarray(frame_ids, np.int64)
    if ids.shape != (len(est),):
        raise ValueError(f"frame_ids: expected [{len(est)}], got {ids.shape}")
    i = np.arange(len(ids))
    j = np.searchsorted(ids, ids + delta)
    found = j < len(ids)
    found[found] = ids[j[found]] == ids[found] + delta
    i, j = i[found], j[found]
    if len(i) == 0:
        raise ValueError(f"rpe: no pair of poses {delta} frames apart")
    est[:, :3, 3] *= scale
    rel_e = invert_poses(est[i]) @ est[j]
    rel_g = invert_poses(gt[i]) @ gt[j]
    err = invert_poses(rel_g) @ rel_e
    trans = np.linalg.norm(err[:, :3, 3], axis=1)
    rot = np.degrees(rotation_angle(err[:, :3, :3]))
    return {"trans_rmse": float(np.sqrt(np.mean(trans**2))),
            "rot_rmse_deg": float(np.sqrt(np.mean(rot**2))), "delta": delta, "pairs": len(i)}


def trajectory_summary(est, gt, frame_ids, source: str, align: str) -> dict:
    """The `trajectory` block of metrics.json.

    est [N, 4, 4] (NaN rows = lost frames), gt [N, 4, 4] or None (NaN rows = no ground truth),
    frame_ids [N] sequence indices, source in {slam, file, ground truth}, align in {sim3, se3}.
    Error fields are None where they cannot be measured: without ground truth, with fewer than
    3 frames having both, or when the poses are the ground truth itself (oracle mode).
    """
    est = np.asarray(est, np.float64)
    tracked = np.isfinite(est).all((1, 2))
    block = {"source": source, "align": align, "ate_rmse": None, "rpe_trans": None,
             "rpe_rot_deg": None, "scale": None, "tracked_frames": int(tracked.sum()),
             "lost_frames": int((~tracked).sum())}
    if gt is None or source == "ground truth":
        return block
    gt = np.asarray(gt, np.float64)
    ok = tracked & np.isfinite(gt).all((1, 2))
    if ok.sum() < 3:
        return block
    a = ate(est[ok], gt[ok], align=align)
    block.update(ate_rmse=a["rmse"], scale=a["scale"])
    try:
        r = rpe(est[ok], gt[ok], 1, scale=a["scale"], frame_ids=np.asarray(frame_ids)[ok])
        block.update(rpe_trans=r["trans_rmse"], rpe_rot_deg=r["rot_rmse_deg"])
    except ValueError:  # no two consecutive frames both tracked
        pass
    return block
