"""SLAM diagnostics for tuning on `val` and `train` (never `test`): per sequence, the tracked
fraction, ATE (Sim3), the Sim3 scale fitted to each third of the run (monocular scale drift:
a drift-free run keeps the three equal), keyframes, map points and observations per point,
and `scale_jumps`: where a map's own scale (map over true depth at each frame's points in the
final map) steps by more than 1.2x within a few frames (`scale_jumps()`; a thin stretch
that re-scales the map, not slow drift).

    python experiments/slam_diagnose.py                        # val/mav + four train rooms
    python experiments/slam_diagnose.py train/room_000:400 --set slam.flow_prior=false
    python experiments/slam_diagnose.py --panel --jobs 2 --set slam.motion_prior=20 > a.jsonl
    python experiments/slam_diagnose.py --compare base.jsonl a.jsonl

A sequence is `split/name[:frames][@expS][@style][@mavS]`; train rooms are 80 frames by spec,
and a longer prefix follows the same trajectory generator (`load_sequence(num_frames=...)`).
`@exp0.012` (or `--exposure S` for every train room) re-renders a train room with S seconds of
motion blur (5 samples, as test/fast), `@furnished` (or `--style NAME`) in another scene
style (every train static room is `open`: furnished gives a furnished static stand-in) and
`@mav20` flies it with the real MAV motion of EuRoC MH_04 from 20 s (val/mav flies 75 s on,
test/mav 50 s on: train has no MAV room of its own); all are cached under the gr_jax cache's
`synthetic/diagnose/`. Prints one JSON object per
sequence, then (for more than one) a summary: the geometric mean of the ATE (the largest map's
where a run made several: then `--compare` shows the map count and the largest map's share of
the frames, since splitting a run into maps can lower that figure) and the lowest tracked
fraction.

`--panel` is the tuning panel, 22 sequences: the six of val (one per kind of test sequence,
since 2026-12-22; only val/mav before) and 16 train stand-ins for the test motions (hand-held,
low texture, rotation, blurred fast pans in furnished rooms, furnished static; since
2026-12-24 also two low-texture rooms, 016 and 034, that track 100-160 points for long
stretches: a rule that loses such views lost 11-33 % of their frames while the 17 others
tracked >= 0.97; and, from session 13, three rooms flown with real MAV motion (EuRoC MH_04)
in windows val and test do not fly, one of which, room_008@mav35, starts on a bare wall where
the initialisation goes wrong: experiments/results/slam_panel_s13.md). One
sequence's ATE moves by tens of percent under any change (monocular runs are chaotic), so
decide on the panel's geometric mean and its per-sequence spread, not on one sequence.
`--more` adds eight more train rooms of two kinds, low texture and rotation, taken after the
panel's settings were chosen (2026-12-25). `--jobs N` runs N sequences at a time (one process
each; the same results as serial, but wall_s and mapping_s_per_kf are then taken under each
other's load). Frames are fed as RGB, as `gr-jax slam` feeds them (the scale prior's network
reads colour); `--gray` feeds their grey images, as every panel before 2026-12-25 did.
`--compare A.jsonl B.jsonl ...` tabulates earlier outputs side by side.
Each line lists `map_starts` (`Slam.map_starts`): per map, the frame it started at, its first
keyframe's frame, the points it started with and the true baseline between the two frames
over the first one's median true depth.
A run whose new map was placed by motion (slam.bridge_*) also prints `placement_scale`: per
placement, its scale, the scale the same points give with the true depth, and the log of
their ratio (the placement's scale error alone, which a run's ATE mixes with its drift).
`--dither SEED` adds seeded +-1 grey-level noise to every frame: the same run once more as
chance would have it (a run moves in the last bit between CPUs, and then by tens of percent),
so a change can be weighed against the spread of a few seeds.
`--camera SEED` feeds the frames as a different camera would give them
(`gr_jax.eval.perturb.OtherCamera`: a seeded response curve, vignetting, an auto-exposure gain
that wanders frame to frame, read noise): the renders are one ideal camera, real ones are not.
`--save DIR` keeps each run's poses, tracked mask and map ids as `DIR/<sequence>.npz`;
`--common A.npz B.npz ...` (runs of one sequence, e.g. flow and plain) gives their ATE over the
frames that all of them tracked in their largest maps: a run that never posed the hard frames
(plain matching waits through a static start) is then judged on the same frames as the others.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from gr_jax.config import Config
from gr_jax.config_tree import override
from gr_jax.data.synthetic import list_sequences
from gr_jax.data.synthetic.scenes import STYLES
from gr_jax.data.synthetic.variants import load_named, parse_name
from gr_jax.eval.perturb import OtherCamera, dithered
from gr_jax.eval.trajectory import align_trajectory, ate
from gr_jax.slam import Slam, SlamConfig, TrackingState
from gr_jax.slam.bridge import as_rgb, depth_ratio, network_depth
from gr_jax.slam.frontend import to_gray
from gr_jax.slam.system import largest_map

DEFAULT = ["val/mav", "train/room_000:400", "train/room_002:300", "train/room_003:300",
           "train/room_004:400"]
PANEL = [f"val/{n}" for n in list_sequences("val")] + [
    "train/room_000:400", "train/room_001:400", "train/room_004:400", "train/room_010:400",
    "train/room_003:400",
    "train/room_002:300@exp0.012@furnished", "train/room_038:300@exp0.012@furnished",
    "train/room_044:300@exp0.012@furnished", "train/room_014:300@exp0.012@furnished",
    "train/room_017:400@furnished", "train/room_005:400@furnished",
    "train/room_016:450", "train/room_034:450",
    "train/room_000:400@mav20", "train/room_014:400@mav28", "train/room_008:400@mav35"]
# `--more`: the other four low-texture rooms of train and four of its seven other rotation
# rooms (styles and motions as splits._train gives them; 033, 039 and 045 unused), which no
# setting was chosen on before 2026-12-25: four of them tracked 0.675-0.820 of their frames
# where the panel's 22 tracked 0.923-1.00 (experiments/results/slam_s23.md)
MORE = ["train/room_022:450", "train/room_028:450", "train/room_040:450", "train/room_046:450",
        "train/room_009:400", "train/room_015:400", "train/room_021:400", "train/room_027:400"]


def thirds_scale(T: np.ndarray, gt: np.ndarray, big: np.ndarray) -> list:
    """Sim3 scale of each third of the frames `big` (None where a third has < 10)."""
    if not big.any():
        return []
    idx = np.flatnonzero(big)
    out = []
    for part in np.array_split(idx, 3):
        if len(part) < 10:
            out.append(None)
            continue
        s, _, _ = align_trajectory(T[part], gt[part], "sim3")
        out.append(round(s, 3))
    return out


JUMP_WINDOW, JUMP_FACTOR = 10, 1.2


def local_scale(slam: Slam, seq) -> np.ndarray:
    """[N] each frame's map depth over true depth at its points in the final map
    (`Slam.final_frame_points`: after the alignments of later maps into earlier ones and the
    final BA, so a map placed into another's frame is read at the scale it was given); NaN
    for a frame without a pose or with fewer than 10 points (`depth_ratio`)."""
    local = np.full(len(seq), np.nan)
    row = {t: i for i, t in enumerate(seq.timestamps)}
    size = (seq.intrinsics.width, seq.intrinsics.height)
    for t, fp in slam.final_frame_points():
        i = row[t]
        depth = seq[i].depth
        if depth is not None:
            local[i] = depth_ratio(fp.depth, fp.uv, depth, size)
    return local


def scale_jumps(local: np.ndarray, maps: np.ndarray, window: int = JUMP_WINDOW,
                factor: float = JUMP_FACTOR) -> list[dict]:
    """Where a map's scale jumps. local [N]: each frame's map depth over true depth at the
    points it observes (NaN where it has too few): the frame's own scale, unlike the Sim3 of
    a third. maps [N]: each frame's map (-1: no pose). Within each map, over its measured
    frames in order (frames without a pose or without enough points are skipped, so a jump
    across such a stretch is one jump), the step at a measured frame is the log of the median
    over the `window` measured frames from it over the median over the `window` before it
    (at least half a window each side). A jump is a run of steps above log(factor), reported
    once, at the middle of its largest steps, as {frame: the first measured frame at the new
    scale (exactly so for a clean step; within about half a window of it in noise),
    last_before: the measured frame before it, map, before, after}; two runs of one
    map in the same direction less than a window apart are one jump. A map whose scale
    drifts slowly has none; one that a thin stretch re-scales has one where it happened."""
    half = max(window // 2, 1)
    out: list[dict] = []
    for m in np.unique(maps[maps >= 0]):
        idx = np.flatnonzero((maps == m) & np.isfinite(local))
        v = local[idx]
        step = np.zeros(len(idx))
        med = np.full((len(idx), 2), np.nan)
        for j in range(half, len(idx) - half + 1):
            med[j] = np.median(v[max(0, j - window):j]), np.median(v[j:j + window])
            step[j] = abs(np.log(med[j, 1] / med[j, 0]))
        big = step > np.log(factor)
        j, last_end = 0, 0  # last_end: where the map's previous run of steps ended
        while j < len(idx):
            if not big[j]:
                j += 1
                continue
            e = j
            while e < len(idx) and big[e]:
                e += 1
            top = j + np.flatnonzero(step[j:e] >= step[j:e].max() - 1e-9)
            k = int(top[len(top) // 2])
            jump = dict(frame=int(idx[k]), last_before=int(idx[k - 1]), map=int(m),
                        before=round(float(med[k, 0]), 4), after=round(float(med[k, 1]), 4))
            prev = out[-1] if out and out[-1]["map"] == m else None
            if prev is not None and j - last_end < window and \
                    (jump["after"] > jump["before"]) == (prev["after"] > prev["before"]):
                prev["after"] = jump["after"]  # one event whose run of steps was broken
            else:
                out.append(jump)
            last_end, j = e, e
    return out


def placement_truth(seq, p: dict) -> dict:
    """A placement by motion (Slam.placement_points) against ground truth: the scale the same
    points give with the true depth in place of the map's guess (the lost map's map units per
    true metre in its last tracked frame over the new map's in its second keyframe), and the
    log of the placement's scale over it."""
    size = (seq.intrinsics.width, seq.intrinsics.height)
    (i0, z0, uv0), (i1, z1, uv1) = p["old"], p["new"]
    true = depth_ratio(z0, uv0, seq[i0].depth, size) / depth_ratio(z1, uv1, seq[i1].depth, size)
    return dict(frame=p["frame"], scale=round(p["scale"], 3), true_scale=round(true, 3),
                log_error=round(float(np.log(p["scale"] / true)), 3))


def diagnose(name: str, cfg: SlamConfig, exposure: float = 0.0, style: str | None = None,
             dither: int = 0, save: str | None = None, gray_input: bool = False,
             camera: int = 0) -> dict:
    """One run. The SLAM is fed each frame as `gr-jax slam` feeds it, RGB (the scale prior's
    network sees colour), or its grey image with gray_input (what an EuRoC camera gives,
    and what every panel before 2026-12-25 fed); camera > 0: as `OtherCamera(camera)` gives
    them (before the grey conversion and the dither)."""
    name, seq = load_named(name, exposure, style)
    slam = Slam(seq.intrinsics, cfg)
    if cfg.bridge_scale == "cnn":  # the depth network loaded and compiled before wall_s
        network_depth(cfg.bridge_model)(as_rgb(seq[0].rgb))
    rng = np.random.default_rng(dither)
    shift = OtherCamera(camera) if camera else None
    t0 = time.perf_counter()
    for i in range(len(seq)):
        image = shift(seq[i].rgb) if shift else seq[i].rgb
        image = to_gray(image) if gray_input else image
        slam.track(dithered(image, rng) if dither else image, seq.timestamps[i])
    slam.finish()
    wall = time.perf_counter() - t0
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    maps = slam.map_ids()
    gt = np.asarray(seq.gt_poses, np.float64)
    big = largest_map(ok, maps)
    n_obs = np.array([len(slam.map.obs[p]) for p in slam.map.all_points()[0]])
    out = dict(sequence=name, frames=len(seq), tracked=round(float(ok.mean()), 3),
               **({"dither": dither} if dither else {}),
               **({"camera": camera} if camera else {}),
               input="gray" if gray_input else "rgb",
               maps=int(maps.max()) + 1 if len(maps) else 0,
               ate_rmse=round(ate(T[ok], gt[ok])["rmse"], 4) if ok.sum() >= 3 else None,
               scale_thirds=thirds_scale(T, gt, big), keyframes=len(slam.keyframes),
               map_points=int(n_obs.size),
               seeded=sum(st.get("seeded", 0) for st in slam.mapper.stats),
               obs_per_point=round(float(n_obs.mean()), 2) if n_obs.size else None,
               wall_s=round(wall, 1),
               mapping_s_per_kf=round(float(np.mean([s["seconds"] for s in slam.mapper.stats])),
                                      3) if slam.mapper.stats else None)
    jumps = scale_jumps(local_scale(slam, seq), maps)
    if jumps:
        out["scale_jumps"] = jumps
    if slam.alignments:  # maps placed in an earlier one's frame: how, at which frame
        out["alignments"] = [{k: round(v, 3) if isinstance(v, float) else v
                              for k, v in a.items()} for a in slam.alignments]
    # where each map started: its frame, its first keyframe's, its points, and the true
    # baseline between the two over the first keyframe's median true depth
    out["map_starts"] = [dict(st, baseline=start_baseline(seq, gt, st["reference"], st["frame"]))
                         for st in slam.map_starts]
    if slam.placement_points:  # each placement's scale against the one true depth gives
        out["placement_scale"] = [placement_truth(seq, p) for p in slam.placement_points]
    if big.sum() >= 3 and out["maps"] > 1:
        out["ate_largest_map"] = round(ate(T[big], gt[big])["rmse"], 4)
        out["largest_map_fraction"] = round(float(big.mean()), 3)
    if save:
        out["saved"] = save_run(save, name, T, ok, maps, gt)
    return out


def start_baseline(seq, gt: np.ndarray, i0: int, i1: int) -> float | None:
    """True camera travel from frame i0 to i1 over frame i0's median true depth."""
    z = seq[i0].depth
    z = z[np.isfinite(z) & (z > 0)]
    if not z.size:
        return None
    return round(float(np.linalg.norm(gt[i1, :3, 3] - gt[i0, :3, 3]) / np.median(z)), 4)


def save_run(folder: str, name: str, T: np.ndarray, ok: np.ndarray, maps: np.ndarray,
             gt: np.ndarray) -> str:
    """The run's poses, tracked mask, map ids and ground truth as `<folder>/<name>.npz`."""
    from pathlib import Path

    path = Path(folder) / (name.replace("/", "_").replace(":", "_").replace("@", "_") + ".npz")
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, T=T, ok=ok, maps=maps, gt=gt)
    return str(path)


