"""`gr-jax run` (the pipeline on any sequence) and `gr-jax demo` (a short synthetic clip)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from gr_jax.cli_config import add_config_args, add_sequence_args, config_from_args, positive_int

DEMO_SEQUENCE = "synthetic:val"


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("run", help="refine depth, fuse a mesh and evaluate on a sequence",
                       description="Refine the depth network online over a sequence (poses and "
                       "map points from ground truth, from --trajectory with --observations / "
                       "--points, e.g. gr-jax slam's outputs, or with --slam from the SLAM run "
                       "first: the default without ground truth), fuse the refined depth into a "
                       "TSDF mesh and evaluate what ground truth allows; writes metrics.json, "
                       "report.md, depth.png, trajectory.txt, depth/ and mesh.ply to --out.")
    add_sequence_args(p)
    p.add_argument("--out", required=True, help="output folder (metrics.json, mesh.ply, ...)")
    add_config_args(p)
    p.set_defaults(func=run)
    d = sub.add_parser("demo", help="the whole pipeline on a short synthetic clip")
    d.add_argument("--frames", type=positive_int, default=90, help="clip length")
    d.add_argument("--out", required=True, help="output folder")
    add_config_args(d)
    d.set_defaults(func=demo)


def execute(args: argparse.Namespace, sequence: str, mesh: bool = True) -> dict:
    """Open the sequence, load the model, run the pipeline into args.out; returns metrics."""
    from gr_jax.data import open_sequence
    from gr_jax.data.open import is_tum
    from gr_jax.models.depth_model import DepthModel
    from gr_jax.pipeline import PoseSource, run_pipeline
    from gr_jax.refine.inputs import has_gt_depth

    cfg = config_from_args(args)
    source = PoseSource(getattr(args, "trajectory", None), getattr(args, "points", None),
                        getattr(args, "observations", None),
                        metric=getattr(args, "trajectory_scale", None) == "metric")
    slam = getattr(args, "slam", False)
    # TUM: every rgb.txt image, numbered as `gr-jax slam` numbers them; depth.txt scores (and,
    # in oracle mode, samples points on) the frames it matches, the others are lost to oracle
    kw = {"drop_unmatched": False} if is_tum(sequence) else {}
    seq = open_sequence(sequence, start=getattr(args, "start", 0),
                        frames=getattr(args, "frames", None), **kw)
    # oracle mode needs both (one frame is read only to find out)
    missing = [] if slam or not source.oracle else [
        what for what, absent in (("poses", seq.gt_poses is None),
                                  ("depth", not has_gt_depth(seq))) if absent]
    model = DepthModel.load(cfg.model)
    check_freeze(cfg.refine.freeze, model, cfg.model)
    if source.oracle and (slam or missing):
        source = slam_source(args, sequence, seq, cfg, missing, model)
    return run_pipeline(seq, model, cfg, Path(args.out), source, mesh=mesh)


def slam_source(args: argparse.Namespace, sequence: str, seq, cfg, missing=(), model=None):
    """Run gr_jax's SLAM over seq into OUT/slam/ and return a PoseSource of its trajectory
    and per-frame observations (no ground truth in the path). missing: what oracle mode would
    lack ("poses", "depth"), named in the note when --slam was not given; model: the
    pretrained network whose depth slam.mode prgbd feeds the SLAM."""
    import warnings

    from gr_jax.pipeline import PoseSource
    from gr_jax.slam.commands import run_slam

    online = cfg.slam.mode == "prgbd"
    if not getattr(args, "slam", False):
        when = "in the refinement loop" if online else "first"
        print(f"gr-jax {args.command}: {seq.name} has no ground-truth {' or '.join(missing)} for "
              f"oracle mode and no --trajectory was given: running gr_jax's SLAM {when} (--slam; "
              f"outputs in {Path(args.out) / 'slam'})", file=sys.stderr)
    if online:  # pRGBD: the SLAM is fed the refined depth, frame by frame, during refinement
        return PoseSource(online_slam=Path(args.out) / "slam", label="slam")
    with warnings.catch_warnings():  # the error below says it, with the fix
        warnings.filterwarnings("ignore", message="no frame of")
        s = run_slam(seq, cfg, Path(args.out) / "slam", sequence, model=model)
    slam_dir = Path(s["out"])
    fix = "or pass --trajectory FILE (TUM, T_wc) with --observations or --points"
    if not s["tracked_frames"]:
        few = f"{len(seq)} frames may be too few to initialise; " if len(seq) < 30 else ""
        last = f"; the last frame's try: {s['init_reason']}, so a longer clip or another " \
            "--start may initialise" if s.get("init_reason") else ""
        raise ValueError(f"{seq.name}: the SLAM tracked none of its {len(seq)} frames ({few}it "
                         f"needs the camera to translate over textured surfaces{last}; see "
                         f"{slam_dir}); {fix}")
    if s["lost_frames"]:
        print(f"gr-jax {args.command}: the SLAM lost {s['lost_frames']} of {len(seq)} frames; "
              "refinement skips them (lost frames are missing from trajectory.txt)",
              file=sys.stderr)
    obs = slam_dir / "observations.txt"
    if obs.stat().st_size == 0:
        raise ValueError(f"{seq.name}: the SLAM tracked {s['tracked_frames']} of {len(seq)} "
                         f"frames but no map point was seen in slam.refine_min_keyframes = "
                         f"{cfg.slam.refine_min_keyframes} keyframes, so refinement has no "
                         f"points (see {slam_dir}): run on more frames, {fix}")
    return PoseSource(slam_dir / "trajectory.txt", observations=obs, label="slam")


def check_freeze(freeze: tuple[str, ...], model, name: str) -> None:
    """refine.freeze must name parameter groups of the loaded model (one-line ValueError)."""
    import jax

    groups = set(jax.tree.leaves(model.param_groups()))
    unknown = sorted(set(freeze) - groups)
    if unknown:
        raise ValueError(f"refine.freeze: {unknown} are not parameter groups of model {name}; "
                         f"its groups: {', '.join(sorted(groups))}")


def _summary(args: argparse.Namespace, m: dict) -> None:
    print((Path(args.out) / "report.md").read_text())
    print(json.dumps({"out": str(args.out), "wall_s": round(m["runtime"]["wall_s"], 1)}))


def run(args: argparse.Namespace) -> int:
    _summary(args, execute(args, args.sequence))
    return 0


def demo(args: argparse.Namespace) -> int:
    from gr_jax.data.synthetic import list_sequences

    _summary(args, execute(args, f"{DEMO_SEQUENCE}/{list_sequences('val')[0]}"))
    return 0
