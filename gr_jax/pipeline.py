"""The GeoRefine system over one sequence: poses -> online refinement -> TSDF -> mesh -> eval.

Poses and map points come from a `PoseSource`: ground truth ('oracle' mode, for testing
refinement without SLAM) or an external trajectory file, metric or monocular (then aligned to
the network's scale). The output folder follows docs/design.md's contract; metrics.json is
written last.
"""

from __future__ import annotations

import dataclasses
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from tqdm import tqdm

from gr_jax.config import Config, to_dict
from gr_jax.data.sequence import Sequence
from gr_jax.eval.figures import depth_sheet, save_png, trajectory_top_view
from gr_jax.eval.mesh_metrics import cloud_metrics, mesh_metrics
from gr_jax.eval.report import write_run_report
from gr_jax.eval.trajectory import align_trajectory, trajectory_summary
from gr_jax.mapping import TSDFFusion, save_mesh
from gr_jax.outputs import start_output, write_depth_pngs, write_metrics, write_tum_trajectory
from gr_jax.refine.inputs import has_gt_depth, trajectory_frames
from gr_jax.refine.run import refine_sequence, score


@dataclasses.dataclass(frozen=True)
class PoseSource:
    """Where refinement's poses and map points come from.

    trajectory: TUM file of T_wc (None: ground truth, oracle mode); points: world map points
    .npy [M, 3]; observations: per-frame observation file (`read_observations`); metric: the
    trajectory is in metres (else monocular: poses and points are scale-aligned to the
    network, paper Eq. 1, and ATE is Sim3-aligned). online_slam: a folder: the pRGBD SLAM
    runs inside the refinement loop, fed the refined depth (`gr_jax.slam.online`), and writes
    its files there; its map has the network's scale (no alignment).
    """

    trajectory: str | Path | None = None
    points: str | Path | None = None
    observations: str | Path | None = None
    metric: bool = False
    label: str = "file"  # what the trajectory is (metrics' `source`), e.g. "slam"
    online_slam: str | Path | None = None

    def __post_init__(self):
        if self.trajectory is None and (self.points or self.observations):
            raise ValueError("map points (--points / --observations) need --trajectory")
        if self.online_slam is not None and self.trajectory is not None:
            raise ValueError("an online SLAM makes its own trajectory: no --trajectory with it")

    @property
    def oracle(self) -> bool:
        return self.trajectory is None and self.online_slam is None

    @property
    def name(self) -> str:
        return "ground truth" if self.oracle else self.label

    @property
    def align(self) -> str:
        return "se3" if self.oracle or self.metric else "sim3"

    def check(self, seq: Sequence) -> None:
        """ValueError (one line, what to do) when seq lacks what this source needs."""
        if self.oracle and seq.gt_poses is None:
            raise ValueError(f"{seq.name}: no ground-truth poses for oracle mode; pass --slam, "
                             "or --trajectory FILE (TUM, T_wc) with --observations or --points")
        if self.oracle and not has_gt_depth(seq):
            raise ValueError(f"{seq.name}: no ground-truth depth for oracle map points; pass "
                             "--slam, or --trajectory FILE with --observations or --points")

    def frames(self, seq: Sequence, model, cfg: Config):
        """The refinement inputs (None: refine_sequence's oracle frames)."""
        if self.oracle:
            return None
        if self.online_slam is not None:
            from gr_jax.slam.online import OnlineSlamFrames

            return OnlineSlamFrames(seq, cfg, self.online_slam, model.input_size)
        # the SLAM's own lost frames are reported where it runs
        return trajectory_frames(seq, model.input_size, self.trajectory, self.points,
                                 cfg.refine.max_map_points, observations=self.observations,
                                 warn_unposed=self.label != "slam")


def _fusable(result: dict, k: int, t) -> bool:
    """Frame k's online depth passes tsdf.min_refine_steps and tsdf.max_point_ratio (a result
    without "steps" / "point_ratio" passes that check)."""
    steps, ratio = result.get("steps"), result.get("point_ratio")
    if steps is not None and steps[k] < t.min_refine_steps:
        return False
    if ratio is None or t.max_point_ratio is None or not np.isfinite(ratio[k]):
        return True
    return 1.0 / t.max_point_ratio <= ratio[k] <= t.max_point_ratio