def common_frames(paths: list[str]) -> str:
    """Markdown table: ATE of each saved run (`--save`) over the frames that every run tracked
    (in its largest map), so that a run that skipped the hard frames is not favoured."""
    runs = [dict(np.load(p)) for p in paths]
    sel = np.ones(len(runs[0]["ok"]), bool)
    for r in runs:
        sel &= largest_map(r["ok"], r["maps"])
    cells = [f"{ate(r['T'][sel], r['gt'][sel])['rmse']:.4f}" if sel.sum() >= 3 else ""
             for r in runs]
    return (f"| frames tracked by all ({int(sel.sum())} of {len(sel)}) | " + " | ".join(cells)
            + " |")


def run_ate(row: dict) -> float | None:
    """The ATE a run is judged by: its largest map's where it made several."""
    return row.get("ate_largest_map", row.get("ate_rmse"))


def summary(rows: list[dict]) -> dict:
    ates = [run_ate(r) for r in rows]
    ok = [a for a in ates if a is not None and np.isfinite(a) and a > 0]
    return {"summary": {"sequences": len(rows), "with_ate": len(ok),
                        "geomean_ate": round(float(np.exp(np.mean(np.log(ok)))), 4)
                        if ok else None,
                        "min_tracked": min(r["tracked"] for r in rows) if rows else None}}


