"""Flow-guided monocular feature SLAM (paper Sec. 3.1) with ORB-SLAM's nouns: frontend,
matching, initializer, tracking, local_mapping, map, system.

    slam = Slam(intrinsics, SlamConfig())
    result = slam.track(image_u8_gray_or_rgb, timestamp)  # TrackResult(state, T_wc, ...)
    slam.finish()  # end of the stream: pending work, observation alignment, final BA
    timestamps, T_wc, states = slam.trajectory()

`gr_jax.config` imports `SlamConfig` from here, so the heavier modules load on first use.
"""

from gr_jax.slam.config import SlamConfig

_LAZY = {"Slam": "gr_jax.slam.system", "TrackResult": "gr_jax.slam.system",
         "TrackingState": "gr_jax.slam.system"}

__all__ = ["Slam", "SlamConfig", "TrackResult", "TrackingState"]


def __getattr__(name: str):
    if name in _LAZY:
        import importlib
        return getattr(importlib.import_module(_LAZY[name]), name)
    raise AttributeError(f"module 'gr_jax.slam' has no attribute {name!r}")
