"""Problem construction: buckets, observation pairs, padding and input validation."""

import itertools

import numpy as np
import pytest

from gr_jax.ba.problem import bucket_size, make_problem, observation_pairs, problem_sizes
from gr_jax.ba.synthetic import make_synthetic


def test_bucket_ladder():
    assert [bucket_size(n) for n in (0, 1, 8, 9, 12, 13, 17, 25, 33, 49)] == \
        [8, 8, 8, 12, 12, 16, 24, 32, 48, 64]
    for n in range(1, 5000, 37):
        b = bucket_size(n)
        assert n <= b < 1.5 * n + 8


def test_pairs_match_brute_force():
    rng = np.random.default_rng(0)
    cam = rng.integers(0, 5, 60)
    pt = rng.integers(0, 12, 60)
    mask = rng.random(60) > 0.2
    a, b = observation_pairs(cam, pt, mask)
    got = sorted(zip(a.tolist(), b.tolist(), strict=True))
    want = sorted((i, j) for i, j in itertools.product(range(60), repeat=2)
                  if mask[i] and mask[j] and pt[i] == pt[j] and cam[i] <= cam[j] and i != j)
    assert got == want
    key = cam[a] * 5 + cam[b]
    assert np.all(np.diff(key) >= 0)


def test_padding_is_masked_and_fixed():
    s = make_synthetic(5, 40, seed=0)
    p = make_problem(s.T_wc_init, s.points_init, s.cam_idx, s.pt_idx, s.uv, s.K)
    sizes = problem_sizes(p)
    O = s.uv.shape[0]
    assert sizes["cameras"] == bucket_size(5) and sizes["points"] == bucket_size(40)
    assert sizes["observations"] == bucket_size(O)
    assert not np.any(np.asarray(p.obs_mask[O:])) and np.all(np.asarray(p.obs_mask[:O]))
    assert np.all(np.asarray(p.fixed_cam[5:])) and np.all(np.asarray(p.fixed_point[40:]))
    assert int(np.sum(np.asarray(p.pair_mask))) == observation_pairs(s.cam_idx, s.pt_idx,
                                                                     np.ones(O, bool))[0].size
    assert p.T_wc.dtype == np.float32
    big = make_problem(s.T_wc_init, s.points_init, s.cam_idx, s.pt_idx, s.uv, s.K,
                       min_sizes=dict(cameras=16, points=100, observations=1000, pairs=3000))
    assert problem_sizes(big) == dict(cameras=16, points=128, observations=1024, pairs=3072)


def _args(s):
    return [s.T_wc_init, s.points_init, s.cam_idx, s.pt_idx, s.uv, s.K]


@pytest.mark.parametrize("index, value, name", [
    (0, np.zeros((3, 4, 3)), "T_wc"),
    (1, np.zeros((10, 2)), "points"),
    (2, np.full(1, 99), "cam_idx"),
    (5, np.eye(4), "K"),
])
def test_bad_input_raises_value_error_naming_argument(index, value, name):
    s = make_synthetic(3, 20, seed=0)
    args = _args(s)
    if name == "cam_idx":
        value = s.cam_idx.copy()
        value[0] = 99
    args[index] = value
    with pytest.raises(ValueError, match=name):
        make_problem(*args)


def test_non_finite_and_missing_bf_raise():
    s = make_synthetic(3, 20, seed=0)
    uv = s.uv.copy()
    uv[3, 0] = np.nan
    args = _args(s)
    args[4] = uv
    with pytest.raises(ValueError, match="uv"):
        make_problem(*args)
    with pytest.raises(ValueError, match="bf"):
        make_problem(*_args(s), depth=s.depth)
    with pytest.raises(ValueError, match="weight"):
        make_problem(*_args(s), weight=-np.ones(s.uv.shape[0]))


def test_a_new_point_count_in_a_bucket_compiles_nothing():
    """Local BA builds a problem of a new point count at almost every keyframe; the padding to
    buckets exists so that none of them compiles (jnp.asarray of an unpadded array compiles
    an identity per shape in jax 0.10: 70 compiles in a 300-frame val/fast run)."""
    import jax

    compiles = []

    def listen(event, duration, **kwargs):
        if event == "/jax/core/compile/backend_compile_duration":
            compiles.append(kwargs.get("fun_name"))

    s = make_synthetic(4, 40, seed=0)
    sizes = problem_sizes(make_problem(s.T_wc_init, s.points_init, s.cam_idx, s.pt_idx, s.uv,
                                       s.K))  # the buckets' padding compiles once
    jax.monitoring.register_event_duration_secs_listener(listen)
    try:
        for n in (37, 38, 39):  # fewer points, padded to the same buckets
            keep = s.pt_idx < n
            p = make_problem(s.T_wc_init, s.points_init[:n], s.cam_idx[keep], s.pt_idx[keep],
                             s.uv[keep], s.K, min_sizes=sizes)
            assert problem_sizes(p) == sizes
        built = list(compiles)
        jax.jit(lambda x: x + 1)(np.zeros(13))  # a control: a new jit does report a compile
    finally:
        jax.monitoring.unregister_event_duration_listener(listen)
    assert built == [] and len(compiles) == 1
