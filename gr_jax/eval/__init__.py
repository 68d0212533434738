"""Evaluation: depth metrics, trajectory metrics, mesh metrics, report tables."""

from gr_jax.eval.depth_metrics import METRIC_NAMES, depth_metrics
from gr_jax.eval.mesh_metrics import mesh_metrics
from gr_jax.eval.report import format_table
from gr_jax.eval.trajectory import align_trajectory, ate, rpe

__all__ = ["METRIC_NAMES", "align_trajectory", "ate", "depth_metrics",
           "format_table", "mesh_metrics", "rpe"]
