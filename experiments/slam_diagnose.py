"""SLAM diagnostics for tuning on `val` and `train` (never `test`): per sequence, the tracked
fraction, ATE (Sim3), the Sim3 scale fitted to each third of the run (monocular scale drift:
a drift-free run keeps the three equal), keyframes, map points and observations per point.

    python experiments/slam_diagnose.py                        # val/mav + four train rooms
    python experiments/slam_diagnose.py train/room_000:400 --set slam.flow_prior=false

A sequence is `split/name[:frames]`; train rooms are 80 frames by spec, and a longer prefix
follows the same trajectory generator (`load_sequence(num_frames=...)`). `--exposure S`
re-renders train rooms with S seconds of motion blur (5 samples, as test/fast) and
`--style NAME` in another scene style (every train static room is `open`: `--style furnished`
gives a furnished static stand-in); both are cached under the gr_jax cache's
`synthetic/diagnose/`. Prints one JSON object per sequence.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import time

import numpy as np

from gr_jax.config import Config
from gr_jax.config_tree import override
from gr_jax.data.sequence import cache_dir
from gr_jax.data.synthetic import load_sequence
from gr_jax.data.synthetic.dataset import load_spec
from gr_jax.data.synthetic.scenes import STYLES
from gr_jax.data.synthetic.splits import get_spec
from gr_jax.eval.trajectory import align_trajectory, ate
from gr_jax.slam import Slam, SlamConfig, TrackingState
from gr_jax.slam.frontend import to_gray

DEFAULT = ["val/mav", "train/room_000:400", "train/room_002:300", "train/room_003:300",
           "train/room_004:400"]


def largest_map(ok: np.ndarray, maps: np.ndarray) -> np.ndarray:
    """[N] bool: the tracked frames of the map holding the most tracked frames."""
    if not (ok & (maps >= 0)).any():
        return np.zeros_like(ok)
    return ok & (maps == np.bincount(maps[ok & (maps >= 0)]).argmax())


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


def train_variant(seq_name: str, frames: int | None, exposure: float, style: str | None):
    """A train room re-rendered with `exposure` s of motion blur (5 samples) and/or in another
    scene style (same room seed, textures and trajectory), cached."""
    spec = get_spec("train", seq_name)
    tag = ""
    if exposure > 0:
        spec = dataclasses.replace(spec, exposure=exposure, blur_samples=5)
        tag += f"_exp{exposure:g}"
    if style:
        spec = dataclasses.replace(spec, style=style)
        tag += f"_{style}"
    n = spec.num_frames if frames is None else frames
    folder = cache_dir() / "synthetic" / "diagnose" / f"{seq_name}_320x240_{n}{tag}"
    return load_spec(spec, folder, num_frames=n, progress=False)


def diagnose(name: str, cfg: SlamConfig, exposure: float = 0.0, style: str | None = None
             ) -> dict:
    spec, _, frames = name.partition(":")
    split, seq_name = spec.split("/")
    n = int(frames) if frames else None
    if (exposure > 0 or style) and split == "train":
        seq = train_variant(seq_name, n, exposure, style)
        name += (f"@exp{exposure:g}" if exposure > 0 else "") + (f"@{style}" if style else "")
    else:
        seq = load_sequence(split, seq_name, num_frames=n, progress=False)
    slam = Slam(seq.intrinsics, cfg)
    t0 = time.perf_counter()
    for i in range(len(seq)):
        slam.track(to_gray(seq[i].rgb), seq.timestamps[i])
    wall = time.perf_counter() - t0
    _, T, st = slam.trajectory()
    ok = st == TrackingState.OK
    maps = slam.map_ids()
    gt = np.asarray(seq.gt_poses, np.float64)
    big = largest_map(ok, maps)
    n_obs = np.array([len(slam.map.obs[p]) for p in slam.map.all_points()[0]])
    out = dict(sequence=name, frames=len(seq), tracked=round(float(ok.mean()), 3),
               maps=int(maps.max()) + 1 if len(maps) else 0,
               ate_rmse=round(ate(T[ok], gt[ok])["rmse"], 4) if ok.sum() >= 3 else None,
               scale_thirds=thirds_scale(T, gt, big), keyframes=len(slam.keyframes),
               map_points=int(n_obs.size),
               obs_per_point=round(float(n_obs.mean()), 2) if n_obs.size else None,
               wall_s=round(wall, 1),
               mapping_s_per_kf=round(float(np.mean([s["seconds"] for s in slam.mapper.stats])),
                                      3) if slam.mapper.stats else None)
    if big.sum() >= 3 and out["maps"] > 1:
        out["ate_largest_map"] = round(ate(T[big], gt[big])["rmse"], 4)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("sequences", nargs="*", default=DEFAULT)
    p.add_argument("--set", action="append", default=[], metavar="slam.KEY=VALUE")
    p.add_argument("--exposure", type=float, default=0.0,
                   help="re-render train rooms with this motion blur (s; test/fast: 0.012)")
    p.add_argument("--style", choices=STYLES,
                   help="re-render train rooms in this scene style (e.g. furnished)")
    a = p.parse_args()
    root = Config()
    for item in a.set:
        root = override(root, item)
    cfg: SlamConfig = root.slam
    for name in a.sequences:
        print(json.dumps(diagnose(name, cfg, a.exposure, a.style)), flush=True)


if __name__ == "__main__":
    main()
