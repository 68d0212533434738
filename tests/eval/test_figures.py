"""One depth colouring (near = red, invalid = black), colour bar, sheet and top view."""

import numpy as np

from gr_jax.eval.figures import colour_bar, colour_depth, depth_sheet, trajectory_top_view


def test_near_is_red_far_is_blue_invalid_black():
    d = np.array([[0.2, 5.8, 0.0, np.nan]])
    c = colour_depth(d, 6.0).astype(int)
    near, far = c[0, 0], c[0, 1]
    assert near[0] > near[2] + 60 and far[2] > far[0] + 40
    assert np.all(c[0, 2:] == 0)


def test_colour_bar_runs_from_near_at_the_top():
    bar = colour_bar(120, 6.0).astype(int)
    top, bottom = bar[2, 5], bar[-3, 5]
    assert top[0] > top[2] and bottom[2] > bottom[0]


def test_sheet_draws_missing_ground_truth_as_grey():
    rgb = np.random.default_rng(0).uniform(0, 1, (24, 32, 3)).astype(np.float32)
    d = np.full((24, 32), 2.0, np.float32)
    sheet = depth_sheet([rgb, rgb], [None, d], [d, d], [d, d])
    assert sheet.shape[0] == 48 and sheet.shape[1] > 4 * 32
    gt_missing = sheet[12:20, 32 + 2:64 - 2]
    assert np.median(gt_missing) == 64  # NO_DATA_GREY under the label


def test_top_view_is_drawn_whatever_axis_is_up():
    t = np.linspace(0, 2 * np.pi, 50)
    circle = np.stack([np.cos(t), np.sin(t), np.zeros_like(t)], 1)  # z up (TUM)
    img = trajectory_top_view(circle, circle)
    ink = (img < 200).any(-1)
    rows, cols = np.nonzero(ink[40:-40])
    assert np.ptp(rows) > 200 and np.ptp(cols) > 200  # a circle, not a line
