"""ORB over a grid, grayscale input, Hamming distances and flow-guided association."""

import numpy as np
import pytest

from gr_jax.flow import checked_flow, make_flow
from gr_jax.slam.config import SlamConfig
from gr_jax.slam.frontend import OrbExtractor, flow_associate, to_gray
from gr_jax.slam.matching import hamming_matrix, hamming_pairs, match_brute_force, search_window


def test_to_gray_accepts_gray_rgb_and_float():
    rgb = np.random.default_rng(0).uniform(0, 1, (6, 8, 3)).astype(np.float32)
    g_float = to_gray(rgb)
    g_u8 = to_gray((rgb * 255 + 0.5).astype(np.uint8))
    assert g_float.dtype == np.uint8 and g_float.shape == (6, 8)
    assert np.abs(g_float.astype(int) - g_u8).max() <= 1
    assert np.array_equal(to_gray(g_u8), g_u8)
    with pytest.raises(ValueError):
        to_gray(np.zeros((6, 8, 4)))
    with pytest.raises(ValueError):
        to_gray(g_u8, size_wh=(9, 6))


def test_hamming_matrix_matches_popcount():
    rng = np.random.default_rng(1)
    a = rng.integers(0, 256, (7, 32), dtype=np.uint8)
    b = rng.integers(0, 256, (5, 32), dtype=np.uint8)
    D = hamming_matrix(a, b)
    ref = np.array([[np.unpackbits(x ^ y).sum() for y in b] for x in a])
    assert np.array_equal(D, ref)
    assert np.array_equal(hamming_pairs(a[:5], b), np.diag(ref[:5]))


def test_orb_is_spread_over_the_grid(handheld_gray):
    cfg = SlamConfig(n_features=400)
    f = OrbExtractor(cfg)(handheld_gray[0])
    assert 200 < len(f) <= 400
    assert f.desc.shape == (len(f), 32) and f.octave.max() > 0
    # the plain top-400 by response crowd the textured wall; the grid reaches more cells
    cells = set(map(tuple, (f.uv // cfg.grid_cell).astype(int)))
    assert len(cells) >= 0.5 * (320 // 32) * (240 // 32)


def test_flow_association_equals_brute_force_on_an_easy_pair(handheld_gray):
    cfg = SlamConfig(n_features=600)
    orb = OrbExtractor(cfg)
    a, b = orb(handheld_gray[10]), orb(handheld_gray[11])
    F, ok = checked_flow(make_flow(), handheld_gray[10], handheld_gray[11], 1.0)
    bf = match_brute_force(a.desc, b.desc, threshold=50, ratio=0.7)
    n_b = len(b)
    assoc = flow_associate(a.uv, a.desc, a.octave, F, ok, b, cfg)
    reach = (bf >= 0) & assoc.valid  # confident brute-force matches with reliable flow
    assert reach.sum() > 100
    picked = reach & ~assoc.carried
    assert np.mean(assoc.cur[picked] == bf[picked]) > 0.97
    # where no keypoint lay within 1 px, the carried feature sits on brute force's keypoint
    # up to detector jitter (FAST positions are whole pixels of their pyramid level)
    carried = reach & assoc.carried
    gap = np.linalg.norm(b.uv[assoc.cur[carried]] - b.uv[bf[carried]], axis=1)
    same = np.count_nonzero(assoc.cur[picked] == bf[picked]) + np.count_nonzero(gap < 2.5)
    assert same >= 0.95 * reach.sum()
    assert np.all(assoc.cur[assoc.carried] >= n_b)


def test_flow_association_carries_unmatched_features(handheld_gray):
    cfg = SlamConfig(n_features=300)
    orb = OrbExtractor(cfg)
    a, b = orb(handheld_gray[20]), orb(handheld_gray[21])
    F, ok = checked_flow(make_flow(), handheld_gray[20], handheld_gray[21], 1.0)
    n_b = len(b)
    assoc = flow_associate(a.uv, a.desc, a.octave, F, ok, b, cfg)
    new = assoc.cur[assoc.carried]
    assert new.size > 0 and np.all(new >= n_b) and len(b) == n_b + new.size
    np.testing.assert_array_equal(b.desc[new], a.desc[assoc.carried])
    assert np.all(assoc.cur[~assoc.valid] < 0)


def test_search_window_respects_radius_and_uniqueness():
    rng = np.random.default_rng(2)
    desc = rng.integers(0, 256, (4, 32), dtype=np.uint8)
    uv = np.array([[10, 10], [30, 10], [10.5, 10], [100, 100]], np.float32)
    pred = np.array([[11, 10], [31, 10], [60, 60]], np.float32)
    got = search_window(pred, desc[[0, 1, 3]], np.full(3, 3.0), uv, desc, 100, 0.9)
    assert got.tolist() == [0, 1, -1]
    taken = np.array([True, False, False, False])
    assert search_window(pred[:1], desc[:1], np.full(1, 3.0), uv, desc, 256, 1.0, taken)[0] == 2


def test_brute_force_matching_follows_the_pairwise_rule():
    """match_brute_force reads the same rule off the distance matrix as best_per_row over all
    pairs (ratio test, lowest column among ties, one-to-one by lowest cost), near-duplicate
    descriptors and ties included."""
    from gr_jax.slam.matching import best_per_row

    rng = np.random.default_rng(3)
    for _ in range(60):
        A, B = rng.integers(1, 40, 2)
        base = rng.integers(0, 256, (max(A, B), 32), dtype=np.uint8)
        a = base[rng.integers(0, len(base), A)].copy()
        b = base[rng.integers(0, len(base), B)]
        a ^= ((rng.random(a.shape) < 0.03).astype(np.uint8) << rng.integers(0, 8, a.shape)
              .astype(np.uint8))
        rows, cols = np.divmod(np.arange(A * B), B)
        cost = hamming_matrix(a, b).ravel()
        at = int(np.median(cost))  # a threshold some pairs' cost sits on exactly
        for threshold, ratio in [(50, 0.75), (256, 1.0), (100, 1.0 + 1e-6), (at, 1.0 + 1e-6)]:
            want = best_per_row(rows, cols, cost, A, threshold, ratio)
            np.testing.assert_array_equal(match_brute_force(a, b, threshold, ratio), want)
    none = np.zeros((0, 32), np.uint8)
    assert match_brute_force(none, b, 50).shape == (0,)
    np.testing.assert_array_equal(match_brute_force(b, none, 50), np.full(len(b), -1))
