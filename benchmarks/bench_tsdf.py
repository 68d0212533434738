"""TSDF fusion benchmark: gr_jax block-sparse TSDF vs Open3D on the same ground-truth frames.

The synthetic `test/handheld` sequence (`--scene boxroom`: the analytic box room), 320x240, 2 cm
voxels, truncation 3 voxels (6 cm), depth range [0.1, 10] m. Prints one JSON object per line:
integrate_fps (steady state: a fresh volume after a warm-up pass, including the driver's block
allocation), extract_s, fscore (@5 cm against the scene mesh, completeness on the ground-truth
surface visible in the frames). Open3D's `t.geometry.VoxelBlockGrid` (block resolution 8,
extraction weight threshold 1 = ours) is the baseline when importable; its legacy
`ScalableTSDFVolume` is reported too. Timings are medians over rounds that alternate the two.
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np
import trimesh

from gr_jax.eval.mesh_metrics import mesh_metrics
from gr_jax.mapping import TSDFFusion
from gr_jax.mapping import testing as box

VOXEL = 0.02
TRUNC_VOXELS = 3.0
DEPTH_MAX = 10.0
W, H = 320, 240


def synthetic_clip(num_frames: int):
    """(case name, frames [(depth, rgb, T_wc)], K, ground-truth mesh) of synthetic test/handheld."""
    from gr_jax.data.synthetic import load_sequence

    seq = load_sequence("test", "handheld", width=W, height=H, num_frames=num_frames)
    frames = [(f.depth, f.rgb, f.T_wc) for f in (seq[i] for i in range(len(seq)))]
    K = np.asarray(seq.intrinsics.K, np.float64)
    return f"synthetic_test_handheld_{W}x{H}_{num_frames}f_2cm", frames, K, seq.gt_mesh


def box_room_clip(num_frames: int):
    """(case name, frames [(depth, rgb, T_wc)], K, ground-truth mesh) of the analytic box room."""
    scene = box.BoxRoom()
    K = box.intrinsics(W, H)
    poses = box.orbit(scene, num_frames)
    frames = [box.render(scene, K, T, W, H) + (T,) for T in poses]
    return f"boxroom_{W}x{H}_{num_frames}f_2cm", frames, K, scene.mesh()


def run_ours(frames, K):
    """(seconds for the pass, fusion) integrating every frame into a fresh volume."""
    fusion = TSDFFusion(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX)
    t0 = time.perf_counter()
    for depth, rgb, T in frames:
        fusion.integrate(depth, rgb, T, K)
    fusion.volume.tsdf.block_until_ready()
    return time.perf_counter() - t0, fusion


def run_open3d_vbg(o3d, frames, K):
    """(seconds for the pass, VoxelBlockGrid) with Open3D's tensor VoxelBlockGrid on CPU."""
    o3c = o3d.core
    grid = o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight", "color"),
        attr_dtypes=(o3c.float32, o3c.float32, o3c.float32), attr_channels=((1), (1), (3)),
        voxel_size=VOXEL, block_resolution=8, block_count=20000, device=o3c.Device("CPU:0"))
    intr = o3c.Tensor(K, o3c.float64)
    t0 = time.perf_counter()
    for depth, rgb, T in frames:
        d = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(depth[..., None])))
        c = o3d.t.geometry.Image(o3c.Tensor(np.ascontiguousarray(rgb)))
        extr = o3c.Tensor(np.linalg.inv(T), o3c.float64)
        coords = grid.compute_unique_block_coordinates(d, intr, extr, 1.0, DEPTH_MAX,
                                                       TRUNC_VOXELS)
        grid.integrate(coords, d, c, intr, extr, 1.0, DEPTH_MAX, TRUNC_VOXELS)
    return time.perf_counter() - t0, grid


def run_open3d_legacy(o3d, frames, K):
    """(seconds for the pass, ScalableTSDFVolume) with Open3D's legacy pipeline."""
    vol = o3d.pipelines.integration.ScalableTSDFVolume(
        voxel_length=VOXEL, sdf_trunc=TRUNC_VOXELS * VOXEL,
        color_type=o3d.pipelines.integration.TSDFVolumeColorType.RGB8)
    intr = o3d.camera.PinholeCameraIntrinsic(W, H, K[0, 0], K[1, 1], K[0, 2], K[1, 2])
    t0 = time.perf_counter()
    for depth, rgb, T in frames:
        rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(
            o3d.geometry.Image(np.ascontiguousarray((rgb * 255).astype(np.uint8))),
            o3d.geometry.Image(np.ascontiguousarray(depth)), depth_scale=1.0,
            depth_trunc=DEPTH_MAX, convert_rgb_to_intensity=False)
        vol.integrate(rgbd, intr, np.linalg.inv(T))
    return time.perf_counter() - t0, vol


