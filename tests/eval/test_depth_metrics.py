import numpy as np
import pytest

from gr_jax.eval.depth_metrics import depth_metrics


def test_hand_computed_values():
    gt = np.array([[1.0, 2.0], [4.0, 0.0]])
    pred = np.array([[2.0, 2.0], [2.0, 5.0]])
    m = depth_metrics(pred, gt, min_depth=0.1, max_depth=10.0)
    # valid: 1, 2, 4 (the 0 is invalid) -> errors 1, 0, -2
    assert m["mae"] == pytest.approx(1.0)
    assert m["abs_rel"] == pytest.approx((1 + 0 + 0.5) / 3)
    assert m["sq_rel"] == pytest.approx((1 + 0 + 1) / 3)
    assert m["rmse"] == pytest.approx(np.sqrt(5 / 3))
    assert m["rmse_log"] == pytest.approx(np.sqrt((np.log(2) ** 2 * 2) / 3))
    assert m["delta1"] == pytest.approx(1 / 3)
    assert m["delta2"] == pytest.approx(1 / 3)
    assert m["delta3"] == pytest.approx(1 / 3)  # ratio 2 > 1.25**3 = 1.95


def test_perfect_prediction_and_median_scaling():
    rng = np.random.default_rng(0)
    gt = rng.uniform(0.5, 8.0, size=(3, 6, 7))
    m = depth_metrics(gt, gt)
    assert m["abs_rel"] == 0.0 and m["delta1"] == 1.0
    scaled = depth_metrics(gt * 0.3, gt, median_scaling=True)
    assert scaled["abs_rel"] < 1e-12
    assert depth_metrics(gt * 0.3, gt)["abs_rel"] == pytest.approx(0.7)


def test_per_frame_average_and_caps():
    gt = np.stack([np.full((2, 2), 2.0), np.full((2, 2), 4.0)])
    pred = np.stack([np.full((2, 2), 3.0), np.full((2, 2), 4.0)])
    assert depth_metrics(pred, gt)["abs_rel"] == pytest.approx(0.25)
    # predictions are capped at max_depth, gt beyond max_depth is ignored
    m = depth_metrics(np.full((2, 2), 100.0), np.array([[5.0, 5.0], [50.0, 0.0]]), max_depth=10)
    assert m["mae"] == pytest.approx(5.0)


def test_invalid_prediction_is_penalised_not_nan():
    gt = np.full((2, 2), 2.0)
    pred = np.array([[2.0, np.nan], [0.0, 2.0]])
    m = depth_metrics(pred, gt, min_depth=0.1)
    assert all(np.isfinite(v) for v in m.values())
    assert m["mae"] == pytest.approx(2 * 1.9 / 4)


def test_bad_input():
    with pytest.raises(ValueError, match="must match"):
        depth_metrics(np.ones((2, 2)), np.ones((2, 3)))
    with pytest.raises(ValueError, match="no frame"):
        depth_metrics(np.ones((2, 2)), np.zeros((2, 2)))
