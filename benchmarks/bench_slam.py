"""SLAM benchmark: gr_jax mono with and without the flow prior (and ORB-SLAM3 when present).

Every `val` and `test` sequence at 320x240 (rendered on first use): ATE RMSE after Sim3
alignment of the tracked frames (Umeyama on positions, evo's definition), RPE (1 frame, Sim3
scale), tracked fraction (frames tracked OK / all frames), tracking frames/s (wall time of
`track` less local mapping) and the mean local-mapping cost per keyframe. Kernels are
compiled on a short `train` clip first, so the rates are steady state. gr_jax is fed the RGB
frames, as `gr-jax slam` feeds them (its scale prior's network reads colour; `--gray` feeds grey
frames, as this benchmark did until 2026-12-25), ORB-SLAM3 their grey images. `--dither SEED`
runs every system on the same frames with a seeded +-1 grey level added (another sample of
runs that move by tens of percent on a one-bit change, `gr_jax.eval.perturb`); its rows are
named `split/name[ditherSEED]`. `--camera SEED` gives every system the frames as a different
camera would (`gr_jax.eval.perturb.OtherCamera`: response curve, vignetting, a wandering
auto-exposure gain, read noise; rows `split/name[cameraSEED]`). `os.getloadavg()` is
printed with every line: on a machine busier than one job per core the rates are upper bounds
of the cost, not the system's speed. `--sequences` also takes the tuning variants of
`gr_jax.data.synthetic.variants` (e.g. `train/room_005:400@mav20`, a train room flown with the
real MAV motion of EuRoC MH_04 from 20 s).

ORB-SLAM3 (`pyorbslam3`, monocular) runs in the same process when importable and given a
vocabulary (`--vocab`, ORB-SLAM's DBoW2 text format); it is reported as the baseline.

ORB-SLAM3's "maps" are its runs of tracked frames between losses and map changes (the binding
does not name a pose's map; these are finer than its maps, so its largest-map ATE favours it).

Systems track different frames (plain matching and ORB-SLAM3 wait through a static start, lose
track in blur), and an ATE over fewer, easier frames is not a better ATE. So each pair of
systems is also compared on the frames both tracked (in their largest maps): metric
`ate_common_<other>` of a system, with `common_frames_<other>` the fraction of frames in it.
"""

from __future__ import annotations

import dataclasses
import os
import sys
import time
from pathlib import Path

import numpy as np
from _common import emit, parser

from gr_jax.data.synthetic import list_sequences, load_sequence
from gr_jax.data.synthetic.variants import load_named, parse_name
from gr_jax.eval.perturb import OtherCamera, dithered
from gr_jax.eval.trajectory import ate, rpe
from gr_jax.slam import Slam, SlamConfig, TrackingState
from gr_jax.slam.bridge import as_rgb, network_depth
from gr_jax.slam.frontend import to_gray
from gr_jax.slam.system import largest_map

BENCH = "slam"
SYSTEMS = {"flow": {}, "plain": {"flow_prior": False}, "flow_threads": {"threads": True}}


def _load():
    return round(os.getloadavg()[0] / os.cpu_count(), 2)


def run_gr_jax(seq, images, cfg: SlamConfig) -> dict:
    """One run over `images` (RGB as `gr-jax slam` feeds them, or grey)."""
    slam = Slam(seq.intrinsics, cfg)
    if cfg.bridge_scale == "cnn":  # the depth network loaded and compiled before the timing
        network_depth(cfg.bridge_model)(as_rgb(images[0]))
    wall = 0.0
    for i, image in enumerate(images):
        t0 = time.perf_counter()
        slam.track(image, seq.timestamps[i])
        wall += time.perf_counter() - t0
    track_wall = wall
    t0 = time.perf_counter()
    slam.finish()  # a deferred backfill; a mapping thread finishes its queue
    wall += time.perf_counter() - t0
    mapping = [s["seconds"] for s in slam.mapper.stats]
    # synchronous mapping: tracking's own time is the rest; threaded: the tracking thread's,
    # without the final drain (the worker's seconds per keyframe include its lock waits)
    track_s = track_wall if cfg.threads else track_wall - sum(mapping)
    t, T, st = slam.trajectory()
    return dict(T=T, ok=st == TrackingState.OK, maps=slam.map_ids(), track_s=track_s,
                system_s=wall, placements=[a.get("kind", "relocalisation")
                                           for a in slam.alignments if not a.get("replaced")],
                keyframe_s=float(np.mean(mapping)) if mapping else float("nan"),
                keyframe_median_s=float(np.median(mapping)) if mapping else float("nan"),
                keyframes=len(slam.keyframes))


