import jax
import jax.numpy as jnp
import numpy as np
import pytest
import skimage.data
from jax.test_util import check_grads

from gr_jax.geometry.camera import Intrinsics
from gr_jax.geometry.image import SSIM_C2, dssim, image_gradients, resize, rgb_to_gray, ssim

EPS = float(np.finfo(np.float32).eps)


@pytest.fixture
def photo():
    img = skimage.data.astronaut()[::8, ::8].astype(np.float32) / 255.0
    return jnp.asarray(img)[None]


def test_ssim_identity_symmetry_and_range(photo):
    np.testing.assert_allclose(ssim(photo, photo), 1.0, atol=1e-4)
    noisy = jnp.clip(photo + 0.1 * jax.random.normal(jax.random.key(0), photo.shape), 0, 1)
    s = ssim(photo, noisy)
    # Symmetric by construction; what a compiler may still round differently is the variance
    # E[x^2] - mu^2 (|error| ~ eps for values in [0, 1]), divided by a denominator >= C2.
    np.testing.assert_allclose(s, ssim(noisy, photo), atol=4 * EPS / SSIM_C2)
    assert float(s.mean()) < 0.9
    d = dssim(photo, noisy)
    assert float(d.min()) >= 0.0 and float(d.max()) <= 1.0


def test_ssim_matches_hand_computed_window():
    rng = np.random.default_rng(0)
    x = rng.random((1, 5, 5, 1)).astype(np.float32)
    y = rng.random((1, 5, 5, 1)).astype(np.float32)
    # centre pixel: plain 3x3 window, no padding involved; reference in float64
    wx, wy = x[0, 1:4, 1:4, 0].astype(np.float64), y[0, 1:4, 1:4, 0].astype(np.float64)
    mx, my = wx.mean(), wy.mean()
    sx, sy = (wx**2).mean() - mx**2, (wy**2).mean() - my**2
    sxy = (wx * wy).mean() - mx * my
    c1, c2 = 0.01**2, 0.03**2
    factors = [2 * mx * my + c1, 2 * sxy + c2, mx**2 + my**2 + c1, sx + sy + c2]
    ref = factors[0] * factors[1] / (factors[2] * factors[3])
    # float32: each factor is a few 9-term window means of values in [0, 1] (absolute error
    # <= ~24 eps, cancellation included), so SSIM's relative error is 24 eps sum 1/|factor|.
    rtol = 24 * EPS * sum(1 / abs(f) for f in factors)
    np.testing.assert_allclose(ssim(jnp.asarray(x), jnp.asarray(y))[0, 2, 2, 0], ref, rtol=rtol)


def test_ssim_gradient_matches_finite_differences(photo):
    x = photo[:, :8, :8]
    y = jnp.clip(x + 0.05, 0, 1)
    with jax.enable_x64(True):
        check_grads(lambda a: dssim(a, y.astype(jnp.float64)).sum(),
                    (x.astype(jnp.float64),), order=1, modes=["rev"])


def test_gradients_and_gray(photo):
    dx, dy = image_gradients(photo)
    assert dx.shape == (1, 64, 63, 3) and dy.shape == (1, 63, 64, 3)
    # one rounding of a difference of values in [0, 1] on each side: half an ulp of 1 each
    np.testing.assert_allclose(dx[0, 3, 4], photo[0, 3, 5] - photo[0, 3, 4], atol=EPS)
    g = rgb_to_gray(jnp.ones((2, 3, 3)) * jnp.array([1.0, 0.0, 0.0]))
    np.testing.assert_allclose(g, 0.299, atol=1e-6)


def test_resize_returns_rescaled_intrinsics(photo):
    intr = Intrinsics.create(50.0, 50.0, 31.5, 31.5, 64, 64)
    out, intr2 = resize(photo, (32, 16), intr)
    assert out.shape == (1, 16, 32, 3)
    assert (intr2.width, intr2.height) == (32, 16)
    np.testing.assert_allclose([intr2.fx, intr2.fy, intr2.cx, intr2.cy], [25, 12.5, 15.5, 7.5])
    const = jnp.full((1, 10, 10, 3), 0.3)
    np.testing.assert_allclose(resize(const, (5, 5))[0], 0.3, atol=1e-6)


def test_ssim_shape_mismatch_raises():
    with pytest.raises(ValueError, match="x"):
        ssim(jnp.zeros((1, 4, 4, 3)), jnp.zeros((1, 4, 5, 3)))
