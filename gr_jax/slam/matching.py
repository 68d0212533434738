"""Descriptor matching: Hamming distances, brute force with a ratio test, windowed search.

Pure functions over arrays (descriptors [N, 32] uint8, pixels [N, 2]). Window searches gather
candidate pairs with a k-d tree and score only those; full distance matrices are one matrix
product of unpacked bits (BLAS), which beats a byte popcount table in numpy.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree

_POPCOUNT = np.array([bin(i).count("1") for i in range(256)], np.int32)
NO_MATCH = 256


def hamming_pairs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[N] Hamming distances between rows a[i] and b[i] of [N, 32] uint8 descriptors."""
    return _POPCOUNT[np.bitwise_xor(a, b)].sum(-1)


def hamming_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """[A, B] int32 Hamming distances between [A, 32] and [B, 32] uint8 descriptors."""
    x = np.unpackbits(a, axis=1).astype(np.float32)
    y = np.unpackbits(b, axis=1).astype(np.float32)
    d = x.sum(1)[:, None] + y.sum(1)[None, :] - 2.0 * (x @ y.T)
    return np.rint(d).astype(np.int32)


def candidate_pairs(query_uv: np.ndarray, radius, uv: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(rows, cols): every keypoint uv [N, 2] within radius (scalar or [M]) of query_uv [M, 2]."""
    M = len(query_uv)
    if M == 0 or len(uv) == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    r = np.broadcast_to(np.asarray(radius, np.float64), (M,))
    lists = cKDTree(uv).query_ball_point(query_uv, r=r)
    lengths = np.fromiter((len(a) for a in lists), np.int64, M)
    rows = np.repeat(np.arange(M), lengths)
    cols = np.fromiter((c for a in lists for c in a), np.int64, int(lengths.sum()))
    return rows, cols


def best_per_row(rows: np.ndarray, cols: np.ndarray, cost: np.ndarray, M: int, threshold: int,
                 ratio: float) -> np.ndarray:
    """[M] column of each row's best candidate pair (-1 none): cost <= threshold, best < ratio x
    second best of the row, each column used once (lowest cost wins, as a greedy pass)."""
    out = np.full(M, -1, np.int64)
    if rows.size == 0:
        return out
    order = np.lexsort((cost, rows))
    r, c, d = rows[order], cols[order], cost[order]
    first = np.ones(r.size, bool)
    first[1:] = r[1:] != r[:-1]
    start = np.flatnonzero(first)
    second = np.full(start.size, NO_MATCH)
    has2 = (start + 1 < r.size)
    has2[has2] &= r[start[has2] + 1] == r[start[has2]]
    second[has2] = d[start[has2] + 1]
    best = d[start]
    ok = (best <= threshold) & ((best < ratio * second) | ~has2)
    return _one_to_one(r[start[ok]], c[start[ok]], best[ok], M)


def _one_to_one(rows: np.ndarray, cols: np.ndarray, cost: np.ndarray, M: int) -> np.ndarray:
    """[M] column of each row (-1 none) from one candidate per row (rows ascending), each
    column kept by its lowest-cost row (the earlier row among ties)."""
    by_cost = np.argsort(cost, kind="stable")
    _, keep = np.unique(cols[by_cost], return_index=True)
    win = by_cost[keep]
    out = np.full(M, -1, np.int64)
    out[rows[win]] = cols[win]
    return out


def match_brute_force(a: np.ndarray, b: np.ndarray, threshold: int, ratio: float = 0.8
                      ) -> np.ndarray:
    """[A] index into b of each descriptor of a (-1 none): ratio test, one-to-one.

    The same rule as `best_per_row` over every pair (a row's best is its lowest cost, the
    lowest column among ties; its second best the next lowest cost), read off the [A, B]
    distance matrix by a partial sort per row instead of a sort of all A x B pairs."""
    A, B = len(a), len(b)
    if A == 0 or B == 0:
        return np.full(A, -1, np.int64)
    d = hamming_matrix(a, b)
    best_col = d.argmin(1)
    best = d[np.arange(A), best_col]
    if B > 1:
        second = np.partition(d, 1, axis=1)[:, 1]
        ok = (best <= threshold) & (best < ratio * second)
    else:
        ok = best <= threshold
    br = np.flatnonzero(ok)
    return _one_to_one(br, best_col[br], best[br], A)


def search_window(pred_uv: np.ndarray, pred_desc: np.ndarray, radius: np.ndarray,
                  uv: np.ndarray, desc: np.ndarray, threshold: int, ratio: float,
                  taken: np.ndarray | None = None) -> np.ndarray:
    """[M] index of the keypoint (uv [N, 2], desc [N, 32]) matching each predicted point
    (pred_uv [M, 2], pred_desc [M, 32]) inside its window radius [M] px (-1 none).

    Keypoints flagged in `taken` [N] are not offered.
    """
    M = len(pred_uv)
    free = np.arange(len(uv)) if taken is None else np.flatnonzero(~taken)
    rows, cols = candidate_pairs(pred_uv, radius, uv[free])
    if rows.size == 0:
        return np.full(M, -1, np.int64)
    cols = free[cols]
    return best_per_row(rows, cols, hamming_pairs(pred_desc[rows], desc[cols]), M, threshold,
                        ratio)
