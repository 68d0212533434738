"""Sensor model: vignetting profile, noise level, 8-bit output, determinism; blur timing."""

import jax
import numpy as np

from gr_jax.data.synthetic.sensor import SensorModel, apply_sensor, exposure_times, vignette


def test_vignette_falls_off_to_the_corners():
    v = np.asarray(vignette(49, 65, 0.3))
    assert np.isclose(v[24, 32], 1.0) and np.isclose(v[0, 0], 0.7, atol=1e-6)
    assert v[24, 0] < v[24, 16] < v[24, 32]


def test_sensor_noise_level_and_determinism():
    rgb = np.full((120, 160, 3), 0.5, np.float32)
    key = jax.random.PRNGKey(0)
    # a and b: the same jitted program on the same inputs and key, so equal bit for bit
    a = np.asarray(apply_sensor(rgb, key, 0.0, 1.0, 0.01, 0.0))
    b = np.asarray(apply_sensor(rgb, key, 0.0, 1.0, 0.01, 0.0))
    c = np.asarray(apply_sensor(rgb, jax.random.PRNGKey(1), 0.0, 1.0, 0.01, 0.0))
    assert a.dtype == np.uint8 and np.array_equal(a, b) and not np.array_equal(a, c)
    assert abs(a.mean() - 127.5) < 0.5
    assert abs(a.astype(float).std() / 255 - np.sqrt(0.01**2 + 1 / 255**2 / 12)) < 0.001


def test_exposure_times_centre_on_the_frame():
    t = np.array([1.0, 2.0])
    sub = exposure_times(t, SensorModel(exposure=0.01, blur_samples=5))
    assert sub.shape == (2, 5) and np.allclose(sub[:, 2], t)
    assert np.allclose(sub[:, -1] - sub[:, 0], 0.008)
    assert exposure_times(t, SensorModel()).shape == (2, 1)