def to_trimesh(vertices, triangles) -> trimesh.Trimesh:
    return trimesh.Trimesh(np.asarray(vertices, np.float64), np.asarray(triangles), process=False)


def timed(fn):
    t0 = time.perf_counter()
    out = fn()
    return time.perf_counter() - t0, out


def emit(case, metric, value, unit, **baseline):
    print(json.dumps(dict(bench="tsdf", case=case, metric=metric, value=value, unit=unit,
                          **baseline)), flush=True)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true", help="30 frames, one timed round")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--scene", choices=("synthetic", "boxroom"), default="synthetic")
    args = ap.parse_args()
    n = args.frames or (30 if args.quick else 100)
    rounds = args.rounds or (1 if args.quick else 3)
    clip = synthetic_clip if args.scene == "synthetic" else box_room_clip
    case, frames, K, gt = clip(n)
    views = (np.stack([f[0] for f in frames]), np.stack([f[2] for f in frames]), K)
    try:
        import open3d as o3d
    except ImportError as e:
        o3d, o3d_error = None, f"open3d not importable ({e}); pip install '.[bench]'"

    run_ours(frames, K)  # warm-up: compiles every kernel and bucket
    if o3d is not None:
        run_open3d_vbg(o3d, frames, K)
    ours_s, o3d_s, legacy_s = [], [], []
    for _ in range(rounds):
        s, fusion = run_ours(frames, K)
        ours_s.append(s)
        if o3d is not None:
            s, grid = run_open3d_vbg(o3d, frames, K)
            o3d_s.append(s)
    ext_s, mesh = timed(fusion.extract_mesh)
    f_ours = mesh_metrics(mesh, gt, views=views)["fscore"]

    if o3d is None:
        base = dict(baseline="open3d VoxelBlockGrid", baseline_value=None, baseline_note=o3d_error)
        bases = dict(integrate_fps=base, extract_s=base, fscore=base)
    else:
        o3d_ext, o3d_mesh = timed(lambda: grid.extract_triangle_mesh(weight_threshold=1.0))
        o3d_tm = to_trimesh(o3d_mesh.vertex.positions.numpy(), o3d_mesh.triangle.indices.numpy())
        f_o3d = mesh_metrics(o3d_tm, gt, views=views)["fscore"]
        name = f"open3d {o3d.__version__} VoxelBlockGrid"
        bases = dict(integrate_fps=dict(baseline=name, baseline_value=n / statistics.median(o3d_s)),
                     extract_s=dict(baseline=name, baseline_value=o3d_ext),
                     fscore=dict(baseline=name, baseline_value=f_o3d))
    emit(case, "integrate_fps", n / statistics.median(ours_s), "frames/s", **bases["integrate_fps"])
    emit(case, "extract_s", ext_s, "s", **bases["extract_s"])
    emit(case, "fscore", f_ours, "F@5cm", **bases["fscore"])
    emit(case, "blocks", fusion.num_blocks, "blocks")

    if o3d is not None:
        name = f"open3d {o3d.__version__} ScalableTSDFVolume"
        for _ in range(rounds):
            s, vol = run_open3d_legacy(o3d, frames, K)
            legacy_s.append(s)
        legacy = vol.extract_triangle_mesh()
        verts, tris = np.asarray(legacy.vertices), np.asarray(legacy.triangles)
        fps = n / statistics.median(legacy_s)
        empty = "extract_triangle_mesh returned an empty mesh (as in DESIGN.md on this machine)"
        note = dict(baseline_note=f"{empty}: its speed is not a usable figure") if len(tris) == 0 \
            else {}
        emit(case, "integrate_fps", n / statistics.median(ours_s), "frames/s", baseline=name,
             baseline_value=fps, **note)
        if len(tris) == 0:
            emit(case, "fscore", f_ours, "F@5cm", baseline=name, baseline_value=None,
                 baseline_note=empty)
        else:
            f_legacy = mesh_metrics(to_trimesh(verts, tris), gt, views=views)["fscore"]
            emit(case, "fscore", f_ours, "F@5cm", baseline=name, baseline_value=f_legacy)


if __name__ == "__main__":
    main()
