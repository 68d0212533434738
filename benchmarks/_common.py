"""Shared benchmark output: one JSON object per line and per measurement (docs/design.md)."""

from __future__ import annotations

import argparse
import json
import time


def emit(bench: str, case: str, metric: str, value, unit: str, **extra) -> None:
    """Print one measurement as a JSON line."""
    print(json.dumps({"bench": bench, "case": case, "metric": metric, "value": value,
                      "unit": unit, **extra}), flush=True)


def parser(description: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description)
    p.add_argument("--quick", action="store_true", help="smaller sizes / fewer repeats")
    return p


def timed(fn, *args, repeats: int = 10):
    """(first-call seconds incl. compile, steady-state seconds per call) of a jitted fn."""
    import jax

    t0 = time.perf_counter()
    jax.block_until_ready(fn(*args))
    first = time.perf_counter() - t0
    t0 = time.perf_counter()
    for _ in range(repeats):
        jax.block_until_ready(fn(*args))
    return first, (time.perf_counter() - t0) / repeats
