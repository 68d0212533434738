import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.config import RefineConfig
from gr_jax.geometry.camera import Intrinsics
from gr_jax.losses.registry import LossConfig
from gr_jax.models.depth_model import FlaxDepthNetwork
from gr_jax.models.network import DepthNetConfig
from gr_jax.refine.inputs import RefineFrame, pad_points
from gr_jax.refine.refiner import OnlineRefiner
from gr_jax.refine.step import init_state, make_batch, make_optimizer, make_train_step

H, W = 48, 64


@pytest.fixture(scope="module")
def net():
    cfg = DepthNetConfig(height=H, width=W, encoder_widths=(8, 8, 16), decoder_widths=(8, 8, 16),
                         init_depth=3.0)
    return FlaxDepthNetwork(cfg)


@pytest.fixture(scope="module")
def intr48():
    return Intrinsics.create(60.0, 60.0, 31.5, 23.5, W, H)


def _frame(i, T, intr, render_plane, n_points=64):
    rgb, depth = render_plane(T, intr)
    rng = np.random.default_rng(i)
    u, v = rng.integers(0, W, n_points), rng.integers(0, H, n_points)
    uv, d, m = pad_points(np.stack([u, v], -1).astype(np.float32), depth[v, u], 96)
    return RefineFrame(i, i / 30, rgb, T.astype(np.float32), uv, d, m)


def test_train_step_lowers_loss_and_keeps_frozen_group(net, intr48, plane_tools):
    look_pose, render_plane = plane_tools
    params = net.init(jax.random.PRNGKey(0))
    frames = [_frame(i, look_pose([0.08 * (i - 2), 0.02 * i, 0.05 * i]), intr48, render_plane)
              for i in range(5)]
    opt = make_optimizer(3e-3, params, ("decoder",), net.param_groups(params))
    step = make_train_step(net.apply, opt, LossConfig())
    state = init_state(params, opt)
    batch = make_batch(frames[2], [frames[0], frames[1], frames[3], frames[4]], 4, intr48.K)
    losses = []
    for _ in range(8):
        state, m = step(state, batch)
        losses.append(float(m["loss"]))
        assert all(np.isfinite(float(v)) for v in m.values())
    assert losses[-1] < 0.8 * losses[0], losses
    # bit equality: the frozen group's updates are masked to zero, its leaves never change
    same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), params["decoder"],
                        state.params["decoder"])
    assert all(jax.tree.leaves(same))
    changed = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), params["encoder"],
                           state.params["encoder"])
    assert not all(jax.tree.leaves(changed))


def _run(net, intr48, render_plane, poses, tracking=None):
    params = net.init(jax.random.PRNGKey(0))
    r = OnlineRefiner(net, params, intr48, RefineConfig(lr=1e-3))
    for i, T in enumerate(poses):
        f = _frame(i, T, intr48, render_plane, 16)
        if tracking is not None:
            f.tracking_ok = tracking[i]
        depth = r.process(f)
        assert depth.shape == (H, W) and np.isfinite(depth).all()
    return params, r


@pytest.mark.parametrize("motion", ["static", "rotation"])
def test_degenerate_motion_never_steps(net, intr48, plane_tools, motion):
    look_pose, render_plane = plane_tools
    yaw = (lambda i: 0.0) if motion == "static" else (lambda i: 0.03 * i)
    poses = [look_pose([0.0, 0.0, 0.0], yaw=yaw(i)) for i in range(8)]
    params, r = _run(net, intr48, render_plane, poses)
    assert r.stats["keyframe_steps"] == 0 and r.stats["frame_steps"] == 0
    # bit equality: no step ran, so the parameters are the initial arrays untouched
    same = jax.tree.map(lambda a, b: bool(jnp.array_equal(a, b)), params, r.params)
    assert all(jax.tree.leaves(same))


def test_failure_clears_queues_and_refinement_resumes(net, intr48, plane_tools):
    look_pose, render_plane = plane_tools
    poses = [look_pose([0.06 * i, 0.0, 0.0]) for i in range(10)]
    tracking = [True] * 4 + [False] + [True] * 5
    _, r = _run(net, intr48, render_plane, poses, tracking)
    assert r.stats["failures"] == 1
    # 4 keyframes before the failure, then the queue restarts from empty
    assert [k.index for k in r.queues.keyframes] == [5, 6, 7, 8, 9]
    # keyframes 1-3 (the first has no source) and 5-9 (4 with sources) step K* times each
    assert r.stats["keyframe_steps"] == RefineConfig().keyframe_steps * (3 + 4)
    assert not r.paused
