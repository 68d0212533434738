"""Bundle-adjustment solver settings (a frozen, hashable dataclass: a static jit argument)."""

from __future__ import annotations

import dataclasses
import math

LOSSES = ("huber", "cauchy", "squared")
SCOPES = ("block", "component")
JACOBIANS = ("analytic", "autodiff")


@dataclasses.dataclass(frozen=True)
class BAConfig:
    """Robust loss, residual and Levenberg-Marquardt settings.

    The cost is 0.5 * sum rho(s) with s the whitened squared error (information x px^2) and
    rho(s) = s, Huber 2 d sqrt(s) - d^2 beyond d^2, or Cauchy d^2 log(1 + s / d^2) (the
    definitions of Ceres and of scipy.optimize.least_squares with f_scale = d). robust_scope
    "block" applies rho to each observation's whole residual (Ceres, g2o); "component" applies
    it to each scalar residual (scipy's loss).
    """

    loss: str = "huber"
    loss_scale: float = math.sqrt(5.991)  # chi2 95% for 2 dof, in whitened pixels (ORB-SLAM)
    robust_scope: str = "block"
    min_depth: float = 1e-3  # observations nearer at the start are masked; depth is clamped
    depth_weight: float = 1.0  # weight of the virtual-right-point residual; 0 switches it off
    jacobian: str = "analytic"
    max_iterations: int = 50
    function_tolerance: float = 1e-6  # on the relative cost decrease of an accepted step
    parameter_tolerance: float = 1e-8  # on |step| / (|x| + tol)
    gradient_tolerance: float = 1e-10  # on max |gradient|
    initial_damping: float = 1e-4
    min_damping: float = 1e-12
    max_damping: float = 1e12
    min_diagonal: float = 1e-6  # Marquardt scaling diag(H) is clamped to [min, max]
    max_diagonal: float = 1e32
    min_relative_decrease: float = 1e-3  # gain ratio below which a step is rejected

    def __post_init__(self) -> None:
        for name, value, options in (("loss", self.loss, LOSSES),
                                     ("robust_scope", self.robust_scope, SCOPES),
                                     ("jacobian", self.jacobian, JACOBIANS)):
            if value not in options:
                raise ValueError(f"BAConfig.{name}: expected one of {options}, got {value!r}")
        if self.loss_scale <= 0 or self.min_depth <= 0 or self.depth_weight < 0:
            raise ValueError("BAConfig: loss_scale, min_depth must be > 0, depth_weight >= 0")
        if self.max_iterations < 1:
            raise ValueError("BAConfig.max_iterations: expected >= 1")
        if not 0 < self.min_damping <= self.initial_damping <= self.max_damping:
            raise ValueError("BAConfig: need 0 < min_damping <= initial_damping <= max_damping")


DEFAULT_CONFIG = BAConfig()
