"""Descriptor matching: Hamming distances, brute force with a ratio test, windowed search.

Pure functions over arrays (descriptors [N, 32] uint8, pixels [N, 2]); distances are computed
as one matrix product of unpacked bits (BLAS), which beats a byte popcount table in numpy.
"""

from __future__ import annotations

import numpy as np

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


def _unique_best(cost: np.ndarray, threshold: int, ratio: float) -> np.ndarray:
    """[A] column of the best admissible entry of each row of cost [A, B] (-1 none): below
    threshold, best < ratio * second best in its row, each column used once (lowest cost)."""
    A, B = cost.shape
    out = np.full(A, -1, np.int64)
    if A == 0 or B == 0:
        return out
    if B == 1:
        best, second = cost[:, 0], np.full(A, NO_MATCH)
        col = np.zeros(A, np.int64)
    else:
        part = np.partition(cost, 1, axis=1)
        best, second = part[:, 0], part[:, 1]
        col = np.argmin(cost, axis=1)
    ok = (best <= threshold) & ((best < ratio * second) | (second >= NO_MATCH))
    rows = np.flatnonzero(ok)
    rows = rows[np.argsort(best[rows], kind="stable")]
    used = np.zeros(B, bool)
    for r in rows:
        if not used[col[r]]:
            used[col[r]] = True
            out[r] = col[r]
    return out


def match_brute_force(a: np.ndarray, b: np.ndarray, threshold: int, ratio: float = 0.8
                      ) -> np.ndarray:
    """[A] index into b of each descriptor of a (-1 none): ratio test, one-to-one."""
    return _unique_best(hamming_matrix(a, b), threshold, ratio)


def search_window(pred_uv: np.ndarray, pred_desc: np.ndarray, radius: np.ndarray,
                  uv: np.ndarray, desc: np.ndarray, threshold: int, ratio: float,
                  taken: np.ndarray | None = None) -> np.ndarray:
    """[M] index of the keypoint (uv [N, 2], desc [N, 32]) matching each predicted point
    (pred_uv [M, 2], pred_desc [M, 32]) inside its window radius [M] px (-1 none).

    Keypoints flagged in `taken` [N] are not offered.
    """
    M, N = len(pred_uv), len(uv)
    if M == 0 or N == 0:
        return np.full(M, -1, np.int64)
    d2 = np.sum((pred_uv[:, None, :] - uv[None, :, :]) ** 2, -1)
    inside = d2 <= np.asarray(radius, np.float32)[:, None] ** 2
    if taken is not None:
        inside &= ~taken[None, :]
    rows, cols = np.nonzero(inside.any(1))[0], np.nonzero(inside.any(0))[0]
    out = np.full(M, -1, np.int64)
    if rows.size == 0:
        return out
    cost = np.where(inside[np.ix_(rows, cols)], hamming_matrix(pred_desc[rows], desc[cols]),
                    NO_MATCH)
    sub = _unique_best(cost, threshold, ratio)
    hit = sub >= 0
    out[rows[hit]] = cols[sub[hit]]
    return out
