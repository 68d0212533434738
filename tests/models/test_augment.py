import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.models.augment import AugmentConfig, augment, photometric, random_flip


def _batch():
    rng = np.random.default_rng(0)
    depth = rng.uniform(1.0, 4.0, (8, 6, 10)).astype(np.float32)
    return jnp.asarray(rng.uniform(0, 1, (8, 6, 10, 3)), jnp.float32), jnp.asarray(depth)


def test_flip_moves_image_and_depth_together():
    img, dep = _batch()
    img2, dep2 = jax.jit(random_flip, static_argnums=3)(jax.random.PRNGKey(3), img, dep, 0.5)
    flipped = [bool(jnp.array_equal(dep2[i], dep[i, :, ::-1])) for i in range(8)]
    assert 0 < sum(flipped) < 8
    for i, f in enumerate(flipped):
        ref = img[i, :, ::-1] if f else img[i]
        np.testing.assert_array_equal(img2[i], ref)
        if not f:
            np.testing.assert_array_equal(dep2[i], dep[i])


def test_photometric_range_determinism_and_identity():
    img, dep = _batch()
    cfg = AugmentConfig()
    photo = jax.jit(photometric, static_argnums=2)
    a = photo(jax.random.PRNGKey(1), img, cfg)
    assert a.shape == img.shape and float(a.min()) >= 0.0 and float(a.max()) <= 1.0
    np.testing.assert_array_equal(a, photo(jax.random.PRNGKey(1), img, cfg))
    assert float(jnp.abs(a - img).mean()) > 1e-3
    off = AugmentConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    ai, di = jax.jit(augment, static_argnums=3)(jax.random.PRNGKey(2), img, dep, off)
    np.testing.assert_allclose(ai, img, atol=1e-6)
    np.testing.assert_array_equal(di, dep)


def test_grayscale_makes_some_images_grey_and_leaves_the_rest():
    from gr_jax.geometry.image import rgb_to_gray
    img, dep = _batch()
    off = AugmentConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    cfg = AugmentConfig(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, grayscale=0.5)
    out, d = jax.jit(augment, static_argnums=3)(jax.random.PRNGKey(5), img, dep, cfg)
    np.testing.assert_array_equal(d, dep)
    grey = [bool(jnp.allclose(out[i, ..., 0], out[i, ..., 2])) for i in range(8)]
    assert 0 < sum(grey) < 8
    for i, g in enumerate(grey):
        ref = jnp.repeat(rgb_to_gray(img[i])[..., None], 3, -1) if g else img[i]
        np.testing.assert_allclose(out[i], ref, atol=1e-6)
    assert not any(bool(jnp.allclose(img[i, ..., 0], img[i, ..., 2])) for i in range(8))
    np.testing.assert_allclose(augment(jax.random.PRNGKey(5), img, dep, off)[0], img, atol=1e-6)
