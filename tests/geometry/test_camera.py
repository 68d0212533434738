import jax
import jax.numpy as jnp
import numpy as np
import pytest

from gr_jax.geometry.camera import Intrinsics, backproject, pixel_grid, project, rescale


def test_K_and_inverse(intr):
    np.testing.assert_allclose(intr.K @ intr.K_inv, np.eye(3), atol=1e-5)
    K2 = Intrinsics.from_matrix(intr.K, 64, 48)
    np.testing.assert_allclose(K2.K, intr.K)


def test_rescale_centre_convention():
    intr = Intrinsics.create(100.0, 90.0, 79.5, 59.5, 160, 120)
    half = rescale(intr, (80, 60))
    assert (half.width, half.height) == (80, 60)
    np.testing.assert_allclose([half.fx, half.fy, half.cx, half.cy], [50, 45, 39.5, 29.5])
    back = rescale(half, (160, 120))
    np.testing.assert_allclose(back.K, intr.K, atol=1e-5)


def test_project_backproject_round_trip(intr):
    depth = jnp.full((intr.height, intr.width), 2.5) + jnp.arange(intr.width) * 0.01
    pts = backproject(depth, intr)
    uv, z = project(pts, intr)
    np.testing.assert_allclose(uv, pixel_grid(intr.height, intr.width), atol=1e-4)
    np.testing.assert_allclose(z, depth, atol=1e-6)


def test_batched_backproject_per_camera_K(intr):
    Ks = jnp.stack([intr.K, rescale(intr, (32, 24)).K])
    pts = backproject(jnp.ones((2, 4, 5)), Ks)
    assert pts.shape == (2, 4, 5, 3)
    np.testing.assert_allclose(pts[1, 0, 0, 0], (0 - Ks[1, 0, 2]) / Ks[1, 0, 0], rtol=1e-6)


def test_project_behind_camera_is_finite_with_finite_gradient(intr):
    pts = jnp.array([[0.1, 0.2, 0.0], [0.1, 0.2, -1.0]])
    uv, z = project(pts, intr)
    assert np.isfinite(np.asarray(uv)).all()
    g = jax.grad(lambda p: project(p, intr)[0].sum())(pts)
    assert np.isfinite(np.asarray(g)).all()


def test_intrinsics_is_a_pytree_through_jit(intr):
    f = jax.jit(lambda i: rescale(i, (32, 24)).K)
    # jitted vs eager: XLA may fuse (cx + 0.5) s - 0.5 into one FMA, a rounding apart
    np.testing.assert_allclose(f(intr), rescale(intr, (32, 24)).K,
                               rtol=2 * np.finfo(np.float32).eps)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="points"):
        project(jnp.ones((4, 2)), jnp.eye(3))
    with pytest.raises(ValueError, match="K"):
        Intrinsics.from_matrix(jnp.eye(4), 10, 10)
