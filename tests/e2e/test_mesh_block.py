"""The mesh block of metrics.json, which needs a ground-truth mesh: only a synthetic sequence has
one, so these call `run_pipeline` on the clip itself (the CLI renders synthetic sequences at
320x240 only; `test_demo_command` below does that, marked slow)."""

from __future__ import annotations

import math

import pytest
from ci_model import CI_MODEL_ARGS, CI_OVERRIDES
from e2e_contract import MESH_KEYS, check_metrics, check_report, check_written_last, metrics
from e2e_inputs import DROPPED, SCALE, N, make_estimate

from gr_jax.cli import main
from gr_jax.config import load_config
from gr_jax.models.depth_model import DepthModel
from gr_jax.pipeline import PoseSource, run_pipeline


@pytest.fixture(scope="session")
def model():
    return DepthModel.load(load_config(overrides=CI_OVERRIDES).model)


@pytest.fixture(scope="session")
def oracle_run(clip, model, e2e_root):
    out = e2e_root / "mesh_oracle"
    run_pipeline(clip, model, load_config(overrides=CI_OVERRIDES), out, progress=False)
    return out


def check_mesh_block(mesh: dict, tau: float) -> None:
    assert set(mesh) == MESH_KEYS and mesh["tau"] == tau
    assert 0.0 < mesh["fscore"] <= 1.0
    assert all(isinstance(mesh[k], float) and math.isfinite(mesh[k]) and mesh[k] > 0
               for k in ("accuracy", "completeness"))


def test_oracle_run_scores_the_mesh(oracle_run):
    m = metrics(oracle_run)
    check_metrics(m, mode="oracle", frames=N, depth=True)
    check_mesh_block(m["mesh"], load_config(overrides=CI_OVERRIDES).tsdf.tau)
    # The refined depth is within ~0.1-0.2 m (MAE), so is the fused surface.
    assert m["mesh"]["accuracy"] < 2 * m["depth"]["refined"]["mae"] + 0.06
    text = check_report(oracle_run, m)
    assert "## Mesh" in text and "fscore" in text
    check_written_last(oracle_run)


def test_monocular_mesh_is_scored_in_the_ground_truth_frame(clip, model, e2e_root, oracle_run):
    """A monocular trajectory's mesh is at the network's scale in the trajectory's frame; the
    Sim3 of the trajectory alignment moves it onto the ground truth before scoring, so it
    scores close to the oracle's mesh (a missing scale or frame change would be ~0.3 m off
    everywhere: F-score near 0 at tau = 5 cm).

    The trajectory is ground truth x SCALE without noise: on a 0.5 s path, a few mm of pose
    noise already bias the Sim3 scale by ~7% (measured), and with it the whole mesh."""
    est = make_estimate(clip, e2e_root / "est_exact", SCALE, noise=0.0)
    out = e2e_root / "mesh_mono"
    source = PoseSource(est.trajectory, observations=est.observations)
    run_pipeline(clip, model, load_config(overrides=CI_OVERRIDES), out, source, progress=False)
    m = metrics(out)
    check_metrics(m, mode="trajectory", frames=N, depth=True)
    assert m["trajectory"]["lost_frames"] == len(DROPPED)
    check_mesh_block(m["mesh"], load_config(overrides=CI_OVERRIDES).tsdf.tau)
    ref = metrics(oracle_run)["mesh"]
    assert m["mesh"]["fscore"] > 0.5 * ref["fscore"], (m["mesh"], ref)
    assert m["mesh"]["accuracy"] < 2 * ref["accuracy"], (m["mesh"], ref)


@pytest.mark.slow
def test_demo_command(tmp_path, capsys):
    """`gr-jax demo` end to end on a short clip (renders val at 320x240 on first use)."""
    out = tmp_path / "demo"
    assert main(["demo", *CI_MODEL_ARGS, "--frames", "12", "--out", str(out)]) == 0
    m = metrics(out)
    check_metrics(m, mode="oracle", frames=12, depth=True)
    check_mesh_block(m["mesh"], load_config(overrides=CI_OVERRIDES).tsdf.tau)
    check_report(out, m)
    check_written_last(out)
    assert "# gr_jax run" in capsys.readouterr().out


def test_euroc_mesh_is_scored_against_its_point_cloud(euroc_dir, model, e2e_root):
    """A EuRoC folder has no mesh but its pointcloud0 scan: the mesh block scores against it."""
    from gr_jax.data.euroc import read_euroc

    seq = read_euroc(euroc_dir)
    assert seq.gt_mesh is None and seq.gt_points is not None
    out = e2e_root / "mesh_euroc_cloud"
    run_pipeline(seq, model, load_config(overrides=CI_OVERRIDES), out, progress=False)
    m = metrics(out)
    check_mesh_block(m["mesh"], load_config(overrides=CI_OVERRIDES).tsdf.tau)
