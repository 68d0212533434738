"""TSDF fusion benchmark: gr_jax block-sparse TSDF vs Open3D on the same ground-truth frames.

Main case: the synthetic `test/handheld` sequence (`--sequence SPLIT/NAME` another; `--scene
boxroom`: the analytic box room),
320x240, 2 cm voxels, truncation 3 voxels (6 cm), depth range [0.1, 10] m. Prints one JSON
object per line: integrate_fps (steady state: a fresh volume after a warm-up pass, including
the driver's allocation; each system's volume is built before its clock starts, and create_s
is that build), extract_s, fscore (@5 cm against the scene mesh, completeness on the
ground-truth surface visible in the frames). Open3D's `t.geometry.VoxelBlockGrid` (block
resolution 8, extraction weight threshold 1 = ours) is the baseline when importable; its legacy
`ScalableTSDFVolume` is reported too. Timings are medians over rounds that alternate the two,
each timed pass after 1 s idle; each round's fresh volume is also meshed, extract_s being the
median of those extractions.

The machine load (`os.getloadavg()`, per core) is printed with every number. A ratio to Open3D
is not a ratio of the two systems when other work runs beside them (Open3D's threads suffer more
from a busy machine than one JAX process): the baseline value is withheld unless `--force` when
the load exceeds 0.5 per core when the bench starts, or when other processes use more than
0.1 of each core during any timed pass (busy time in /proc/stat less this process's own; the
load average also counts this bench's own threads, which a long run drives past 0.5 per core by
itself).

Long case (`--long-frames`, default 2000; `--quick` 300): real MAV motion (EuRoC MH_04) through
a large pillared hall, a fixed pool of `--capacity` blocks with eviction of far blocks; prints
the rates of the first and last 200 frames, peak RSS, pool and host-store sizes and counters.
`--profile` prints the per-stage cost of one frame (CPU ms, each stage jitted alone).
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import json
import os
import resource
import statistics
import time

import numpy as np
import trimesh

from gr_jax.data.open import synthetic_name
from gr_jax.eval.mesh_metrics import mesh_metrics
from gr_jax.mapping import TSDFFusion
from gr_jax.mapping import testing as box

VOXEL = 0.02
TRUNC_VOXELS = 3.0
DEPTH_MAX = 10.0
W, H = 320, 240
# main case: both systems start with room for this many blocks (Open3D's block_count; gr_jax's
# pool, past which it evicts to host: TSDFFusion's default 8192 made a 300-frame fast pan of
# test/fast evict 10 times and mesh through the host merge)
POOL_BLOCKS = 20000


def synthetic_clip(num_frames: int, sequence: str = "test/handheld"):
    """(case name, frames [(depth, rgb, T_wc)], K, ground-truth mesh) of a synthetic sequence
    (SPLIT/NAME)."""
    from gr_jax.data.synthetic import load_sequence

    split, name = sequence.split("/")
    seq = load_sequence(split, name, width=W, height=H, num_frames=num_frames)
    frames = [(f.depth, f.rgb, f.T_wc) for f in (seq[i] for i in range(len(seq)))]
    K = np.asarray(seq.intrinsics.K, np.float64)
    return f"synthetic_{split}_{name}_{W}x{H}_{len(frames)}f_2cm", frames, K, seq.gt_mesh


def box_room_clip(num_frames: int):
    """(case name, frames [(depth, rgb, T_wc)], K, ground-truth mesh) of the analytic box room."""
    scene = box.BoxRoom()
    K = box.intrinsics(W, H)
    poses = box.orbit(scene, num_frames)
    frames = [box.render(scene, K, T, W, H) + (T,) for T in poses]
    return f"boxroom_{W}x{H}_{num_frames}f_2cm", frames, K, scene.mesh()


def run_ours(frames, K, touch_stride: int | None = None):
    """(seconds for the pass, fusion) integrating every frame into a fresh volume (blocks
    allocated from every touch_stride-th pixel; None: TSDFFusion's default)."""
    kw = {} if touch_stride is None else {"touch_stride": touch_stride}
    fusion = TSDFFusion(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX,
                        capacity_blocks=POOL_BLOCKS, **kw)
    # the pool (20000 blocks, 205 MB) is zeroed asynchronously, 0.14-0.18 s here: done before
    # the clock starts, as Open3D's grid is built before its clock (until 2026-12-25 the
    # zeroing ran into the timed pass, which then read ~15 % slower)
    fusion.volume.voxels.block_until_ready()
    t0 = time.perf_counter()
    for depth, rgb, T in frames:
        fusion.integrate(depth, rgb, T, K)
    fusion.volume.tsdf.block_until_ready()
    return time.perf_counter() - t0, fusion


def open3d_grid(o3d):
    """An empty Open3D VoxelBlockGrid with room for POOL_BLOCKS blocks (the main case's)."""
    o3c = o3d.core
    return o3d.t.geometry.VoxelBlockGrid(
        attr_names=("tsdf", "weight", "color"),
        attr_dtypes=(o3c.float32, o3c.float32, o3c.float32), attr_channels=((1), (1), (3)),
        voxel_size=VOXEL, block_resolution=8, block_count=POOL_BLOCKS, device=o3c.Device("CPU:0"))


def create_seconds(o3d, reps: int = 3) -> tuple[float, float | None]:
    """Median seconds to build each system's empty volume of the main case, outside the timed
    integration passes (gr_jax's includes zeroing its pool)."""
    ours, theirs = [], []
    for _ in range(reps):
        t0 = time.perf_counter()
        fusion = TSDFFusion(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX,
                            capacity_blocks=POOL_BLOCKS)
        fusion.volume.voxels.block_until_ready()
        ours.append(time.perf_counter() - t0)
        del fusion
        if o3d is not None:
            t0 = time.perf_counter()
            grid = open3d_grid(o3d)
            theirs.append(time.perf_counter() - t0)
            del grid
    return statistics.median(ours), statistics.median(theirs) if theirs else None


def run_open3d_vbg(o3d, frames, K):
    """(seconds for the pass, VoxelBlockGrid) with Open3D's tensor VoxelBlockGrid on CPU."""
    o3c = o3d.core
    grid = open3d_grid(o3d)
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


def load_per_core() -> float:
    """1-minute load average divided by the cores this process may use."""
    return os.getloadavg()[0] / len(os.sched_getaffinity(0))


class Load:
    """The highest 1-minute load per core seen at the calls of `.sample()`; `start`: the load
    when the bench started (set by main before the bench's own work raises it)."""

    def __init__(self) -> None:
        self.peak = self.start = load_per_core()

    def sample(self) -> float:
        self.peak = max(self.peak, load_per_core())
        return self.peak


class Others:
    """CPU used by other processes during the timed passes, per core: the machine's busy time
    (/proc/stat) less this process's own (all its threads, Open3D's included), over the pass's
    wall time. The 1-minute load average counts this bench's own threads too, and a long run
    raises it past 0.5 per core by itself; what slows one system against the other is work
    beside them, which this measures."""

    def __init__(self) -> None:
        self.peak = 0.0
        self._hz = os.sysconf("SC_CLK_TCK")

    def _busy_s(self) -> float | None:
        try:
            with open("/proc/stat") as f:
                v = [int(x) for x in f.readline().split()[1:]]
        except (OSError, ValueError):
            return None
        return (sum(v[:8]) - v[3] - v[4]) / self._hz  # all but idle and iowait

    def timed(self, fn):
        """(seconds, fn()) with the other processes' CPU per core over it noted in peak."""
        b0, o0 = self._busy_s(), os.times()
        wall, out = timed(fn)
        b1, o1 = self._busy_s(), os.times()
        if b0 is not None and b1 is not None and wall > 0:
            own = (o1.user + o1.system) - (o0.user + o0.system)
            self.peak = max(self.peak, max(b1 - b0 - own, 0.0) / wall / os.cpu_count())
        return wall, out


LOAD = Load()
OTHERS = Others()
MAX_LOAD = 0.5  # 1-minute load per core when the bench starts
MAX_OTHERS = 0.1  # other processes' CPU per core during any timed pass
# idle seconds before each timed pass: a pass started right after Open3D's ran at 96-116
# frames/s against 90-159 one second later (its worker threads linger), so each system
# starts from an idle machine
SETTLE_S = 1.0


def emit(case, metric, value, unit, **extra):
    print(json.dumps(dict(bench="tsdf", case=case, metric=metric, value=value, unit=unit,
                          load_per_core=round(LOAD.sample(), 2), **extra)), flush=True)


def busy() -> str | None:
    """Why the machine was too busy for a ratio of the two systems, or None."""
    why = []
    if LOAD.start > MAX_LOAD:
        why.append(f"load {LOAD.start:.2f} per core > {MAX_LOAD} when the bench started")
    if OTHERS.peak > MAX_OTHERS:
        why.append(f"other processes used {OTHERS.peak:.2f} of each core > {MAX_OTHERS} during "
                   "a timed pass")
    return "; ".join(why) or None


def versus(name: str, value, force: bool, rounds: list | None = None) -> dict:
    """Baseline fields (with its per-round values when given), withheld (null + note) when the
    machine was too busy for a ratio."""
    why = busy()
    if why is None or force:
        note = {} if why is None else dict(baseline_note=f"--force: {why}; not a ratio of the "
                                                         "systems")
        more = {} if rounds is None else dict(baseline_rounds=rounds)
        return dict(baseline=name, baseline_value=value, **more, **note)
    return dict(baseline=name, baseline_value=None,
                baseline_note=f"withheld: {why}; --force prints it")


def rss_mb() -> float:
    """Current resident set size in MiB."""
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024


def profile_stages(frames, K, case: str) -> None:
    """Per-stage CPU ms per frame of the jitted step, each stage compiled alone."""
    import jax
    import jax.numpy as jnp

    from gr_jax.mapping import blocks as bl
    from gr_jax.mapping import create_volume
    from gr_jax.mapping import integration as ig

    Kj = jnp.asarray(K, jnp.float32)
    data = [(jnp.asarray(d), jnp.asarray(c), jnp.asarray(T, jnp.float32)) for d, c, T in frames]

    def keys(v, d, T):
        cam = bl.camera_block(T, v.origin, v.voxel_size, v.block_size)
        return bl.drop_repeats(bl.sample_keys(v, d, T, Kj, cam, 1))

    stages = dict(
        sample_keys=jax.jit(keys),
        dedupe=jax.jit(lambda v, d, T: bl.unique_keys(keys(v, d, T).reshape(-1),
                                                      v.frame_blocks)),
        allocate=jax.jit(lambda v, d, T: bl.allocate(v, d, T, Kj, 1), donate_argnums=0),
    )
    update = jax.jit(lambda v, d, c, T, s, co, n: ig.update_blocks(v, d, c, T, Kj, s, co, n),
                     donate_argnums=0)
    for _ in range(2):  # the first pass compiles
        vol = create_volume(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX)
        cpu = dict.fromkeys(list(stages) + ["update"], 0.0)
        for d, c, T in data:
            for name in ("sample_keys", "dedupe"):
                t0 = time.process_time()
                jax.block_until_ready(stages[name](vol, d, T))
                cpu[name] += time.process_time() - t0
            t0 = time.process_time()
            vol, s, co, n = jax.block_until_ready(stages["allocate"](vol, d, T))
            cpu["allocate"] += time.process_time() - t0
            t0 = time.process_time()
            vol = dataclasses.replace(vol, voxels=update(vol, d, c, T, s, co, n))
            vol.voxels.block_until_ready()
            cpu["update"] += time.process_time() - t0
    for name, sec in cpu.items():
        emit(case, f"stage_{name}_cpu_ms", 1e3 * sec / len(data), "ms/frame",
             note="allocate includes sample_keys and dedupe")


def long_case(num_frames: int, capacity: int, evict: str | None, fscore: bool) -> None:
    """Real MAV motion through a large hall at a fixed pool: speed and memory over time."""
    import jax

    poses = box.mav_poses(num_frames)
    scene = box.large_room(poses)
    K = box.intrinsics(W, H)
    render = box.renderer(scene, K, W, H)
    case = f"mav_hall_{W}x{H}_{num_frames}f_2cm_cap{capacity}_{evict}"
    window = min(200, num_frames // 2)

    def frame(i):
        d, c = render(poses[i])
        return np.asarray(d), (np.asarray(c) * 255 + 0.5).astype(np.uint8), poses[i]

    fusion = TSDFFusion(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX,
                        capacity_blocks=capacity, frame_blocks=8192, evict=evict)
    warm = [frame(i) for i in range(0, num_frames, max(1, num_frames // 20))]
    for d, c, T in warm:  # compile outside the timed windows (a separate volume)
        TSDFFusion(VOXEL, TRUNC_VOXELS * VOXEL, depth_max=DEPTH_MAX, capacity_blocks=capacity,
                   frame_blocks=8192, evict=evict).integrate(d, c, T, K)
    rates, total, rss = {}, 0.0, {}
    views = []
    for start in range(0, num_frames, window):
        chunk = [frame(i) for i in range(start, min(start + window, num_frames))]
        if fscore:  # the scoring views (every 10th depth) are kept only when scoring
            views += [(d, T) for d, _, T in chunk[::10]]
        jax.block_until_ready(fusion.volume.voxels)
        t0 = time.perf_counter()
        for d, c, T in chunk:
            fusion.integrate(d, c, T, K)
        jax.block_until_ready(fusion.volume.voxels)
        sec = time.perf_counter() - t0
        total += sec
        rates[start] = len(chunk) / sec
        rss[start] = rss_mb()
        LOAD.sample()
    first, last = rates[0], rates[max(rates)]
    emit(case, "integrate_fps_first200", first, "frames/s")
    emit(case, "integrate_fps_last200", last, "frames/s")
    emit(case, "integrate_fps", num_frames / total, "frames/s",
         per_window=[round(r, 1) for r in rates.values()])
    emit(case, "rss_mb_per_window", rss[max(rss)], "MiB", per_window=[round(r) for r in
                                                                       rss.values()])
    emit(case, "peak_rss_mb", peak_rss_mb(), "MiB")
    pool = fusion.volume.voxels.nbytes / 2**20
    emit(case, "device_pool_mb", pool, "MiB")
    emit(case, "host_store_mb", fusion.store.nbytes() / 2**20, "MiB")
    for k, v in fusion.stats.items():
        emit(case, k, v, "count")
    if fscore:
        ext_s, mesh = timed(fusion.extract_mesh)
        emit(case, "extract_s", ext_s, "s", note="first extraction: every block of the map")
        depths = np.stack([v[0] for v in views])
        Ts = np.stack([v[1] for v in views])
        emit(case, "fscore", mesh_metrics(mesh, scene.mesh(), views=(depths, Ts, K))["fscore"],
             "F@5cm")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--quick", action="store_true", help="30 frames, one round, short long case")
    ap.add_argument("--frames", type=int, default=None)
    ap.add_argument("--rounds", type=int, default=None)
    ap.add_argument("--scene", choices=("synthetic", "boxroom"), default="synthetic")
    ap.add_argument("--sequence", default="test/handheld", metavar="SPLIT/NAME",
                    help="main case's synthetic sequence (e.g. test/mav: MAV motion)")
    ap.add_argument("--force", action="store_true", help="print Open3D ratios even under load")
    ap.add_argument("--profile", action="store_true", help="per-stage cost of the jitted step")
    ap.add_argument("--long-frames", type=int, default=None, help="0 skips the long case")
    ap.add_argument("--capacity", type=int, default=16384, help="long case: pool blocks")
    ap.add_argument("--evict", choices=("host", "drop"), default="host")
    ap.add_argument("--skip-main", action="store_true")
    ap.add_argument("--long-mesh", action=argparse.BooleanOptionalAction, default=True,
                    help="long case: extract the mesh and score it (minutes for the hall)")
    ap.add_argument("--compare-stride", type=int, default=0, metavar="N",
                    help="main case: also time block allocation from every N-th pixel "
                         "(TSDFFusion touch_stride), alternating in the same rounds")
    args = ap.parse_args()
    try:
        synthetic_name(args.sequence, prefix="")
    except ValueError as e:
        ap.error(f"--sequence: {e}")
    LOAD.start = load_per_core()  # before this bench's own work raises it
    emit("machine", "loadavg", list(os.getloadavg()), "1/5/15 min",
         cores=len(os.sched_getaffinity(0)))
    if not args.skip_main:
        main_case(args)
    n_long = args.long_frames if args.long_frames is not None else (300 if args.quick else 2000)
    if n_long:
        long_case(n_long, args.capacity, args.evict, fscore=args.long_mesh)
    emit("machine", "loadavg_end", list(os.getloadavg()), "1/5/15 min",
         peak_load_per_core=round(LOAD.peak, 2), start_load_per_core=round(LOAD.start, 2),
         others_cpu_per_core_peak=round(OTHERS.peak, 3))


def main_case(args) -> None:
    n = args.frames or (30 if args.quick else 100)
    rounds = args.rounds or (1 if args.quick else 3)
    if args.scene == "synthetic":
        case, frames, K, gt = synthetic_clip(n, args.sequence)
    else:
        case, frames, K, gt = box_room_clip(n)
    if args.profile:
        profile_stages(frames, K, case)
    views = (np.stack([f[0] for f in frames]), np.stack([f[2] for f in frames]), K)
    try:
        import open3d as o3d
    except ImportError as e:
        o3d, o3d_error = None, f"open3d not importable ({e}); pip install '.[bench]'"

    run_ours(frames, K)[1].extract_mesh()  # warm-up: compiles every kernel
    if o3d is not None:
        run_open3d_vbg(o3d, frames, K)
    ours_s, o3d_s, legacy_s, alt_s, ext_ours, ext_o3d = [], [], [], [], [], []
    alt = args.compare_stride
    if alt:
        run_ours(frames, K, alt)  # compiles the other allocation
    time.sleep(SETTLE_S)
    LOAD.peak = load_per_core()
    for _ in range(rounds):
        time.sleep(SETTLE_S)
        _, (s, fusion) = OTHERS.timed(lambda: run_ours(frames, K))
        ours_s.append(s)
        ext_s, mesh = OTHERS.timed(fusion.extract_mesh)  # the fresh volume's full extraction
        ext_ours.append(ext_s)
        LOAD.sample()
        if alt:
            time.sleep(SETTLE_S)
            _, (s, alt_fusion) = OTHERS.timed(lambda: run_ours(frames, K, alt))
            alt_s.append(s)
            LOAD.sample()
        if o3d is not None:
            time.sleep(SETTLE_S)
            _, (s, grid) = OTHERS.timed(lambda: run_open3d_vbg(o3d, frames, K))
            o3d_s.append(s)
            s, o3d_mesh = OTHERS.timed(functools.partial(grid.extract_triangle_mesh,
                                                            weight_threshold=1.0))
            ext_o3d.append(s)
            LOAD.sample()
    ext_again, _ = timed(fusion.extract_mesh)
    f_ours = mesh_metrics(mesh, gt, views=views)["fscore"]

    if o3d is None:
        base = dict(baseline="open3d VoxelBlockGrid", baseline_value=None, baseline_note=o3d_error)
        bases = dict(integrate_fps=base, extract_s=base, fscore=base)
    else:
        o3d_tm = to_trimesh(o3d_mesh.vertex.positions.numpy(), o3d_mesh.triangle.indices.numpy())
        f_o3d = mesh_metrics(o3d_tm, gt, views=views)["fscore"]
        name = f"open3d {o3d.__version__} VoxelBlockGrid"
        bases = dict(integrate_fps=versus(name, n / statistics.median(o3d_s), args.force,
                                          [round(n / s, 1) for s in o3d_s]),
                     extract_s=versus(name, statistics.median(ext_o3d), args.force,
                                      [round(x, 4) for x in ext_o3d]),
                     fscore=dict(baseline=name, baseline_value=f_o3d))
    emit(case, "integrate_fps", n / statistics.median(ours_s), "frames/s",
         rounds=[round(n / s, 1) for s in ours_s], **bases["integrate_fps"])
    emit(case, "extract_s", statistics.median(ext_ours), "s",
         rounds=[round(x, 4) for x in ext_ours], **bases["extract_s"])
    emit(case, "extract_again_s", ext_again, "s", note="nothing dirty: incremental re-extraction")
    emit(case, "fscore", f_ours, "F@5cm", **bases["fscore"])
    emit(case, "blocks", fusion.num_blocks, "blocks")
    create_ours, create_o3d = create_seconds(o3d)
    emit(case, "create_s", create_ours, "s", note="an empty volume for 20000 blocks, outside "
         "the timed passes", baseline="open3d VoxelBlockGrid", baseline_value=create_o3d)
    if alt:
        f_alt = mesh_metrics(alt_fusion.extract_mesh(), gt, views=views)["fscore"]
        emit(f"{case}_stride{alt}", "integrate_fps", n / statistics.median(alt_s), "frames/s",
             rounds=[round(n / s, 1) for s in alt_s], **bases["integrate_fps"])
        emit(f"{case}_stride{alt}", "fscore", f_alt, "F@5cm", **bases["fscore"])
        emit(f"{case}_stride{alt}", "blocks", alt_fusion.num_blocks, "blocks")

    if o3d is not None:
        name = f"open3d {o3d.__version__} ScalableTSDFVolume"
        for _ in range(rounds):
            s, vol = run_open3d_legacy(o3d, frames, K)
            legacy_s.append(s)
        legacy = vol.extract_triangle_mesh()
        verts, tris = np.asarray(legacy.vertices), np.asarray(legacy.triangles)
        fps = n / statistics.median(legacy_s)
        empty = "extract_triangle_mesh returned an empty mesh (as seen on this machine kind)"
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
