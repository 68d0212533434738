"""The command line shared by the SLAM experiment scripts that run one synthetic sequence
(slam_triangulation_scale.py, slam_scale_prior_probe.py, slam_profile.py, slam_trace.py): a
sequence name, --frames and --set, checked before the run."""

from __future__ import annotations

import argparse

from gr_jax.config import Config, load_config
from gr_jax.data.synthetic.variants import load_named


def sequence_parser(description: str, frames_help: str = "frames to run (default: all)",
                    **kwargs) -> argparse.ArgumentParser:
    """A parser with the positional sequence (`split/name[:frames][@...]`), --frames and
    --set slam.KEY=VALUE (repeated)."""
    p = argparse.ArgumentParser(description=description, **kwargs)
    p.add_argument("sequence")
    p.add_argument("--frames", type=int, default=None, help=frames_help)
    p.add_argument("--set", action="append", default=[], metavar="slam.KEY=VALUE")
    return p


def settings_and_sequence(p: argparse.ArgumentParser, args: argparse.Namespace,
                          after: tuple[str, ...] = ()) -> tuple[Config, object]:
    """(config with args.set and then `after` applied, the named sequence); a bad setting or
    sequence name is a one-line usage error (exit 2), before anything runs."""
    try:
        return load_config(None, [*args.set, *after]), load_named(args.sequence)[1]
    except ValueError as e:
        p.error(str(e))
