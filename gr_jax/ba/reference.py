"""scipy.optimize.least_squares on the same BA objective: the test oracle and benchmark peer.

Free cameras are parameterised by (rotation vector, translation) of T_cw, free points by their
coordinates. robust_scope "component" hands scipy the whitened scalar residuals with its own
loss; "block" hands it one residual per observation, the whitened residual norm, so that
scipy's rho(f^2) is rho(|e|^2) (identical cost; slower for scipy, fine for small tests).
Reprojection terms only (no depth prior).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.optimize
import scipy.sparse
from scipy.spatial.transform import Rotation

from gr_jax.ba.config import DEFAULT_CONFIG, BAConfig
from gr_jax.ba.problem import BAProblem

_LOSS = {"huber": "huber", "cauchy": "cauchy", "squared": "linear"}


def _host(problem: BAProblem) -> dict:
    return {k: np.asarray(getattr(problem, k), np.float64 if k in ("T_wc", "points", "K", "uv",
                                                                    "weight") else None)
            for k in ("T_wc", "points", "K", "cam_idx", "pt_idx", "uv", "weight", "obs_mask",
                      "fixed_cam", "fixed_point")}


def _camera_points(R_cw, t_cw, X, cam, pt):
    return np.einsum("oij,oj->oi", R_cw[cam], X[pt]) + t_cw[cam]


def _project(p, K, cam, min_depth):
    Ko = K[cam] if K.ndim == 3 else K[None]
    z = np.maximum(p[:, 2], min_depth)
    return np.stack([Ko[:, 0, 0] * p[:, 0] / z + Ko[:, 0, 2],
                     Ko[:, 1, 1] * p[:, 1] / z + Ko[:, 1, 2]], -1)


def reference_residuals(problem: BAProblem, T_wc: np.ndarray, points: np.ndarray,
                        config: BAConfig) -> tuple[np.ndarray, np.ndarray]:
    """(pixel residuals [N, 2], information [N]) of the valid observations, float64 numpy."""
    h = _host(problem)
    valid = _valid(h, config)
    cam, pt = h["cam_idx"][valid], h["pt_idx"][valid]
    T = np.asarray(T_wc, np.float64)
    R_cw = np.swapaxes(T[:, :3, :3], 1, 2)
    t_cw = -np.einsum("cij,cj->ci", R_cw, T[:, :3, 3])
    p = _camera_points(R_cw, t_cw, np.asarray(points, np.float64), cam, pt)
    return _project(p, h["K"], cam, config.min_depth) - h["uv"][valid], h["weight"][valid]


def reference_cost(problem: BAProblem, T_wc: np.ndarray, points: np.ndarray,
                   config: BAConfig) -> float:
    """The BA cost 0.5 * sum rho of (T_wc, points), in float64 numpy (valid set from problem)."""
    r, w = reference_residuals(problem, T_wc, points, config)
    e = r * np.sqrt(w)[:, None]
    s = np.sum(e * e, -1) if config.robust_scope == "block" else e.reshape(-1) ** 2
    d2 = config.loss_scale ** 2
    if config.loss == "huber":
        rho = np.where(s <= d2, s, 2 * config.loss_scale * np.sqrt(s) - d2)
    elif config.loss == "cauchy":
        rho = d2 * np.log1p(s / d2)
    else:
        rho = s
    return 0.5 * float(np.sum(rho))


def reference_rmse(problem: BAProblem, T_wc: np.ndarray, points: np.ndarray,
                   config: BAConfig) -> float:
    """RMSE (px) of the valid reprojection residual components, as SolveInfo.final_rmse_px."""
    r, _ = reference_residuals(problem, T_wc, points, config)
    return float(np.sqrt(np.mean(r * r))) if r.size else 0.0


def _valid(h: dict, config: BAConfig) -> np.ndarray:
    T = h["T_wc"]
    R_cw = np.swapaxes(T[:, :3, :3], 1, 2)
    t_cw = -np.einsum("cij,cj->ci", R_cw, T[:, :3, 3])
    z = _camera_points(R_cw, t_cw, h["points"], h["cam_idx"], h["pt_idx"])[:, 2]
    return h["obs_mask"] & (h["weight"] > 0) & (z > config.min_depth)


def scipy_solve(problem: BAProblem, config: BAConfig = DEFAULT_CONFIG, *, jac: str = "2-point",
                x_scale="jac", ftol: float = 1e-8, xtol: float = 1e-8, gtol: float = 1e-8,
                max_nfev: int | None = None, max_seconds: float | None = None) -> dict:
    """Solve with least_squares(method="trf", jac_sparsity=...); stops at max_seconds.

    Returns dict(T_wc, points, cost, seconds, cpu_s, nfev, njev, status, message, timed_out).
    """
    h = _host(problem)
    valid = _valid(h, config)
    cam, pt = h["cam_idx"][valid], h["pt_idx"][valid]
    sw = np.sqrt(h["weight"][valid])[:, None]
    uv = h["uv"][valid]
    T = h["T_wc"]
    R_cw0 = np.swapaxes(T[:, :3, :3], 1, 2)
    t_cw0 = -np.einsum("cij,cj->ci", R_cw0, T[:, :3, 3])
    free_c = np.flatnonzero(~h["fixed_cam"])
    free_p = np.flatnonzero(~h["fixed_point"])
    nc, npt = free_c.size, free_p.size
    x0 = np.concatenate([Rotation.from_matrix(R_cw0[free_c]).as_rotvec().reshape(-1)
                         if nc else np.zeros(0), t_cw0[free_c].reshape(-1),
                         h["points"][free_p].reshape(-1)])

    def unpack(x):
        R_cw, t_cw, X = R_cw0.copy(), t_cw0.copy(), h["points"].copy()
        if nc:
            R_cw[free_c] = Rotation.from_rotvec(x[:3 * nc].reshape(-1, 3)).as_matrix()
            t_cw[free_c] = x[3 * nc:6 * nc].reshape(-1, 3)
        X[free_p] = x[6 * nc:].reshape(-1, 3)
        return R_cw, t_cw, X

    block = config.robust_scope == "block"

    def fun(x):
        R_cw, t_cw, X = unpack(x)
        e = (_project(_camera_points(R_cw, t_cw, X, cam, pt), h["K"], cam, config.min_depth)
             - uv) * sw
        return np.linalg.norm(e, axis=-1) if block else e.reshape(-1)

    rows_per = 1 if block else 2
    cam_col = np.full(T.shape[0], -1)
    cam_col[free_c] = np.arange(nc)
    pt_col = np.full(h["points"].shape[0], -1)
    pt_col[free_p] = np.arange(npt)
    rows, cols = [], []
    for k in range(rows_per):
        r = np.arange(cam.size) * rows_per + k
        c_ok = cam_col[cam] >= 0
        for j in range(3):
            rows += [r[c_ok], r[c_ok]]
            cols += [3 * cam_col[cam][c_ok] + j, 3 * nc + 3 * cam_col[cam][c_ok] + j]
        p_ok = pt_col[pt] >= 0
        for j in range(3):
            rows.append(r[p_ok])
            cols.append(6 * nc + 3 * pt_col[pt][p_ok] + j)
    rows, cols = np.concatenate(rows), np.concatenate(cols)
    sparsity = scipy.sparse.csr_matrix((np.ones(rows.size), (rows, cols)),
                                       shape=(cam.size * rows_per, x0.size))
    start, cpu = time.perf_counter(), time.process_time()
    timed_out = [False]

    def callback(intermediate_result):
        if max_seconds is not None and time.perf_counter() - start > max_seconds:
            timed_out[0] = True
            raise StopIteration

    out = scipy.optimize.least_squares(
        fun, x0, jac=jac, jac_sparsity=sparsity, method="trf", loss=_LOSS[config.loss],
        f_scale=config.loss_scale, x_scale=x_scale, ftol=ftol, xtol=xtol, gtol=gtol,
        max_nfev=max_nfev, callback=callback)
    seconds, cpu = time.perf_counter() - start, time.process_time() - cpu
    R_cw, t_cw, X = unpack(out.x)
    T_wc = np.tile(np.eye(4), (T.shape[0], 1, 1))
    T_wc[:, :3, :3] = np.swapaxes(R_cw, 1, 2)
    T_wc[:, :3, 3] = -np.einsum("cij,cj->ci", T_wc[:, :3, :3], t_cw)
    T_wc[h["fixed_cam"]] = T[h["fixed_cam"]]
    return dict(T_wc=T_wc, points=X, cost=float(out.cost), seconds=seconds, cpu_s=cpu,
                nfev=int(out.nfev),
                njev=int(out.njev or 0),
                status=int(out.status), message=str(out.message), timed_out=timed_out[0])