def _kmedians(bits: np.ndarray, k: int, rng: np.random.Generator, iters: int = 6):
    """Binary k-medians (bitwise majority) of bits [N, 256] -> (centres [k, 256], label [N])."""
    from gr_jax.slam.matching import hamming_matrix
    packed = np.packbits(bits, axis=1)
    c = bits[rng.choice(len(bits), k, replace=False)]
    for _ in range(iters):
        label = np.argmin(hamming_matrix(packed, np.packbits(c, axis=1)), 1)
        for j in range(k):
            m = label == j
            if m.any():
                c[j] = (bits[m].mean(0) >= 0.5)
    return c, label


def build_vocabulary(path: str, k: int = 10, L: int = 4, rooms: int = 8, frames: int = 40,
                     max_desc: int = 150_000, seed: int = 0) -> str:
    """A DBoW2 vocabulary (ORB-SLAM's text format) from ORB descriptors of `train` renders:
    hierarchical binary k-medians, IDF weights on the leaves (TF-IDF, L1 scoring)."""
    import cv2
    rng = np.random.default_rng(seed)
    orb = cv2.ORB_create(1000, 1.2, 8, 19, 0, 2, cv2.ORB_HARRIS_SCORE, 31, 20)
    per_image = []
    for r in range(rooms):
        seq = load_sequence("train", f"room_{r:03d}", num_frames=frames, progress=False)
        for i in range(0, len(seq), 2):
            _, d = orb.detectAndCompute(to_gray(seq[i].rgb), None)
            if d is not None:
                per_image.append(d)
    desc = np.concatenate(per_image)
    image_of = np.repeat(np.arange(len(per_image)), [len(d) for d in per_image])
    pick = rng.choice(len(desc), min(max_desc, len(desc)), replace=False)
    bits, image_of = np.unpackbits(desc[pick], axis=1), image_of[pick]
    nodes = []  # (parent, is_leaf, descriptor bits, weight), node 0 is the root
    queue = [(0, np.arange(len(bits)), 1)]
    while queue:
        parent, idx, level = queue.pop(0)
        if len(idx) <= k:
            centres, label = bits[idx], np.arange(len(idx))
        else:
            centres, label = _kmedians(bits[idx], k, rng)
        for j, c in enumerate(centres):
            members = idx[label == j]
            leaf = level == L or len(members) <= 1
            idf = np.log(len(per_image) / max(len(np.unique(image_of[members])), 1))
            nodes.append((parent, leaf, c, idf if leaf else 0.0))
            if not leaf:
                queue.append((len(nodes), members, level + 1))
    lines = [f"{k} {L} 0 0"]  # L1 norm scoring, TF-IDF weighting
    for parent, leaf, c, w in nodes:
        d = " ".join(str(int(b)) for b in np.packbits(c.astype(np.uint8)))
        lines.append(f"{parent} {int(leaf)} {d} {w:.6f}")
    with open(path, "w") as f:
        f.write("\n".join(lines))  # no trailing newline: ORB-SLAM would read an empty node
    return path


