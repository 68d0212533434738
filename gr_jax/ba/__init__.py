"""Bundle adjustment: problem pytree, robust reprojection residuals, sparse LM with a Schur
complement (full and points-only) and motion-only BA for tracking.

    problem = make_problem(T_wc, points, cam_idx, pt_idx, uv, K, fixed_cam=gauge)
    problem, info = solve(problem, BAConfig(loss_scale=2.0))   # jit: one compile per bucket
    T_wc, points = problem.T_wc[:C], problem.points[:P]        # drop the padding
    info.summary()  # iterations, final cost, final RMSE (px), reason, cost trace
"""

from gr_jax.ba.config import BAConfig
from gr_jax.ba.lm import REASONS, SolveInfo
from gr_jax.ba.motion_only import (
    motion_chi2,
    motion_only,
    pad_observations,
    translation_information,
)
from gr_jax.ba.problem import BAProblem, bucket_size, make_problem, problem_sizes
from gr_jax.ba.solver import observation_chi2, solve, solve_points

__all__ = [
    "REASONS", "BAConfig", "BAProblem", "SolveInfo", "bucket_size", "make_problem",
    "motion_chi2", "motion_only", "observation_chi2", "pad_observations", "problem_sizes",
    "translation_information",
    "solve", "solve_points",
]
