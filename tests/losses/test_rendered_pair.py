"""The loss terms on two frames of the synthetic renderer (real textures, shading, occlusions)."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.data.synthetic import make_scene, render, synthetic_intrinsics
from gr_jax.data.synthetic.trajectories import look_at
from gr_jax.losses import LossConfig, LossInputs
from gr_jax.losses import total_loss as _total_loss

total_loss = jax.jit(_total_loss, static_argnums=1)


@pytest.fixture(scope="module")
def rendered_snippet():
    scene = make_scene(3, texture_group="test")
    room = np.asarray(scene.room)
    intr = synthetic_intrinsics(96, 72)
    centre = room / 2
    target = np.array([room[0] * 0.9, room[1] * 0.6, room[2] * 0.3])
    views = []
    for dx in (0.0, -0.25, 0.25):
        T = np.eye(4)
        T[:3, 3] = centre + [dx, 0.05 * dx, 0.0]
        T[:3, :3] = look_at(T[:3, 3], target)
        out = render(scene, intr, T)
        views.append((np.asarray(out["rgb"]), np.asarray(out["depth"]), T))
    return intr, views


def _inputs(intr, views, depth_scale=1.0):
    (rgb_t, d_t, T_t), *src = views
    rng = np.random.default_rng(0)
    v, u = np.nonzero(d_t > 0)
    pick = rng.choice(len(u), 100, replace=False)
    T_src_tgt = np.stack([np.linalg.inv(T) @ T_t for _, _, T in src]).astype(np.float32)
    return LossInputs(
        target=jnp.asarray(rgb_t)[None], sources=jnp.asarray(np.stack([s[0] for s in src]))[None],
        depth=jnp.asarray(d_t * depth_scale)[None],
        source_depths=jnp.asarray(np.stack([s[1] for s in src]))[None],
        T_src_tgt=jnp.asarray(T_src_tgt)[None], K=intr.K,
        mp_uv=jnp.asarray(np.stack([u[pick], v[pick]], -1), jnp.float32)[None],
        mp_depth=jnp.asarray(d_t[v[pick], u[pick]])[None], mp_mask=jnp.ones((1, 100), bool))


def test_losses_small_at_ground_truth_and_grow_with_depth_error(rendered_snippet):
    intr, views = rendered_snippet
    cfg = LossConfig()
    _, gt = total_loss(_inputs(intr, views), cfg)
    _, bad = total_loss(_inputs(intr, views, 1.5), cfg)
    assert float(gt["map_point"]) < 1e-4
    assert float(gt["consistency"]) < 0.01  # occlusion edges and interpolation only
    assert float(gt["photometric"]) < 0.05
    for name in ("photometric", "map_point", "consistency"):
        assert float(bad[name]) > 2 * float(gt[name]) + 1e-3, name