def orbslam3_settings(path: str, seq, n_features: int = 1000) -> str:
    """ORB-SLAM3 monocular settings (legacy key names) for the sequence's pinhole camera."""
    K = np.asarray(seq.intrinsics.K, np.float64)
    text = f"""%YAML:1.0
Camera.type: "PinHole"
Camera.fx: {K[0, 0]:.6f}
Camera.fy: {K[1, 1]:.6f}
Camera.cx: {K[0, 2]:.6f}
Camera.cy: {K[1, 2]:.6f}
Camera.k1: 0.0
Camera.k2: 0.0
Camera.p1: 0.0
Camera.p2: 0.0
Camera.width: {seq.intrinsics.width}
Camera.height: {seq.intrinsics.height}
Camera.fps: 30.0
Camera.RGB: 1
ORBextractor.nFeatures: {n_features}
ORBextractor.scaleFactor: 1.2
ORBextractor.nLevels: 8
ORBextractor.iniThFAST: 20
ORBextractor.minThFAST: 7
Viewer.KeyFrameSize: 0.05
Viewer.KeyFrameLineWidth: 1.0
Viewer.GraphLineWidth: 0.9
Viewer.PointSize: 2.0
Viewer.CameraSize: 0.08
Viewer.CameraLineWidth: 3.0
Viewer.ViewpointX: 0.0
Viewer.ViewpointY: -0.7
Viewer.ViewpointZ: -1.8
Viewer.ViewpointF: 500.0
"""
    with open(path, "w") as f:
        f.write(text)
    return path


def run_orbslam3(seq, gray, vocab: str, settings: str) -> dict:
    import pyorbslam3 as pos
    T = np.tile(np.eye(4), (len(gray), 1, 1))
    ok = np.zeros(len(gray), bool)
    # ORB-SLAM3's Atlas starts a new map after a loss, in its own frame and scale; the binding
    # does not say which map a pose is in, so each run of tracked frames after a loss or a map
    # change counts as one: finer than its maps, so its largest-"map" ATE favours it
    maps = np.full(len(gray), -1, np.int64)
    wall = 0.0
    sys.stdout.flush()
    saved = os.dup(1)
    os.dup2(2, 1)  # ORB-SLAM3 prints to the C stdout: keep the JSON lines clean
    try:
        with pos.Slam(vocab_file=vocab, settings_file=settings, sensor=pos.Sensor.MONOCULAR,
                      use_viewer=False) as slam:
            for i, g in enumerate(gray):
                t0 = time.perf_counter()
                r = slam.track_monocular(g, float(seq.timestamps[i]))
                wall += time.perf_counter() - t0
                changed = slam.map_changed()
                if r.ok and r.pose_wc is not None:
                    T[i], ok[i] = r.pose_wc, True
                    new = i == 0 or not ok[i - 1] or changed
                    maps[i] = maps[:i].max(initial=-1) + 1 if new else maps[i - 1]
    finally:
        os.dup2(saved, 1)
        os.close(saved)
    return dict(T=T, ok=ok, maps=maps, track_s=wall, system_s=wall, keyframe_s=float("nan"),
                keyframe_median_s=float("nan"), keyframes=-1)


def report(case: str, seq, out: dict, baseline: dict | None = None) -> None:
    gt = np.asarray(seq.gt_poses, np.float64)
    ok, n = out["ok"], len(out["ok"])
    rows = [("tracked_fraction", float(ok.mean()), "fraction"),
            ("track_fps", n / out["track_s"], "frames/s"),
            ("system_fps", n / out["system_s"], "frames/s"),  # tracking and mapping, end to end
            ("keyframe_s", out["keyframe_s"], "s"),  # mean, new BA size buckets compile in it
            ("keyframe_median_s", out["keyframe_median_s"], "s"),
            ("keyframes", out["keyframes"], "count")]
    if ok.sum() >= 3:
        e = ate(out["T"][ok], gt[ok], "sim3")
        r = rpe(out["T"][ok], gt[ok], 1, e["scale"])
        rows += [("ate_rmse", e["rmse"], "m"), ("rpe_trans", r["trans_rmse"], "m"),
                 ("rpe_rot", r["rot_rmse_deg"], "deg")]
    if "maps" in out:  # every map has its own frame and scale: the largest one alone too
        units = {"maps": "count", "ate_rmse_largest_map": "m", "largest_map_fraction": "fraction"}
        rows += [(k, v, units[k]) for k, v in map_metrics(gt, out).items()]
    if "placements" in out:  # new maps placed in an earlier one's frame: by motion (the
        # bridge) or relocalisation; a bridged map reports the map it was placed in
        for kind in ("motion", "relocalisation"):
            rows.append((f"placed_by_{kind}", out["placements"].count(kind), "count"))
    for metric, value, unit in rows:
        extra = {}
        if baseline is not None and metric in ("ate_rmse", "tracked_fraction", "track_fps"):
            b = baseline.get(metric)
            if b is not None:
                extra = dict(baseline="orbslam3_mono", baseline_value=b)
        emit(BENCH, case, metric, value, unit, load_per_core=_load(), **extra)


