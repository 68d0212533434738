"""Helpers shared by the BA tests (a plain module: `from conftest import` resolves to whichever
conftest.py pytest imported last, which depends on the command line)."""

import dataclasses

import numpy as np

from gr_jax.ba.problem import make_problem


def to_problem(s, dtype=np.float32, **kw):
    """BAProblem from a SyntheticBA at its perturbed initialisation; kw overrides uv, K,
    T_wc_init, points_init or passes make_problem arguments."""
    fields = {"uv", "K", "T_wc_init", "points_init"}
    s = dataclasses.replace(s, **{k: v for k, v in kw.items() if k in fields})
    args = dict(fixed_cam=s.fixed_cam)
    args.update({k: v for k, v in kw.items() if k not in fields})
    return make_problem(s.T_wc_init.astype(dtype), s.points_init.astype(dtype), s.cam_idx,
                        s.pt_idx, s.uv.astype(dtype), s.K.astype(dtype), **args)


# 12 cameras see all 100 points: every solver test shares one jit bucket.
SIZE = dict(num_cams=12, num_points=100, obs_per_point=0)
