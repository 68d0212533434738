"""Short rendered clips shared by the SLAM tests (rendered once, then read from the cache)."""

import numpy as np
import pytest

from gr_jax.data.synthetic import load_sequence


@pytest.fixture(scope="session")
def handheld_clip():
    """60 frames of train/room_000 (hand-held motion, furnished room) at 320x240."""
    return load_sequence("train", "room_000", num_frames=60, progress=False)


@pytest.fixture(scope="session")
def handheld_gray(handheld_clip):
    """[60, 240, 320] uint8 grayscale frames of handheld_clip."""
    from gr_jax.slam.frontend import to_gray
    return np.stack([to_gray(handheld_clip[i].rgb) for i in range(len(handheld_clip))])


def _run_slam(clip, gray, cfg):
    from gr_jax.slam import Slam
    slam = Slam(clip.intrinsics, cfg)
    results = [slam.track(gray[i], clip.timestamps[i]) for i in range(len(gray))]
    return slam, results


@pytest.fixture(scope="session")
def run_slam():
    """run_slam(clip, gray, cfg) -> (slam, per-frame results): tracks every frame."""
    return _run_slam


@pytest.fixture(scope="session")
def handheld_run(handheld_clip, handheld_gray):
    """The default (flow-prior) system over the 60-frame hand-held clip."""
    from gr_jax.slam import SlamConfig
    return _run_slam(handheld_clip, handheld_gray, SlamConfig())