def fused_depth(seq: Sequence, model, result: dict, cfg: Config, batch: int = 8):
    """(result indices k, depth [H, W] per k) of the frames to fuse: every frame_stride-th with
    a pose; the online refined depth of those saved after tsdf.min_refine_steps refinement
    steps and within tsdf.max_point_ratio of their map points (all of them when none is), or
    (tsdf.depth = final) the final model's prediction."""
    ks = [k for k in range(0, len(result["index"]), cfg.tsdf.frame_stride)
          if np.isfinite(result["poses"][k]).all()]
    if cfg.tsdf.depth == "online":
        keep = [k for k in ks if _fusable(result, k, cfg.tsdf)]
        if len(keep) < len(ks) / 2:
            warnings.warn(f"fusion: {len(keep)} of {len(ks)} frames passed tsdf.min_refine_steps "
                          f"/ tsdf.max_point_ratio; fusing {'them' if keep else 'every frame'}",
                          stacklevel=2)
        ks = keep or ks
        return ks, [result["refined"][k] for k in ks]
    depths = []
    for a in range(0, len(ks), batch):
        rgb = np.stack([seq[int(result["index"][k])].rgb for k in ks[a:a + batch]])
        depths += list(np.asarray(model.predict(rgb, params=result["params"])))
    return ks, depths


def fuse(seq: Sequence, result: dict, poses: np.ndarray, cfg: Config, ks, depths,
         progress: bool = True) -> TSDFFusion:
    """TSDF fusion of depths [H, W] of result frames ks with the poses refinement used."""
    t = cfg.tsdf
    fusion = TSDFFusion(t.voxel_size, t.voxel_size * t.truncation_voxels, depth_max=t.depth_max,
                        capacity_blocks=t.capacity_blocks, evict=t.evict,
                        frame_blocks=t.frame_blocks)
    K = np.asarray(seq.intrinsics.K, np.float32)
    for k, d in tqdm(zip(ks, depths, strict=True), total=len(ks), desc="fuse TSDF",
                     disable=not progress, leave=False):
        fusion.integrate(d, seq[int(result["index"][k])].rgb, poses[k], K)
    return fusion


def gt_alignment(seq: Sequence, result: dict, poses: np.ndarray, source: PoseSource):
    """(s, R, t) taking the run's world onto the ground truth's: identity for oracle poses,
    the trajectory's Sim3 / SE3 alignment for estimated ones; None without 3 frames of both."""
    if source.oracle:
        return 1.0, np.eye(3), np.zeros(3)
    if seq.gt_poses is None:
        return None
    gt = seq.gt_poses[result["index"]]
    ok = np.isfinite(poses).all((1, 2)) & np.isfinite(gt).all((1, 2))
    return align_trajectory(poses[ok], gt[ok], source.align) if ok.sum() >= 3 else None


def _mesh_block(seq: Sequence, mesh, result: dict, alignment, cfg: Config) -> dict | None:
    """Mesh accuracy / completeness / F-score against the GT mesh (else a GT point cloud such as
    EuRoC's pointcloud0 scan), in the GT world frame (the mesh of an estimated trajectory is
    moved there by `gt_alignment`)."""
    cloud = seq.gt_points if seq.gt_mesh is None else None
    if (seq.gt_mesh is None and cloud is None) or not len(mesh.vertices) or alignment is None:
        return None
    gt_poses = seq.gt_poses
    s, R, t = alignment
    mesh = mesh.copy()
    mesh.vertices = s * np.asarray(mesh.vertices) @ R.T + t
    views = None
    if gt_poses is not None:
        pick = result["index"][::5]
        depths = [seq[int(i)].depth for i in pick]
        Ts = gt_poses[pick]
        keep = [d is not None and np.isfinite(T).all() for d, T in zip(depths, Ts, strict=True)]
        if any(keep):
            views = (np.stack([d for d, k in zip(depths, keep, strict=True) if k]), Ts[keep],
                     np.asarray(seq.intrinsics.K))
    if cloud is not None:
        m = cloud_metrics(mesh, cloud, tau=cfg.tsdf.tau, views=views)
    else:
        m = mesh_metrics(mesh, seq.gt_mesh, tau=cfg.tsdf.tau, views=views)
    return {k: m[k] for k in ("accuracy", "completeness", "fscore", "tau")}


