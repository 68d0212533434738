"""`gr-jax` command line. Each room registers its own subcommands in a `commands` module.

Every failure is one line on stderr, `gr-jax CMD: error: ...`: a user error (bad argument,
config, file or data: ValueError / OSError) exits 2, an internal error 1, Ctrl-C 130. `--debug`
(before or after the subcommand) also prints the traceback. Compiled XLA programs persist under
the gr_jax cache folder (`<cache>/jax`) so a second run skips the start-up compiles; set
GR_JAX_NO_JIT_CACHE=1 to turn that off.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import traceback
import warnings

from gr_jax.cli_config import run_checks

# Modules with `register(subparsers)`; a subcommand exists only once its module works.
COMMAND_MODULES: tuple[str, ...] = (
    "gr_jax.commands",
    "gr_jax.refine.commands",
    "gr_jax.models.commands",
    "gr_jax.data.commands",
    "gr_jax.slam.commands",
)
USER_ERRORS = (ValueError, OSError)
DEBUG_HELP = "on an error, also print the Python traceback"
# Compiles shorter than this are not worth a cache entry (the refinement step takes ~12 s).
CACHE_MIN_COMPILE_S = 0.5


class UsageError(Exception):
    """An argparse error, raised instead of printing the usage and exiting."""

    def __init__(self, prog: str, message: str):
        super().__init__(message)
        self.prog = prog


class Parser(argparse.ArgumentParser):
    """ArgumentParser whose errors become one line in `main` (subparsers inherit the class)."""

    def error(self, message: str):
        raise UsageError(self.prog, f"{message} (see {self.prog} --help)")


def build_parser() -> argparse.ArgumentParser:
    parser = Parser(prog="gr-jax", description=__doc__.split("\n", 2)[2],
                    formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--debug", action="store_true", help=DEBUG_HELP)
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMAND_MODULES:
        importlib.import_module(name).register(sub)
    for p in {id(p): p for p in sub.choices.values()}.values():
        # SUPPRESS: a subcommand without --debug keeps the value parsed before it.
        p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=DEBUG_HELP)
    return parser


def enable_compilation_cache() -> None:
    """Persist compiled programs under <gr_jax cache>/jax unless opted out or already set."""
    if os.environ.get("GR_JAX_NO_JIT_CACHE", "") not in ("", "0"):
        return
    import jax

    from gr_jax.data.sequence import cache_dir

    if jax.config.jax_compilation_cache_dir:  # JAX_COMPILATION_CACHE_DIR or the caller's
        return
    jax.config.update("jax_compilation_cache_dir", str(cache_dir() / "jax"))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", CACHE_MIN_COMPILE_S)
    # No jax_compilation_cache_max_size: its LRU needs the undeclared `filelock` and fails on
    # every write once the folder holds entries written without a limit (no -atime files).


def _message(e: BaseException) -> str:
    if isinstance(e, OSError) and e.strerror and e.filename:
        text = f"{e.filename}: {e.strerror}"
    else:
        text = str(e) or type(e).__name__
    return " ".join(text.split())  # one line


def main(argv: list[str] | None = None) -> int:
    with warnings.catch_warnings():  # the one-line form below is undone on return
        return _main(argv)


def _one_line_warnings(prog: str) -> None:
    """Show warnings as `gr-jax CMD: warning: ...` on one line (not Python's two), on a line of
    their own while a progress bar is drawn (tqdm.write clears and redraws it)."""
    from tqdm import tqdm

    def show(message, category, filename, lineno, file=None, line=None):
        tqdm.write(f"{prog}: warning: {' '.join(str(message).split())}", file=sys.stderr)
    warnings.showwarning = show


def _main(argv: list[str] | None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    prog, debug = "gr-jax", "--debug" in argv
    try:
        args, extra = build_parser().parse_known_args(argv)
        prog, debug = f"gr-jax {args.command}", args.debug
        if not debug:
            _one_line_warnings(prog)
        if extra:  # argparse blames the top-level parser; name the subcommand instead
            raise UsageError(prog, f"unrecognized arguments: {' '.join(extra)} "
                                   f"(see {prog} --help)")
        run_checks(args)
        enable_compilation_cache()
        return int(args.func(args) or 0)
    except UsageError as e:
        print(f"{e.prog}: error: {e}", file=sys.stderr)
        return 2
    except USER_ERRORS as e:
        if debug:
            traceback.print_exc()
        print(f"{prog}: error: {_message(e)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        if debug:
            traceback.print_exc()
        print(f"{prog}: interrupted", file=sys.stderr)
        return 130
    except Exception as e:  # the one place that turns bugs into a message
        if debug:
            traceback.print_exc()
        hint = "" if debug else "; rerun with --debug to see the traceback"
        print(f"{prog}: internal error (a bug in gr_jax): {type(e).__name__}: {_message(e)}"
              f"{hint}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