def compare(paths: list[str]) -> str:
    """Markdown table of earlier outputs: ATE / tracked per sequence, geometric means."""
    runs = []
    for path in paths:
        with open(path) as f:
            rows = [json.loads(line) for line in f if line.strip()]
        runs.append({r["sequence"]: r for r in rows if "sequence" in r})
    names = list(dict.fromkeys(k for run in runs for k in run))
    lines = ["| sequence | " + " | ".join(paths) + " |", "|---" * (len(paths) + 1) + "|"]
    for n in names:
        cells = []
        for run in runs:
            r = run.get(n)
            a = None if r is None else run_ate(r)
            cell = "" if a is None else f"{a:.3f} / {r['tracked']:.2f}"
            if a is not None and r.get("maps", 1) > 1:  # judged on its largest map alone
                frac = r.get("largest_map_fraction")
                cell += f" ({r['maps']} maps" + (f", largest {frac:.2f})" if frac else ")")
            cells.append(cell)
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    shared = [n for n in names if all(n in run and run_ate(run[n]) for run in runs)]
    means = [summary([run[n] for n in shared])["summary"]["geomean_ate"] for run in runs]
    lines.append(f"| geometric mean ATE ({len(shared)} shared) | "
                 + " | ".join("" if m is None else f"{m:.4f}" for m in means) + " |")
    return "\n".join(lines)


