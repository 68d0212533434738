"""Brute-force descriptor matching (relocalisation, map alignment, the reference-keyframe
fallback): `match_brute_force`, which reads the ratio test off the [A, B] Hamming matrix
(argmin and a partial sort per row), against the same rule over all A x B pairs through
`best_per_row` (a lexsort of every pair: the implementation before session 22), in one
process, on the same random 32-byte descriptors. Seconds are the best of a few runs; both
must give the same matches (`same_matches`, else the case says so). Prints one JSON line
per measurement with os.getloadavg() per core: a ratio taken under load is not a speed.
"""

from __future__ import annotations

import os
import time

import numpy as np
from _common import emit, parser

from gr_jax.slam.matching import best_per_row, hamming_matrix, match_brute_force

BENCH = "matching"


def pairwise(a: np.ndarray, b: np.ndarray, threshold: int, ratio: float) -> np.ndarray:
    """The rule over every pair (the old match_brute_force)."""
    A, B = len(a), len(b)
    rows, cols = np.divmod(np.arange(A * B), B)
    return best_per_row(rows, cols, hamming_matrix(a, b).ravel(), A, threshold, ratio)


def best_of(fn, args: tuple, repeats: int) -> tuple[float, np.ndarray]:
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = fn(*args)
        best = min(best, time.perf_counter() - t0)
    return best, out


def main() -> None:
    a = parser(__doc__.split("\n")[0]).parse_args()
    sizes = [(300, 500)] if a.quick else [(300, 500), (1000, 1500), (2000, 2000)]
    repeats = 2 if a.quick else 5
    rng = np.random.default_rng(0)
    for A, B in sizes:
        base = rng.integers(0, 256, (B, 32), dtype=np.uint8)
        b = base.copy()
        # half of a are noisy copies of b's rows (real matches), the rest unrelated
        q = base[rng.integers(0, B, A)].copy()
        q ^= ((rng.random(q.shape) < 0.05).astype(np.uint8) << rng.integers(0, 8, q.shape)
              .astype(np.uint8))
        q[A // 2:] = rng.integers(0, 256, (A - A // 2, 32), dtype=np.uint8)
        t_new, m_new = best_of(match_brute_force, (q, b, 50, 0.75), repeats)
        t_old, m_old = best_of(pairwise, (q, b, 50, 0.75), repeats)
        load = round(os.getloadavg()[0] / os.cpu_count(), 2)
        case = f"{A}x{B}"
        emit(BENCH, case, "same_matches", bool(np.array_equal(m_new, m_old)), "bool")
        emit(BENCH, case, "matches", int((m_new >= 0).sum()), "count")
        emit(BENCH, case, "seconds", round(t_new, 5), "s", baseline="all_pairs_lexsort",
             baseline_value=round(t_old, 5), speedup=round(t_old / t_new, 1),
             load_per_core=load)


if __name__ == "__main__":
    main()
