"""`gr-jax` command line. Each room registers its own subcommands in a `commands` module."""

from __future__ import annotations

import argparse
import importlib
import sys

# Modules with `register(subparsers)`; a subcommand exists only once its module works.
COMMAND_MODULES: tuple[str, ...] = (
    "gr_jax.commands",
    "gr_jax.refine.commands",
    "gr_jax.models.commands",
    "gr_jax.data.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="gr-jax", description=__doc__)
    sub = parser.add_subparsers(dest="command", required=True)
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:
        print(f"gr-jax {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