def _one(job: tuple[str, tuple, float, str | None, int, str | None, bool, int]) -> dict:
    name, overrides, exposure, style, dither, save, gray_input, camera = job
    root = Config()
    for item in overrides:
        root = override(root, item)
    return diagnose(name, root.slam, exposure, style, dither, save, gray_input, camera)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sequences", nargs="*")
    p.add_argument("--panel", action="store_true", help="the tuning panel (see above)")
    p.add_argument("--more", action="store_true",
                   help="eight more low-texture and rotation train rooms (MORE)")
    p.add_argument("--jobs", type=int, default=1, help="sequences run at a time")
    p.add_argument("--compare", nargs="+", metavar="JSONL", help="tabulate earlier outputs")
    p.add_argument("--set", action="append", default=[], metavar="slam.KEY=VALUE")
    p.add_argument("--exposure", type=float, default=0.0,
                   help="re-render train rooms with this motion blur (s; test/fast: 0.012)")
    p.add_argument("--style", choices=STYLES,
                   help="re-render train rooms in this scene style (e.g. furnished)")
    p.add_argument("--dither", type=int, default=0, metavar="SEED",
                   help="add +-1 grey level of noise (seeded) to every frame: another sample "
                        "of a chaotic run, to see how far a result moves by chance")
    p.add_argument("--camera", type=int, default=0, metavar="SEED",
                   help="frames as a different camera gives them (gr_jax.eval.perturb."
                        "OtherCamera: response curve, vignetting, wandering auto-exposure, "
                        "read noise), seeded; 0: the renders as they are")
    p.add_argument("--gray", action="store_true",
                   help="feed the SLAM grey frames, not RGB (the network then sees grey)")
    p.add_argument("--save", metavar="DIR",
                   help="keep each run's poses, tracked mask and map ids as DIR/<name>.npz")
    p.add_argument("--common", nargs="+", metavar="NPZ",
                   help="ATE of saved runs of one sequence over the frames all of them tracked")
    a = p.parse_args()
    if a.common:
        print(common_frames(a.common))
        return
    if a.compare:
        try:
            print(compare(a.compare))
        except (OSError, ValueError, KeyError) as e:
            p.error(f"--compare: {e}")
        return
    names = a.sequences + (PANEL if a.panel else []) + (MORE if a.more else []) or DEFAULT
    try:  # checked here, before any sequence renders or any process starts
        root = Config()
        for item in a.set:
            root = override(root, item)
        for n in names:
            parse_name(n)
    except ValueError as e:
        p.error(str(e))
    if a.camera < 0:
        p.error(f"--camera: expected a seed >= 1 (0: off), got {a.camera}")
    jobs = [(n, tuple(a.set), a.exposure, a.style, a.dither, a.save, a.gray, a.camera)
            for n in names]
    rows = []
    if a.jobs > 1:
        import multiprocessing
        import os
        from concurrent.futures import ProcessPoolExecutor
        # each child would otherwise take most of a GPU's memory at start
        os.environ.setdefault("XLA_PYTHON_CLIENT_PREALLOCATE", "false")
        ctx = multiprocessing.get_context("spawn")  # JAX does not survive fork
        ex = ProcessPoolExecutor(a.jobs, mp_context=ctx)
        try:
            for row in ex.map(_one, jobs):
                rows.append(row)
                print(json.dumps(row), flush=True)
        finally:  # on an error, do not wait for the rest of the panel
            ex.shutdown(wait=True, cancel_futures=True)
    else:
        for job in jobs:
            rows.append(_one(job))
            print(json.dumps(rows[-1]), flush=True)
    if len(rows) > 1:
        print(json.dumps(summary(rows)), flush=True)


if __name__ == "__main__":
    main()
