"""Final cost equals scipy.optimize.least_squares on the same robust objective (float64)."""

import jax
import numpy as np
import pytest
from ba_problems import to_problem

from gr_jax.ba import BAConfig, solve
from gr_jax.ba.reference import reference_cost, scipy_solve
from gr_jax.ba.synthetic import make_synthetic

TIGHT = dict(function_tolerance=1e-14, parameter_tolerance=1e-14, gradient_tolerance=1e-12,
             max_iterations=200)


@pytest.fixture(scope="module")
def small_with_outliers():
    s = make_synthetic(6, 40, obs_per_point=0, noise_px=1.0, seed=11)
    uv = s.uv.copy()
    uv[::13] += 8.0  # a few gross errors so the robust branch is exercised
    return s, uv


@pytest.mark.parametrize("scope", ["block", "component"])
def test_final_cost_equals_scipy(small_with_outliers, scope):
    s, uv = small_with_outliers
    config = BAConfig(robust_scope=scope, **TIGHT)
    with jax.enable_x64(True):
        p = to_problem(s, np.float64, uv=uv)
        assert p.points.dtype == np.float64
        out, info = solve(p, config)
        ours = float(info.final_cost)
        ref = scipy_solve(p, config, ftol=1e-15, xtol=1e-15, gtol=1e-15, max_nfev=500)
        np.testing.assert_allclose(reference_cost(p, out.T_wc, out.points, config), ours,
                                   rtol=1e-10)
        np.testing.assert_allclose(reference_cost(p, ref["T_wc"], ref["points"], config),
                                   ref["cost"], rtol=1e-10)
    assert info.summary()["reason"] != "damping_limit"
    np.testing.assert_allclose(ours, ref["cost"], rtol=1e-6)
    np.testing.assert_allclose(np.asarray(out.points[:40]), ref["points"][:40], atol=1e-4)
