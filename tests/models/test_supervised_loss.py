import jax
import jax.numpy as jnp
import numpy as np

from gr_jax.models.supervised_loss import (
    gradient_matching_loss,
    log_l1_loss,
    log_residual,
    pretrain_loss,
    silog_loss,
    valid_mask,
)

EPS = float(np.finfo(np.float32).eps)
KW = dict(max_depth=10.0, silog_weight=1.0, l1_log_weight=1.0, grad_weight=0.5,
          silog_lambda=0.85, grad_scales=3)


def _gt(seed=0):
    gt = jnp.asarray(np.random.default_rng(seed).uniform(0.5, 5.0, (2, 16, 20)), jnp.float32)
    return gt.at[:, :2, :3].set(0.0).at[1, 5, 5].set(jnp.nan)


def _loss(pred, gt):
    return jax.jit(lambda p, g: pretrain_loss(p, g, **KW))(pred, gt)


def test_perfect_prediction_zero_loss():
    gt = _gt()
    loss, parts = _loss(jnp.where(jnp.isfinite(gt) & (gt > 0), gt, 1.0), gt)
    # pred == gt bit for bit, so every log residual is log(x) - log(x) = 0 exactly and each
    # term is a sum of zeros; the bound only allows for a compiler that evaluates the two logs
    # differently (a few ulps of log(5) per pixel, as in the test below).
    assert abs(float(loss)) < 4 * 2 * 2 * (16 * EPS)


def test_known_values_and_scale_behaviour():
    gt = _gt()
    m = valid_mask(gt, 10.0)
    pred = jnp.where(m > 0, gt, 1.0) * 2.0
    d = log_residual(pred, gt, m)
    c = np.log(2.0)
    # Error budget in float32 ulps, independent of the CPU's reduction order: each d is
    # log(2 gt) - log(gt), two logs of magnitude < 4 (ulp <= 2 eps) within a few ulps each,
    # so d_err = 16 eps; a sum of n same-sign terms in any order is within n eps relative
    # (the recursive-summation bound; vectorised or pairwise orders do better).
    d_err = 16 * EPS
    n_img = float(m.sum(axis=(1, 2)).max())
    n_all = float(m.sum())
    np.testing.assert_allclose(log_l1_loss(d, m), c, rtol=n_all * EPS + d_err / c)
    # silog = mean(d^2) - lam mean(d)^2: both means carry the n eps bound, and lam = 0.85
    # cancels most of the value, so the relative bound grows by 1 / (1 - lam).
    lam = 0.85
    silog_abs = (1 + 2 * lam) * (n_img * EPS * c**2 + 2 * c * d_err)
    np.testing.assert_allclose(silog_loss(d, m, lam), (1 - lam) * c**2, atol=silog_abs, rtol=0)
    # lam = 1 is scale invariant: a constant d cancels exactly up to the same bound (the
    # observed value is a few e-6 on some CPUs, 0 on others).
    assert abs(float(silog_loss(d, m, 1.0))) < 3 * (n_img * EPS * c**2 + 2 * c * d_err)
    # gradient matching of a constant d: each |difference| <= 2 d_err, two directions, 4 scales.
    assert abs(float(gradient_matching_loss(d, m, 4))) < 4 * 2 * 2 * d_err


def test_gradient_matching_sees_structure():
    gt = _gt()
    m = valid_mask(gt, 10.0)
    ramp = jnp.linspace(0.0, 1.0, 20)[None, None, :] * jnp.ones((2, 16, 1))
    d = jnp.where(m > 0, ramp, 0.0)
    # interior: 19 valid steps of 1/19 per row; the value is a positive, bounded number
    g = float(gradient_matching_loss(d, m, 1))
    assert 0.03 < g < 0.06


def test_invalid_pixels_ignored_and_gradients_finite():
    gt = _gt()
    pred = jnp.full(gt.shape, 2.0)
    g = jax.jit(jax.grad(lambda p: pretrain_loss(p, gt, **KW)[0]))(pred)
    assert bool(jnp.all(jnp.isfinite(g)))
    assert float(jnp.abs(g[:, :2, :3]).max()) == 0.0
    assert float(jnp.abs(g[1, 5, 5])) == 0.0
    gt_far = gt.at[0, 8, 8].set(50.0)
    assert float(valid_mask(gt_far, 10.0)[0, 8, 8]) == 0.0


def test_empty_mask_is_finite_zero():
    gt = jnp.zeros((1, 8, 8))
    loss, _ = _loss(jnp.ones((1, 8, 8)), gt)
    assert float(loss) == 0.0
