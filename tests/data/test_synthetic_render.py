"""The ray caster against analytic intersections, and rendered frames against warping."""

import dataclasses

import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.data.synthetic import make_scene, render, synthetic_intrinsics
from gr_jax.data.synthetic.cull import rank_candidates, tile_candidates
from gr_jax.data.synthetic.primitives import (
    BOX,
    CYLINDER,
    KIND_START,
    N_PRIMS,
    PLANE,
    SPHERE,
    kind_of,
)
from gr_jax.data.synthetic.trajectories import look_at
from gr_jax.geometry.poses import relative_pose
from gr_jax.geometry.warp import inverse_warp

W, H = 64, 48


def _pose(position, target, roll=0.0):
    T = np.eye(4)
    T[:3, 3] = position
    T[:3, :3] = look_at(np.asarray(position, float), np.asarray(target, float), roll)
    return T


def reference_depth(scene, intr, T_wc):
    """Float64 z-depth [H, W] and primitive id by brute force over every primitive."""
    K = np.asarray(intr.K, np.float64)
    v, u = np.mgrid[0:intr.height, 0:intr.width].astype(np.float64)
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = d @ T_wc[:3, :3].T
    o = T_wc[:3, 3]
    best = np.full(u.shape, np.inf)
    best_i = np.full(u.shape, -1)
    c, R, s = (np.asarray(a, np.float64) for a in (scene.center, scene.rot, scene.size))
    for i in np.nonzero(np.asarray(scene.active))[0]:
        kind = int(kind_of(i))
        ol, dl = R[i].T @ (o - c[i]), d @ R[i]
        with np.errstate(divide="ignore", invalid="ignore"):
            if kind == PLANE:
                t = -ol[2] / dl[..., 2]
            elif kind == BOX:
                t1, t2 = (-s[i] - ol) / dl, (s[i] - ol) / dl
                tn, tf = np.minimum(t1, t2).max(-1), np.maximum(t1, t2).min(-1)
                t = np.where(tf >= tn, tn, np.inf)
            elif kind == SPHERE:
                a, b, cc = (dl * dl).sum(-1), dl @ ol, ol @ ol - s[i, 0] ** 2
                t = (-b - np.sqrt(b * b - a * cc)) / a
            else:
                a = dl[..., 0] ** 2 + dl[..., 1] ** 2
                b = dl[..., 0] * ol[0] + dl[..., 1] * ol[1]
                ts = (-b - np.sqrt(b * b - a * (ol[0] ** 2 + ol[1] ** 2 - s[i, 0] ** 2))) / a
                ts = np.where(np.abs(ol[2] + ts * dl[..., 2]) <= s[i, 2], ts, np.inf)
                tc = (np.sign(ol[2]) * s[i, 2] - ol[2]) / dl[..., 2]
                rc = (ol[0] + tc * dl[..., 0]) ** 2 + (ol[1] + tc * dl[..., 1]) ** 2
                tc = np.where((rc <= s[i, 0] ** 2) & (abs(ol[2]) > s[i, 2]), tc, np.inf)
                t = np.minimum(ts, tc)
        t = np.where(np.isfinite(t) & (t > 0), t, np.inf)
        closer = t < best
        best, best_i = np.where(closer, t, best), np.where(closer, i, best_i)
    return best, best_i


def only(scene, keep):
    """The scene with every primitive but the room planes and `keep` switched off."""
    active = np.zeros(N_PRIMS, bool)
    active[:KIND_START[BOX]] = True
    active[list(keep)] = True
    return dataclasses.replace(scene, active=jnp.asarray(active))


@pytest.fixture(scope="module")
def scene():
    return make_scene(7, texture_group="test")


@pytest.fixture(scope="module")
def intr():
    return synthetic_intrinsics(W, H)


def test_empty_room_depth_is_ray_plane_intersection(scene, intr):
    room = np.asarray(scene.room, np.float64)
    T = _pose(room * [0.3, 0.4, 0.5], room * [0.9, 0.8, 0.1], roll=0.1)
    out = render(only(scene, []), intr, T)
    ref, ref_id = reference_depth(only(scene, []), intr, T)
    np.testing.assert_allclose(np.asarray(out["depth"]), ref, rtol=2e-5)
    assert np.array_equal(np.asarray(out["prim_id"]), ref_id)
    # the floor plane z = 0 seen at pixel (u, v): z-depth = -o_z / (R d)_z, analytic
    K = np.asarray(intr.K, np.float64)
    v, u = np.nonzero(np.asarray(out["prim_id"]) == 0)
    dirs = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u, float)])
    z = -T[2, 3] / (T[2, :3] @ dirs)
    np.testing.assert_allclose(np.asarray(out["depth"])[v, u], z, rtol=2e-5)


def test_box_depth_is_slab_intersection(scene, intr):
    boxes = [i for i in range(KIND_START[BOX], KIND_START[CYLINDER])
             if np.asarray(scene.active)[i] and np.asarray(scene.size)[i].min() > 0.05]
    s = only(scene, boxes[:1])
    c = np.asarray(s.center, np.float64)[boxes[0]]
    room = np.asarray(s.room, np.float64)
    eye = room / 2 + 0.15 * (c - room / 2)
    eye[2] = max(eye[2], c[2] + 0.5)
    T = _pose(eye, c)
    out = render(s, intr, T)
    ref, ref_id = reference_depth(s, intr, T)
    on_box = ref_id == boxes[0]
    assert on_box.sum() > 50
    np.testing.assert_allclose(np.asarray(out["depth"]), ref, rtol=2e-5)
    assert np.mean(np.asarray(out["prim_id"]) == ref_id) > 0.995  # ties only on edges


