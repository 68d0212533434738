"""Arguments shared by the subcommands: `--config FILE`, repeatable `--set KEY=VALUE`, a sequence.

Each helper declares its arguments and registers a check that `gr_jax.cli.main` runs right
after parsing, before the command loads any sequence or model: a bad key, type or flag
combination is a one-line error at once, not after minutes of work.
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from pathlib import Path
from typing import Any

SEQUENCE_HELP = ("dataset folder (TUM, EuRoC, ScanNet, or a plain folder of images) or "
                 "synthetic:SPLIT/NAME")
SET_HELP = ("override one config field, KEY=VALUE with the value parsed as YAML, e.g. "
            "--set refine.lr=1e-4; repeat --set for several (one pair each); applied in "
            "order after --config")


def add_check(parser: argparse.ArgumentParser, check: Callable[[argparse.Namespace], Any]) -> None:
    """Run `check(args)` after parsing, before the command (gr_jax.cli.main)."""
    checks = parser.get_default("checks") or ()
    parser.set_defaults(checks=(*checks, check))


def run_checks(args: argparse.Namespace) -> None:
    for check in getattr(args, "checks", ()):
        check(args)


def _key_value(text: str) -> str:
    key, sep, _ = text.partition("=")
    if not sep or not key.strip():
        raise argparse.ArgumentTypeError(f"expected KEY=VALUE (e.g. refine.lr=1e-4), got {text!r}")
    return text


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        value = 0
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}")
    return value


def non_negative_int(text: str) -> int:
    """argparse type: an integer >= 0."""
    try:
        value = int(text)
    except ValueError:
        value = -1
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def add_config_args(parser: argparse.ArgumentParser, root: Callable[[], Any] | None = None,
                    config_help: str = "YAML config over the defaults "
                                       "(see experiments/configs/)") -> None:
    """--config FILE and repeatable --set KEY=VALUE; root() builds the defaults (Config)."""
    parser.add_argument("--config", metavar="FILE", help=config_help)
    parser.add_argument("--set", action="append", type=_key_value, metavar="KEY=VALUE",
                        help=SET_HELP)
    parser.set_defaults(config_root=root)
    add_check(parser, config_from_args)


def config_from_args(args: argparse.Namespace) -> Any:
    """The validated config of --config / --set over the parser's defaults (Config())."""
    from gr_jax.config_tree import load

    root = getattr(args, "config_root", None)
    if root is None:
        from gr_jax.config import Config

        root = Config
    return load(root(), args.config, args.set or ())


def add_sequence_args(parser: argparse.ArgumentParser) -> None:
    """The sequence positional plus --trajectory / --points / --observations /
    --start / --frames, with their checks."""
    parser.add_argument("sequence", help=SEQUENCE_HELP)
    parser.add_argument("--trajectory", metavar="FILE",
                        help="TUM trajectory file to use instead of ground-truth poses")
    parser.add_argument("--points", metavar="NPY|PLY",
                        help=".npy [M, 3] world map points, or an ASCII PLY of them such as "
                             "gr-jax slam's map_points.ply (only with --trajectory)")
    parser.add_argument("--observations", metavar="FILE",
                        help="per-frame map-point observations, lines 'timestamp u v depth' "
                             "(only with --trajectory; exact, unlike --points)")
    parser.add_argument("--slam", action="store_true",
                        help="take poses and map points from gr_jax's monocular SLAM, run first "
                             "on the same frames (its outputs in OUT/slam/): no ground truth in "
                             "the path. The default for a sequence without ground-truth poses "
                             "and depth when no --trajectory is given")
    parser.add_argument("--trajectory-scale", choices=("mono", "metric"), default=None,
                        help="mono (default): the trajectory has an arbitrary scale, aligned to "
                             "the depth network with the map points; metric: it is in metres")
    add_frame_range_args(parser)
    add_check(parser, check_sequence_args)


def add_frame_range_args(parser: argparse.ArgumentParser) -> None:
    """--start N / --frames N: which frames of the sequence to run on (`open_sequence`)."""
    parser.add_argument("--start", type=non_negative_int, default=0, metavar="N",
                        help="first frame to run on, counted from 0 (default 0); past the "
                             "last frame is an error naming the length")
    parser.add_argument("--frames", type=positive_int, metavar="N",
                        help="number of frames from --start (default: to the end; more than "
                             "there are runs to the end with a warning); a synthetic:SPLIT/NAME "
                             "sequence is rendered to --start + --frames frames")


def check_sequence_args(args: argparse.Namespace) -> None:
    """Flags that would do nothing in this context are errors (ValueError, one line)."""
    traj = getattr(args, "trajectory", None)
    for flag in ("points", "observations", "trajectory_scale"):
        if getattr(args, flag, None) and not traj:
            raise ValueError(f"--{flag.replace('_', '-')}: goes with an estimated trajectory; "
                             f"add --trajectory FILE or drop --{flag.replace('_', '-')}")
    if getattr(args, "slam", False) and traj:
        raise ValueError("--slam and --trajectory: pass one source of poses, not both")
    if getattr(args, "points", None) and getattr(args, "observations", None):
        raise ValueError("--points and --observations: pass one source of map points, not both")
    for flag in ("trajectory", "points", "observations"):
        path = getattr(args, flag, None)
        if path and not Path(path).is_file():
            raise FileNotFoundError(f"--{flag} {path}: no such file")
