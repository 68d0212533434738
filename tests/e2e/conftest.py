"""Shared inputs of the end-to-end tests: one tiny synthetic clip (val/mav, 16 frames at 128x96,
rendered once into the gr_jax cache), exported to the TUM and EuRoC layouts, plus trajectory /
observation / world-point files derived from its ground truth.

Everything is session-scoped: a refinement run costs ~1-2 s per frame on the CPU, so the tests
share runs (`run_cli` caches each distinct command line) instead of repeating them.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest
from e2e_inputs import NAME, SCALE, SPLIT, CliRunner, Estimate, H, N, W, make_estimate


@pytest.fixture(scope="session")
def clip():
    from gr_jax.data.synthetic import load_sequence

    return load_sequence(SPLIT, NAME, width=W, height=H, num_frames=N)


@pytest.fixture(scope="session")
def e2e_root(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("e2e")


@pytest.fixture(scope="session")
def tum_dir(clip, e2e_root) -> Path:
    from gr_jax.data.tum import write_tum

    return write_tum(clip, e2e_root / "tum")


@pytest.fixture(scope="session")
def euroc_dir(clip, e2e_root) -> Path:
    from gr_jax.data.euroc import write_euroc

    # 300k surface samples keep ground-truth depth dense at 128x96 and the export quick.
    return write_euroc(clip, e2e_root / "euroc", n_points=300_000)


@pytest.fixture(scope="session")
def tum_no_gt(tum_dir, e2e_root) -> Path:
    """The TUM export without depth.txt and groundtruth.txt (images and calibration only)."""
    out = e2e_root / "tum_no_gt"
    shutil.copytree(tum_dir, out)
    (out / "depth.txt").unlink()
    (out / "groundtruth.txt").unlink()
    shutil.rmtree(out / "depth")
    return out


@pytest.fixture(scope="session")
def estimate(clip, e2e_root) -> Estimate:
    """Metric-scale estimate (scale 1)."""
    return make_estimate(clip, e2e_root / "est_1", 1.0)


@pytest.fixture(scope="session")
def estimate_scaled(clip, e2e_root) -> Estimate:
    """The same estimate in an arbitrary monocular scale."""
    return make_estimate(clip, e2e_root / "est_scaled", SCALE)


@pytest.fixture(scope="session")
def cli_runner(e2e_root) -> CliRunner:
    return CliRunner(e2e_root)


@pytest.fixture
def run_cli(cli_runner, capsys):
    """run_cli(command, *args) -> Run (cached across tests): code, out folder, stdout, stderr."""
    return lambda command, *args: cli_runner(capsys, command, *args)
