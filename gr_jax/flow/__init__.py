"""Dense optical flow estimators behind one protocol: `flow(prev, cur) -> [H, W, 2]`.

    est = make_flow("dis")                      # OpenCV DIS (the working default)
    F = est.flow(prev_u8, cur_u8)               # F[v, u] = displacement of pixel (u, v)
    ok = forward_backward_mask(F, est.flow(cur_u8, prev_u8), max_error=1.0)
"""

from gr_jax.flow.base import FlowEstimator, checked_flow, forward_backward_mask, sample_flow
from gr_jax.flow.dis import DISFlow, make_flow

__all__ = ["DISFlow", "FlowEstimator", "checked_flow", "forward_backward_mask", "make_flow",
           "sample_flow"]