@pytest.mark.parametrize("seed,view", [(7, 0), (7, 1), (11, 2)])
def test_furnished_room_matches_brute_force(seed, view, intr):
    """All kinds at once, through the per-tile culling (and its fallback when tiles overflow)."""
    s = make_scene(seed, texture_group="test")
    room = np.asarray(s.room, np.float64)
    rng = np.random.default_rng(view)
    eye = room * np.array([rng.uniform(0.35, 0.65), rng.uniform(0.35, 0.65), 0.45])
    T = _pose(eye, room * np.array([rng.uniform(0, 1), rng.uniform(0, 1), 0.2]))
    out = render(s, intr, T)
    ref, ref_id = reference_depth(s, intr, T)
    depth, pid = np.asarray(out["depth"]), np.asarray(out["prim_id"])
    same = pid == ref_id
    assert same.mean() > 0.99
    np.testing.assert_allclose(depth[same], ref[same], rtol=1e-4)  # float32 quadrics


def test_crowded_tiles_take_extra_rounds(scene, intr):
    """A view whose tiles hold more candidates than slots still matches brute force."""
    T = _pose([4.51, 4.32, 1.65], [1.73, 0.31, 0.57])
    R, o = jnp.asarray(T[:3, :3], jnp.float32), jnp.asarray(T[:3, 3], jnp.float32)
    _, rounds = rank_candidates(tile_candidates(scene, intr, R, o))
    assert int(rounds) >= 2
    out = render(scene, intr, T)
    ref, ref_id = reference_depth(scene, intr, T)
    same = np.asarray(out["prim_id"]) == ref_id
    assert same.mean() > 0.99
    np.testing.assert_allclose(np.asarray(out["depth"])[same], ref[same], rtol=1e-4)


def test_outputs_are_finite_and_normals_face_the_camera(scene, intr):
    room = np.asarray(scene.room, np.float64)
    T = _pose(room * [0.5, 0.5, 0.45], room * [0.1, 0.2, 0.2])
    out = {k: np.asarray(v) for k, v in render(scene, intr, T).items()}
    assert out["rgb"].shape == (H, W, 3) and out["rgb"].dtype == np.float32
    assert np.all(np.isfinite(out["rgb"])) and out["rgb"].min() >= 0 and out["rgb"].max() <= 1
    assert np.all(out["depth"] > 0) and np.all(out["prim_id"] >= 0)
    n = out["normal"]
    np.testing.assert_allclose(np.linalg.norm(n, axis=-1), 1.0, atol=1e-4)
    K = np.asarray(intr.K, np.float64)
    v, u = np.mgrid[0:H, 0:W]
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    assert np.mean(np.sum(n * rays, -1) < 0) > 0.99


def test_render_is_deterministic_and_batches(scene, intr):
    room = np.asarray(scene.room, np.float64)
    T = np.stack([_pose(room * [0.5, 0.5, 0.5], room * [x, 0.1, 0.2]) for x in (0.2, 0.8)])
    a = render(scene, intr, T)
    b = render(make_scene(7, texture_group="test"), intr, T[1])
    assert a["rgb"].shape == (2, H, W, 3)
    # bit equality holds by construction: a batch is rendered frame by frame by the same
    # jitted kernel, on the same inputs (make_scene is seeded)
    assert np.array_equal(np.asarray(a["rgb"][1]), np.asarray(b["rgb"]))
    assert not np.array_equal(np.asarray(make_scene(8).texels), np.asarray(scene.texels))


def test_bad_pose_raises(scene, intr):
    with pytest.raises(ValueError, match="T_wc"):
        render(scene, intr, np.eye(3))


def test_frames_warp_into_each_other_with_ground_truth(scene, intr):
    """Brightness constancy holds: source warped by GT depth and pose matches the target."""
    room = np.asarray(scene.room, np.float64)
    eye = room * [0.5, 0.5, 0.45]
    target = room * [0.15, 0.5, 0.3]
    T_tgt = _pose(eye, target)
    T_src = _pose(eye + [0.06, 0.08, -0.03], target + [0.0, 0.2, 0.0], roll=0.03)
    tgt, src = render(scene, intr, T_tgt), render(scene, intr, T_src)
    T_src_tgt = relative_pose(jnp.asarray(T_src), jnp.asarray(T_tgt)).astype(jnp.float32)
    warped, valid = inverse_warp(src["rgb"][None], tgt["depth"][None], T_src_tgt[None], intr.K)
    valid = np.asarray(valid[0]) & (np.asarray(tgt["depth"]) > 0)
    err = np.abs(np.asarray(warped[0]) - np.asarray(tgt["rgb"])).mean(-1)[valid]
    unwarped = np.abs(np.asarray(src["rgb"]) - np.asarray(tgt["rgb"])).mean(-1)[valid]
    assert valid.mean() > 0.7
    assert np.median(err) < 0.01
    assert err.mean() < 0.3 * unwarped.mean()
