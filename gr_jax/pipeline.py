"""The GeoRefine system over one sequence: poses -> online refinement -> TSDF -> mesh -> eval.

Poses and map points come from ground truth ('oracle' mode) or an external trajectory file
('trajectory' mode); the output folder follows DESIGN.md's contract.
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import cv2
import numpy as np

from gr_jax.config import Config, to_dict
from gr_jax.data.sequence import Sequence
from gr_jax.eval.mesh_metrics import mesh_metrics
from gr_jax.eval.report import format_table
from gr_jax.eval.trajectory import ate, rpe
from gr_jax.geometry.poses_np import quat_from_pose
from gr_jax.mapping import TSDFFusion, save_mesh
from gr_jax.refine.inputs import trajectory_frames
from gr_jax.refine.run import refine_sequence, score, write_depth_pngs


def _colour_depth(d: np.ndarray, d_max: float) -> np.ndarray:
    u8 = np.clip(np.nan_to_num(d) / d_max * 255, 0, 255).astype(np.uint8)
    out = cv2.applyColorMap(u8, cv2.COLORMAP_TURBO)
    out[~(np.isfinite(d) & (d > 0))] = 0
    return out


def depth_figure(seq: Sequence, result: dict, path: Path, n: int = 4) -> None:
    """Rows of RGB | GT depth | pretrained | refined for n evenly spaced frames."""
    rows = []
    d_max = float(np.nanpercentile(result["pretrained"], 99)) * 1.2
    for k in np.linspace(0, len(result["index"]) - 1, n).astype(int):
        f = seq[int(result["index"][k])]
        rgb = cv2.cvtColor((np.clip(f.rgb, 0, 1) * 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
        gt = np.zeros_like(f.depth) if f.depth is None else f.depth
        rows.append(np.hstack([rgb, _colour_depth(gt, d_max),
                               _colour_depth(result["pretrained"][k], d_max),
                               _colour_depth(result["refined"][k], d_max)]))
    cv2.imwrite(str(path), np.vstack(rows))


def fuse(seq: Sequence, result: dict, poses: np.ndarray, cfg: Config) -> TSDFFusion:
    """TSDF fusion of the refined depth with the poses refinement used."""
    t = cfg.tsdf
    fusion = TSDFFusion(t.voxel_size, t.voxel_size * t.truncation_voxels, depth_max=t.depth_max)
    K = np.asarray(seq.intrinsics.K, np.float32)
    for k in range(0, len(result["index"]), t.frame_stride):
        i = int(result["index"][k])
        if np.isfinite(poses[k]).all():
            fusion.integrate(result["refined"][k], seq[i].rgb, poses[k], K)
    return fusion


def run_pipeline(seq: Sequence, model, cfg: Config, out: Path, trajectory: str | None = None,
                 points: str | None = None) -> dict:
    """Run and write everything to `out`; returns the metrics.json dict."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    frames = None
    mode = "oracle"
    if trajectory is not None:
        mode = "trajectory"
        frames = trajectory_frames(seq, model.input_size, trajectory, points,
                                   cfg.refine.max_map_points)
    result = refine_sequence(seq, model, cfg, frames)
    depth = score(seq, result)
    write_depth_pngs(out, seq, result)
    poses = result["poses"].astype(np.float64)
    stamps = seq.timestamps[result["index"]]
    tracked = np.isfinite(poses).all((1, 2))
    trans, quat = quat_from_pose(poses[tracked], "xyzw")
    with open(out / "trajectory.txt", "w") as fh:
        fh.write("# timestamp tx ty tz qx qy qz qw (T_wc)\n")
        for ts, p, q in zip(stamps[tracked], trans, quat, strict=True):
            fh.write(f"{ts:.6f} " + " ".join(f"{v:.9f}" for v in (*p, *q)) + "\n")
    traj = None
    gt = seq.gt_poses
    if gt is not None:
        gt = gt[result["index"]]
        ok = np.isfinite(gt).all((1, 2)) & tracked
        if ok.sum() >= 2:
            a = ate(poses[ok], gt[ok], align="se3")
            r = rpe(poses[ok], gt[ok], delta=1)
            traj = {"ate_rmse": a["rmse"], "rpe_trans": r["trans_rmse"],
                    "rpe_rot_deg": r["rot_rmse_deg"], "align": "se3",
                    "lost_frames": int((~ok).sum())}
    fusion = fuse(seq, result, poses, cfg)
    mesh = fusion.extract_mesh()
    save_mesh(mesh, out / "mesh.ply")
    mesh_block = None
    if seq.gt_mesh is not None and len(mesh.vertices):
        gt_depths = np.stack([seq[int(i)].depth for i in result["index"][::5]])
        views = (gt_depths, poses[::5], np.asarray(seq.intrinsics.K))
        m = mesh_metrics(mesh, seq.gt_mesh, tau=cfg.tsdf.tau, views=views)
        mesh_block = {k: m[k] for k in ("accuracy", "completeness", "fscore", "tau")}
    wall = time.perf_counter() - t0
    metrics = {"sequence": seq.name, "mode": mode, "frames": int(len(result["index"])),
               "depth": {"pretrained": depth["pretrained"], "refined": depth["refined"]},
               "trajectory": traj, "mesh": mesh_block,
               "runtime": {"wall_s": wall, "fps": len(result["index"]) / wall},
               "refine_stats": result["stats"], "config": to_dict(cfg)}
    depth_figure(seq, result, out / "depth.png")
    _report(out, metrics)
    (out / "metrics.json").write_text(json.dumps(metrics, indent=2) + "\n")
    return metrics


def _report(out: Path, m: dict) -> None:
    lines = [f"# gr_jax run: {m['sequence']} ({m['mode']} poses, {m['frames']} frames)\n"]
    if m["depth"]["refined"] is not None:
        rows = [{"depth": k, **m["depth"][k]} for k in ("pretrained", "refined")]
        lines.append(format_table(rows, ["depth", "mae", "abs_rel", "sq_rel", "rmse", "rmse_log",
                                         "delta1", "delta2", "delta3"]))
    if m["trajectory"] is not None:
        lines.append(format_table([m["trajectory"]]))
    if m["mesh"] is not None:
        lines.append(format_table([m["mesh"]]))
    lines.append(format_table([m["runtime"] | m["refine_stats"]], floatfmt=".2f"))
    lines.append("RGB | GT depth | pretrained | refined\n\n![depth](depth.png)\n")
    (out / "report.md").write_text("\n".join(lines))