def _figures(out: Path, seq: Sequence, result: dict, poses: np.ndarray, source: PoseSource,
             alignment) -> list[tuple[str, str]]:
    """depth.png (4 frames) and, for estimated poses, trajectory.png; [(caption, file)]."""
    ks = np.unique(np.linspace(0, len(result["index"]) - 1, 4).round().astype(int))
    frames = [seq[int(result["index"][k])] for k in ks]
    sheet = depth_sheet([f.rgb for f in frames], [f.depth for f in frames],
                        [result["pretrained"][k] for k in ks], [result["refined"][k] for k in ks])
    pictures = [("RGB | GT depth | pretrained | refined", save_png(out / "depth.png", sheet).name)]
    if not source.oracle:
        gt = None if seq.gt_poses is None else seq.gt_poses[result["index"]]
        est = poses[:, :3, 3]
        if alignment is not None:
            s, R, t = alignment
            est = s * est @ R.T + t
        if gt is not None:
            gt = gt[:, :3, 3]
        lost = ~np.isfinite(poses).all((1, 2))
        view = trajectory_top_view(est, gt, lost=lost)
        pictures.append(("trajectory, top view", save_png(out / "trajectory.png", view).name))
    return pictures


def run_pipeline(seq: Sequence, model, cfg: Config, out: str | Path,
                 source: PoseSource | None = None, *, mesh: bool = True,
                 progress: bool = True) -> dict:
    """Refine (and fuse, with mesh=True) over seq, write the output folder; returns metrics."""
    source = source or PoseSource()
    source.check(seq)
    out = start_output(out)
    t0 = time.perf_counter()
    runtime: dict[str, float] = {}
    frames = source.frames(seq, model, cfg)
    result = refine_sequence(seq, model, cfg, frames, progress,
                             scale_align=not (source.oracle or source.metric or
                                              source.online_slam is not None))
    runtime["refine_s"] = time.perf_counter() - t0
    if source.online_slam is not None:
        # the SLAM's poses after its last BA (refinement had each frame's at tracking time);
        # frames it holds lost in the end (a map dropped as too small) are not fused
        slam_summary = frames.finish()
        if not slam_summary["tracked_frames"]:
            raise ValueError(f"{seq.name}: the pRGBD SLAM tracked none of its {len(seq)} frames "
                             f"(see {slam_summary['out']}); the network's depth must be valid "
                             f"(slam.depth_min..depth_max) at >= slam.init_min_triangulated "
                             f"features of a frame")
        result["poses"] = frames.poses[result["index"]].astype(np.float32)
        runtime["slam_fps"] = slam_summary["fps"]
    poses = result["poses"].astype(np.float64)
    stamps = seq.timestamps[result["index"]]

    t1 = time.perf_counter()
    depth = score(seq, result, cfg.eval)
    gt = None if seq.gt_poses is None else seq.gt_poses[result["index"]]
    traj = trajectory_summary(poses, gt, result["index"], source.name, source.align)
    traj["scale_alignment"] = result["scale"]
    alignment = gt_alignment(seq, result, poses, source)
    runtime["eval_s"] = time.perf_counter() - t1

    t1 = time.perf_counter()
    write_depth_pngs(out, stamps, result["refined"], progress)
    write_tum_trajectory(out / "trajectory.txt", stamps, poses)
    runtime["write_s"] = time.perf_counter() - t1

    mesh_block = None
    if mesh:
        t1 = time.perf_counter()
        ks, depths = fused_depth(seq, model, result, cfg)
        fusion = fuse(seq, result, poses, cfg, ks, depths, progress)
        runtime["fuse_s"] = time.perf_counter() - t1
        runtime["fused_frames"] = len(ks)
        t1 = time.perf_counter()
        _stage("extract mesh", progress)
        surface = fusion.extract_mesh()
        save_mesh(surface, out / "mesh.ply")
        runtime["extract_s"] = time.perf_counter() - t1
        t1 = time.perf_counter()
        _stage("mesh metrics", progress and seq.gt_mesh is not None)
        mesh_block = _mesh_block(seq, surface, result, alignment, cfg)
        runtime["eval_s"] += time.perf_counter() - t1
    pictures = _figures(out, seq, result, poses, source, alignment)
    wall = time.perf_counter() - t0
    n = int(len(result["index"]))
    mode = "oracle" if source.oracle else "slam" if source.label == "slam" else "trajectory"
    metrics = {"sequence": seq.name, "mode": mode, "frames": n,
               "depth": None if depth["refined"] is None else
               {k: depth[k] for k in ("pretrained", "refined", "pretrained_median_scaled",
                                      "refined_median_scaled")} | {"frames": depth["frames"]},
               "trajectory": traj, "mesh": mesh_block,
               "runtime": {"wall_s": wall, "fps": n / wall, **runtime},
               "refine_stats": result["stats"], "config": to_dict(cfg)}
    write_run_report(out, metrics, pictures, mesh_written=mesh)
    write_metrics(out, metrics)
    return metrics


def _stage(name: str, show: bool) -> None:
    if show:
        tqdm.write(f"{name} ...", file=sys.stderr)