def common_ates(seq, runs: dict[str, dict]) -> dict:
    """{(a, b): (ATE of a, ATE of b, fraction of frames)} over the frames both systems tracked,
    each in its largest map (ORB-SLAM3: its tracked frames), for every pair of runs; a pair
    sharing fewer than 3 frames is left out."""
    gt = np.asarray(seq.gt_poses, np.float64)
    sel = {k: largest_map(r["ok"], r["maps"]) if "maps" in r else r["ok"] for k, r in runs.items()}
    names, out = list(runs), {}
    for i, x in enumerate(names):
        for y in names[i + 1:]:
            both = sel[x] & sel[y]
            if both.sum() >= 3:
                out[(x, y)] = (ate(runs[x]["T"][both], gt[both], "sim3")["rmse"],
                               ate(runs[y]["T"][both], gt[both], "sim3")["rmse"],
                               float(both.mean()))
    return out


def map_metrics(gt: np.ndarray, out: dict) -> dict:
    """maps (count), and ate_rmse_largest_map / largest_map_fraction when the largest map holds
    3+ frames, of a run with per-frame map ids (`out["maps"]`, -1 untracked)."""
    ok, maps = out["ok"], out["maps"]
    m = {"maps": int(np.unique(maps[maps >= 0]).size)}
    big = largest_map(ok, maps)
    if big.sum() >= 3:
        m["ate_rmse_largest_map"] = ate(out["T"][big], gt[big], "sim3")["rmse"]
        m["largest_map_fraction"] = float(big.mean())
    return m


def _metrics(seq, out) -> dict:
    gt = np.asarray(seq.gt_poses, np.float64)
    ok = out["ok"]
    m = dict(tracked_fraction=float(ok.mean()), track_fps=len(ok) / out["track_s"])
    if ok.sum() >= 3:
        m["ate_rmse"] = ate(out["T"][ok], gt[ok], "sim3")["rmse"]
    maps = map_metrics(gt, out)
    if maps["maps"] <= 1:  # ORB-SLAM3's one run of tracked frames: its whole-run ATE says it
        maps = {"maps": maps["maps"]}
    return m | maps


def _default_vocab() -> str | None:
    """The train-render vocabulary in the gr_jax cache (built on first use) when pyorbslam3
    imports, else None (the peer is skipped)."""
    try:
        import pyorbslam3  # noqa: F401
    except Exception as e:
        emit(BENCH, "orbslam3", "unavailable", str(e)[:200], "text")
        return None
    from gr_jax.data.sequence import cache_dir
    path = cache_dir() / "orbslam3" / "vocab_train_k10_L4.txt"
    if not path.is_file():
        path.parent.mkdir(parents=True, exist_ok=True)
        build_vocabulary(str(path))
    return str(path)


