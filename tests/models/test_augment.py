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
