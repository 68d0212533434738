import jax
import jax.numpy as jnp
import numpy as np
import pytest
import skimage.data
from jax.test_util import check_grads

from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.warp import inverse_warp, project_points, transform_depth


def _b(x):
    return jnp.asarray(x)[None]


def test_identity_warp_returns_source(intr, plane_pair):
    img, depth = _b(plane_pair["rgb_t"]), _b(plane_pair["d_t"])
    warped, valid = inverse_warp(img, depth, _b(np.eye(4, dtype=np.float32)), intr.K)
    assert bool(valid.all())
    np.testing.assert_allclose(warped, img, atol=1e-5)


def test_plane_warp_reproduces_target_view(intr, plane_pair):
    p = plane_pair
    warped, valid = inverse_warp(_b(p["rgb_s"]), _b(p["d_t"]), _b(p["T_src_tgt"]), intr.K)
    v = np.asarray(valid[0])
    assert v.mean() > 0.6
    err = np.abs(np.asarray(warped[0]) - p["rgb_t"])[v]
    base = np.abs(p["rgb_s"] - p["rgb_t"])[v]
    assert err.mean() < 0.01 and err.mean() < 0.1 * base.mean()


def test_transform_depth_exact_on_plane(intr, plane_pair):
    p = plane_pair
    d_tilde, valid = transform_depth(_b(p["d_s"]), _b(p["d_t"]), _b(p["T_src_tgt"]), intr.K)
    v = np.asarray(valid[0])
    assert v.mean() > 0.6
    np.testing.assert_allclose(np.asarray(d_tilde[0])[v], p["d_t"][v], rtol=2e-5)


def test_invalid_depth_is_masked_without_nan(intr, plane_pair):
    p = plane_pair
    depth = p["d_t"].copy()
    depth[5:10, 5:10] = 0.0
    depth[20, 20] = np.nan
    depth[30, 30] = -1.0
    depth[40, 40] = np.inf
    args = (_b(p["rgb_s"]), _b(depth), _b(p["T_src_tgt"]), intr.K)
    warped, valid = inverse_warp(*args)
    assert np.isfinite(np.asarray(warped)).all()
    assert not bool(valid[0, 5:10, 5:10].any() | valid[0, 20, 20] | valid[0, 30, 30])

    def loss(d):
        w, m = inverse_warp(args[0], d, args[2], args[3])
        return jnp.sum(jnp.abs(w - args[0]) * m[..., None])

    g = jax.grad(loss)(args[1])
    assert np.isfinite(np.asarray(g)).all()
    assert float(jnp.abs(g[0, 5:10, 5:10]).max()) == 0.0

    def loss_c(d):
        dt, m = transform_depth(d, d, args[2], args[3])
        return jnp.sum(jnp.abs(1 - dt / jnp.where(m, d, 1.0)) * m)

    gc = jax.grad(loss_c)(args[1])
    assert np.isfinite(np.asarray(gc)).all()


def test_behind_camera_and_out_of_view_masked(intr, plane_pair):
    p = plane_pair
    T = np.eye(4, dtype=np.float32)
    T[2, 3] = -10.0  # source camera 10 m in front: every point is behind it
    _, valid = inverse_warp(_b(p["rgb_s"]), _b(p["d_t"]), _b(T), intr.K)
    assert not bool(valid.any())
    T = np.eye(4, dtype=np.float32)
    T[0, 3] = 100.0
    _, valid = inverse_warp(_b(p["rgb_s"]), _b(p["d_t"]), _b(T), intr.K)
    assert not bool(valid.any())


def test_warp_gradient_matches_finite_differences(intr, plane_pair):
    p = plane_pair
    src, T = _b(p["rgb_s"][:12, :16]), _b(p["T_src_tgt"])
    small = Intrinsics.create(15.0, 15.0, 7.5, 5.5, 16, 12)
    depth = _b(p["d_t"][:12, :16] + 0.013)

    def f(d):
        w, m = inverse_warp(src, d, T, small.K)
        return jnp.sum(w * m[..., None])

    with jax.enable_x64(True):
        check_grads(f, (depth.astype(jnp.float64),), order=1, modes=["rev"], eps=1e-4,
                    atol=1e-3, rtol=1e-3)


def test_project_points_depth_and_mask(intr):
    pts = jnp.array([[0.0, 0.0, 2.0], [0.5, -0.2, 4.0], [0.0, 0.0, -1.0], [50.0, 0.0, 1.0]])
    uv, z, ok = project_points(pts, jnp.eye(4), intr.K, intr.height, intr.width)
    np.testing.assert_allclose(uv[0], [intr.cx, intr.cy], atol=1e-5)
    np.testing.assert_allclose(uv[1], [31.5 + 60 * 0.125, 23.5 - 60 * 0.05], atol=1e-4)
    np.testing.assert_allclose(z[:2], [2.0, 4.0])
    assert ok.tolist() == [True, True, False, False]

    def f(p):
        uv, z, ok = project_points(p, jnp.eye(4), intr.K, intr.height, intr.width)
        return jnp.sum(jnp.where(ok[:, None], uv, 0.0)) + jnp.sum(jnp.where(ok, z, 0.0))

    with jax.enable_x64(True):
        check_grads(f, (pts[:2].astype(jnp.float64),), order=1, modes=["rev"])
    g = jax.grad(f)(pts)
    assert np.isfinite(np.asarray(g)).all()


def test_middlebury_motorcycle_warp_lowers_photometric_error():
    left, right, disp = skimage.data.stereo_motorcycle()
    s = 4
    left = left[::s, ::s].astype(np.float32) / 255.0
    right = right[::s, ::s].astype(np.float32) / 255.0
    disp = disp[::s, ::s] / s
    H, W = disp.shape
    f, baseline = 500.0, 0.1
    ok = np.isfinite(disp) & (disp > 0)
    depth = np.where(ok, f * baseline / np.where(ok, disp, 1.0), 0.0).astype(np.float32)
    K = np.array([[f, 0, W / 2], [0, f, H / 2], [0, 0, 1]], np.float32)
    T_right_left = np.eye(4, dtype=np.float32)
    T_right_left[0, 3] = -baseline
    warped, valid = inverse_warp(_b(right), _b(depth), _b(T_right_left), K)
    v = np.asarray(valid[0])
    assert v.mean() > 0.7
    err_warp = np.abs(np.asarray(warped[0]) - left)[v].mean()
    err_none = np.abs(right - left)[v].mean()
    assert err_warp < 0.5 * err_none, (err_warp, err_none)


@pytest.mark.parametrize(
    "src_shape, depth_shape, T_shape",
    [((1, 8, 8, 3), (1, 8, 9), (1, 4, 4)), ((1, 8, 8, 3), (1, 8, 8), (1, 3, 4)),
     ((8, 8, 3), (1, 8, 8), (1, 4, 4)), ((2, 8, 8, 3), (2, 8, 8), (1, 4, 4))],
)
def test_shape_mismatch_raises_value_error(src_shape, depth_shape, T_shape):
    with pytest.raises(ValueError):
        inverse_warp(jnp.zeros(src_shape), jnp.ones(depth_shape), jnp.zeros(T_shape), jnp.eye(3))