def main() -> None:
    p = parser(__doc__)
    p.add_argument("--max-frames", type=int, default=None)
    p.add_argument("--sequences", nargs="*", default=None,
                   help="split/name, default every val and test sequence; also the tuning "
                   "variants split/name[:frames][@expS][@style][@mavS] (e.g. "
                   "train/room_005:400@mav20: a train room flown with real MAV motion; see "
                   "gr_jax.data.synthetic.variants)")
    p.add_argument("--vocab", default=None, help="DBoW2 text vocabulary for ORB-SLAM3 "
                   "(default: built from train renders into the cache)")
    p.add_argument("--orb-settings", default=None, help="ORB-SLAM3 settings YAML")
    p.add_argument("--systems", nargs="*", default=list(SYSTEMS), choices=list(SYSTEMS),
                   help="gr_jax variants to run (default all)")
    p.add_argument("--set", action="append", default=[], metavar="slam.KEY=VALUE",
                   help="config override for every gr_jax variant (an ablation run)")
    p.add_argument("--no-orbslam3", action="store_true", help="skip the ORB-SLAM3 peer")
    p.add_argument("--dither", type=int, default=0, metavar="SEED",
                   help="add seeded +-1 grey level of noise to every frame, the same for every "
                   "system (gr_jax.eval.perturb): another sample of chaotic runs")
    p.add_argument("--camera", type=int, default=0, metavar="SEED",
                   help="every system's frames as a different camera gives them, seeded "
                   "(gr_jax.eval.perturb.OtherCamera; before the dither); 0: as rendered")
    p.add_argument("--gray", action="store_true", help="feed gr_jax grey frames, not RGB "
                   "(its scale prior's network then sees grey; ORB-SLAM3 always gets grey)")
    a = p.parse_args()
    if a.camera < 0:
        p.error(f"--camera: expected a seed >= 1 (0: off), got {a.camera}")
    from gr_jax.config import Config
    from gr_jax.config_tree import override
    root = Config()
    try:  # a one-line usage error before anything renders
        for item in a.set:
            root = override(root, item)
    except ValueError as e:
        p.error(f"--set: {e}")
    tag = "" if not a.set else "[" + ",".join(x.removeprefix("slam.") for x in a.set) + "]"
    tag += "[gray]" if a.gray else ""
    from gr_jax.cli import enable_compilation_cache
    enable_compilation_cache()  # BA buckets compile once across runs
    if a.no_orbslam3:
        a.vocab = None
    elif a.vocab is None:
        a.vocab = _default_vocab()
    names = a.sequences or [f"{split}/{n}" for split in ("val", "test")
                            for n in list_sequences(split)]
    try:  # a one-line error for a bad name before anything renders
        for name in names:
            parse_name(name)
    except ValueError as e:
        p.error(f"--sequences: {e}")
    max_frames = a.max_frames or (120 if a.quick else None)
    warm = load_sequence("train", "room_000", num_frames=60, progress=False)
    for flow in (True, False):
        run_gr_jax(warm, [warm[i].rgb for i in range(len(warm))], SlamConfig(flow_prior=flow))
    for name in names:
        name, seq = load_named(name, frames=max_frames)
        label = name + (f"[camera{a.camera}]" if a.camera else "") + (
            f"[dither{a.dither}]" if a.dither else "")  # every system's frames
        images = [seq[i].rgb for i in range(len(seq))]
        if a.camera:  # one camera per sequence, its gain wandering over the frames in order
            shift = OtherCamera(a.camera)
            images = [shift(im) for im in images]
        if a.dither:  # one step per pixel, in every channel and so in the grey image too
            rng = np.random.default_rng(a.dither)
            images = [dithered(im, rng) for im in images]
        gray = [to_gray(im) for im in images]
        images = gray if a.gray else images
        base, runs = None, {}
        if a.vocab:
            try:
                settings = a.orb_settings or orbslam3_settings(
                    str(Path(a.vocab).with_suffix(".yaml")), seq)
                runs["orbslam3"] = run_orbslam3(seq, gray, a.vocab, settings)
                base = _metrics(seq, runs["orbslam3"])
            except Exception as e:  # the peer is optional: say why it is missing
                emit(BENCH, label, "orbslam3_error", str(e)[:200], "text")
        for case in a.systems:
            cfg = dataclasses.replace(root.slam, **SYSTEMS[case])
            runs[case] = run_gr_jax(seq, images, cfg)
            report(f"{label}/{case}{tag}", seq, runs[case], base)
        if base is not None:
            for metric, value in base.items():
                emit(BENCH, f"{label}/orbslam3", metric, value, "", load_per_core=_load())
        for (x, y), (ex, ey, frac) in common_ates(seq, runs).items():
            for me, other, e in ((x, y, ex), (y, x, ey)):
                case = f"{label}/{me}" + ("" if me == "orbslam3" else tag)
                emit(BENCH, case, f"ate_common_{other}", e, "m", load_per_core=_load())
                emit(BENCH, case, f"common_frames_{other}", frac, "fraction",
                     load_per_core=_load())


if __name__ == "__main__":
    main()
