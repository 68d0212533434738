"""DIS flow and the forward-backward check."""

import numpy as np
import pytest

from gr_jax.flow import DISFlow, FlowEstimator, checked_flow, forward_backward_mask, make_flow
from gr_jax.flow.base import sample_flow


def _texture(h=96, w=128, seed=0):
    rng = np.random.default_rng(seed)
    small = rng.uniform(0, 255, (h // 4 + 4, w // 4 + 4)).astype(np.float32)
    import cv2
    big = cv2.resize(small, (w + 16, h + 16), interpolation=cv2.INTER_CUBIC)
    return np.clip(big, 0, 255).astype(np.uint8)


def test_dis_recovers_a_translation():
    big = _texture()
    prev, cur = big[8:-8, 8:-8], big[8 - 2:-8 - 2, 8 - 3:-8 - 3]  # content moves by (+3, +2)
    est = make_flow("dis")
    assert isinstance(est, FlowEstimator)
    F, ok = checked_flow(est, np.ascontiguousarray(prev), np.ascontiguousarray(cur), 1.0)
    inner = (slice(12, -12), slice(12, -12))
    assert ok[inner].mean() > 0.9
    err = np.abs(F[inner][ok[inner]] - [3.0, 2.0])
    assert np.median(err) < 0.25


def test_forward_backward_mask_flags_inconsistent_flow():
    H, W = 20, 30
    fwd = np.full((H, W, 2), [2.0, 1.0], np.float32)
    bwd = -fwd.copy()
    ok = forward_backward_mask(fwd, bwd, 1.0)
    assert ok[:-2, :-3].all() and not ok[-1, -1]  # landing outside the image is unreliable
    bwd[5:10, 5:10] += 1.5  # backward flow disagrees there by 1.5 px
    ok2 = forward_backward_mask(fwd, bwd, 1.0)
    assert not ok2[5:8, 4:7].any() and ok2[15, 20]


def test_sample_flow_is_bilinear():
    F = np.zeros((4, 5, 2), np.float32)
    F[..., 0] = np.arange(5)[None, :]
    F[..., 1] = np.arange(4)[:, None] * 2
    out = sample_flow(F, np.array([[1.5, 2.25], [0.0, 0.0]]))
    np.testing.assert_allclose(out, [[1.5, 4.5], [0.0, 0.0]], atol=1e-5)


def test_dis_rejects_bad_input():
    est = DISFlow()
    with pytest.raises(ValueError):
        est.flow(np.zeros((8, 8), np.float32), np.zeros((8, 8), np.uint8))
    with pytest.raises(ValueError):
        est.flow(np.zeros((8, 8), np.uint8), np.zeros((8, 9), np.uint8))
    with pytest.raises(ValueError):
        make_flow("raft")
