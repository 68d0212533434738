"""Bundle-adjustment benchmark: gr_jax sparse LM (Schur complement) vs scipy least_squares.

Problems from `gr_jax.ba.synthetic.make_synthetic`: a ring of cameras around a Gaussian point
cloud, ~6 observations per point, 1 px pixel noise, perturbed initialisation (0.02 rad,
0.1 m, 0.1 m), first two cameras fixed (the gauge). Huber loss (delta 2.45 px) applied per
scalar residual (robust_scope="component"), which is scipy's own loss, so both minimise the
same objective: scipy least_squares(method="trf", jac="2-point", jac_sparsity, x_scale="jac",
loss="huber", default tolerances) runs on the same problem in the same process, capped at
--scipy-cap seconds (checked once per scipy iteration); its time is the baseline only when it
terminates within 1e-4 relative of our final cost, else baseline_value is null (baseline_note
says where it stopped). final_cost is re-evaluated in float64 numpy for both. Also printed:
ours with the default per-observation Huber ("_block" cases), analytic vs autodiff Jacobian
time, and motion-only BA. Times are the best of a few runs after compile.

Dense peer ("_dense" case, small problem): jaxopt.LevenbergMarquardt (materialised Jacobian,
Cholesky) in the same process on the same component-Huber objective, written as plain least
squares with residuals sign(e) sqrt(rho(e^2)) over a local chart (free camera twists about the
initial poses, free point coordinates): the generic dense LM a JAX user would reach for first.
Its time is the baseline only when it ends within SAME_COST of our final cost.

Schur paths ("window_*" cases): a local-BA window (22 cameras sharing 4000 points, 10
observations each, as local mapping's windows are) and a sparse map (60 cameras, 6000 points
seen 3 times), each solved with the pair Schur complement and with the dense one
(`make_problem(schur=...)`) in the same process, 10 iterations as local mapping runs; the
"auto" row says which one make_problem picks there.
"""

from __future__ import annotations

import importlib.metadata
import os
import time
import warnings

import jax
import jax.numpy as jnp
import numpy as np
from _common import emit, parser

from gr_jax.ba import BAConfig, make_problem, motion_only, solve
from gr_jax.ba import residuals as res
from gr_jax.ba.reference import reference_cost, reference_rmse, scipy_solve
from gr_jax.ba.solver import _gather
from gr_jax.ba.synthetic import K_DEFAULT, look_at, make_synthetic, project_np

BENCH = "ba"
CASES = [(10, 1000), (30, 5000), (100, 20000)]
# scipy wall-clock caps: 10/1k converges in ~50 s and 30/5k in ~350 s on 2 loaded cores;
# 100/20k would need ~500 iterations at ~1.5 s, so it gets a short cap (whole run < ~10 min).
SCIPY_CAPS = {(10, 1000): 90.0, (30, 5000): 360.0, (100, 20000): 45.0}
SAME_COST = 1e-4  # scipy's time counts only if it ends within this relative cost of ours
DENSE_CASE = (10, 200)  # jaxopt's dense LM: J is [2 O, 6 C + 3 P] = [2400, 648] here
DENSE_MAXITER = 50
SCHUR_CASES = {"window_22cam_4k": (22, 4000, 10), "window_60cam_6k_sparse": (60, 6000, 3)}


def _problem(C: int, P: int, obs_per_point: int = 6, schur: str = "pairs"):
    s = make_synthetic(C, P, obs_per_point=obs_per_point, noise_px=1.0, seed=0)
    p = make_problem(s.T_wc_init.astype(np.float32), s.points_init.astype(np.float32),
                     s.cam_idx, s.pt_idx, s.uv.astype(np.float32), s.K.astype(np.float32),
                     fixed_cam=s.fixed_cam, schur=schur)
    return s, p


def _compile_and_time(lower, args: tuple, repeats: int):
    """(lower + compile seconds, best of `repeats` run seconds, last output) of lower()."""
    t0 = time.perf_counter()
    compiled = lower().compile()
    compile_s = time.perf_counter() - t0
    best, out = np.inf, None
    for _ in range(repeats):
        t0 = time.perf_counter()
        out = jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    return compile_s, best, out


def _solve_timed(problem, config, repeats: int):
    return _compile_and_time(lambda: solve.lower(problem, config), (problem,), repeats)


def _jacobian_times(problem, config, repeats: int = 5) -> dict[str, float]:
    times = {}
    for name, fn in (("analytic", res.analytic_jacobians), ("autodiff", res.autodiff_jacobians)):
        f = jax.jit(lambda T, X, fn=fn: fn(*_gather(problem, T, X, config)))
        jax.block_until_ready(f(problem.T_wc, problem.points))
        t0 = time.perf_counter()
        for _ in range(repeats):
            jax.block_until_ready(f(problem.T_wc, problem.points))
        times[name] = (time.perf_counter() - t0) / repeats
    return times


def run_case(C: int, P: int, scipy_cap: float, repeats: int) -> None:
    s, p = _problem(C, P)
    O = s.uv.shape[0]
    case = f"{C}cam_{P // 1000}k"
    config = BAConfig(robust_scope="component")
    compile_s, solve_s, (out, info) = _solve_timed(p, config, repeats)
    summary = info.summary()
    cost = reference_cost(p, out.T_wc, out.points, config)
    ref = scipy_solve(jax.tree_util.tree_map(np.asarray, p), config, max_seconds=scipy_cap)
    ref_cost = ref["cost"]
    ref_rmse = reference_rmse(p, ref["T_wc"], ref["points"], config)
    same_cost = ref_cost <= cost * (1 + SAME_COST)
    converged = not ref["timed_out"] and ref["status"] > 0 and same_cost
    verdict = "reached our cost" if converged else (
        "stopped at the cap" if ref["timed_out"] else "terminated above our cost")
    note = (f"scipy {verdict} after {ref['seconds']:.1f} s ({ref['cpu_s']:.1f} s CPU) "
            f"(cap {scipy_cap:.0f} s), {ref['njev']} iterations, {ref['nfev']} evaluations, "
            f"cost {ref_cost:.6g} (ours {cost:.6g}), RMSE {ref_rmse:.3f} px: {ref['message']}")
    base = dict(baseline="scipy")
    sized = dict(cameras=C, points=P, observations=O)
    emit(BENCH, case, "compile_s", compile_s, "s", **sized)
    if converged:
        emit(BENCH, case, "solve_s", solve_s, "s", **base, baseline_value=ref["seconds"],
             speedup=ref["seconds"] / solve_s, baseline_note=note)
    else:
        emit(BENCH, case, "solve_s", solve_s, "s", **base, baseline_value=None,
             baseline_note=note, speedup_at_least=ref["seconds"] / solve_s)
    emit(BENCH, case, "iterations", summary["iterations"], "iterations", **base,
         baseline_value=ref["njev"], reason=summary["reason"])
    emit(BENCH, case, "final_rmse_px", summary["final_rmse_px"], "px", **base,
         baseline_value=ref_rmse, initial_rmse_px=reference_rmse(p, p.T_wc, p.points, config))
    emit(BENCH, case, "final_cost", cost, "cost", **base, baseline_value=ref_cost,
         relative_difference=(ref_cost - cost) / cost)

    block = BAConfig()
    compile_s, solve_s, (out, info) = _solve_timed(p, block, repeats)
    summary = info.summary()
    emit(BENCH, case + "_block", "compile_s", compile_s, "s")
    emit(BENCH, case + "_block", "solve_s", solve_s, "s")
    emit(BENCH, case + "_block", "iterations", summary["iterations"], "iterations",
         reason=summary["reason"])
    emit(BENCH, case + "_block", "final_rmse_px", summary["final_rmse_px"], "px")
    for name, t in _jacobian_times(p, block).items():
        emit(BENCH, case, f"jacobian_{name}_s", t, "s", observations=O)


def _dense_residual_fn(p, config: BAConfig):
    """x -> residuals sign(e) sqrt(rho(e^2)) (x: free camera twists, then free points)."""
    h = jax.tree_util.tree_map(np.asarray, p)
    free_c, free_p = np.flatnonzero(~h.fixed_cam), np.flatnonzero(~h.fixed_point)
    obs = np.flatnonzero(h.obs_mask)
    cam, pt, uv = h.cam_idx[obs], h.pt_idx[obs], jnp.asarray(h.uv[obs])
    sw = jnp.sqrt(jnp.asarray(h.weight[obs]))[:, None]
    T0, X0, K = jnp.asarray(h.T_wc), jnp.asarray(h.points), jnp.asarray(h.K)
    d, d2 = config.loss_scale, config.loss_scale ** 2

    def fun(x):
        twist = x[: 6 * free_c.size].reshape(-1, 6)
        T = T0.at[free_c].set(res.retract(T0[free_c], twist))
        X = X0.at[free_p].set(x[6 * free_c.size:].reshape(-1, 3))
        R_cw, t_cw = res.camera_from_world(T)
        e = (res.residuals(R_cw[cam], t_cw[cam], X[pt], uv, K, min_depth=config.min_depth)
             * sw).reshape(-1)
        s = e * e
        rho = jnp.where(s <= d2, s, 2 * d * jnp.sqrt(s) - d2)  # Huber, as BAConfig
        return jnp.sign(e) * jnp.sqrt(rho)

    def unpack(x):
        T = T0.at[free_c].set(res.retract(T0[free_c], x[: 6 * free_c.size].reshape(-1, 6)))
        return T, X0.at[free_p].set(x[6 * free_c.size:].reshape(-1, 3))

    x0 = jnp.concatenate([jnp.zeros(6 * free_c.size, X0.dtype), X0[free_p].reshape(-1)])
    return fun, unpack, x0


def run_dense_peer(C: int, P: int, repeats: int) -> None:
    """Ours vs jaxopt.LevenbergMarquardt (dense) on one small problem, same objective."""
    with warnings.catch_warnings():  # jaxopt warns at import that it is no longer maintained
        warnings.simplefilter("ignore", DeprecationWarning)
        import jaxopt

    s, p = _problem(C, P)
    O = s.uv.shape[0]
    case = f"{C}cam_{P}pts_dense"
    config = BAConfig(robust_scope="component")
    compile_s, solve_s, (out, info) = _solve_timed(p, config, repeats)
    cost = reference_cost(p, out.T_wc, out.points, config)
    fun, unpack, x0 = _dense_residual_fn(p, config)
    # xtol 1e-6 (a few float32 ulps of |x|; smaller never fires in float32), jaxopt's default
    # gtol; maxiter bounds the run (~1 s per iteration on 2 loaded cores: J^T J is dense)
    lm = jaxopt.LevenbergMarquardt(residual_fun=fun, materialize_jac=True, solver="cholesky",
                                   maxiter=DENSE_MAXITER, xtol=1e-6, gtol=1e-3)
    peer_compile_s, peer_s, sol = _compile_and_time(lambda: jax.jit(lm.run).lower(x0), (x0,),
                                                    repeats)
    T_peer, X_peer = unpack(sol.params)
    peer_cost = reference_cost(p, T_peer, X_peer, config)
    same_cost = peer_cost <= cost * (1 + SAME_COST)
    note = (f"jaxopt {importlib.metadata.version('jaxopt')} LevenbergMarquardt "
            "(materialize_jac, cholesky), "
            f"{int(sol.state.iter_num)} iterations (cap {DENSE_MAXITER}), "
            f"cost {peer_cost:.6g} (ours {cost:.6g}), "
            f"{'reached' if same_cost else 'ended above'} our cost within {SAME_COST:g}")
    base = dict(baseline="jaxopt_lm_dense")
    # a ratio measured while the 1-min load exceeds 1 per core is not reportable
    emit(BENCH, case, "load_avg", os.getloadavg()[0], "runnable processes (1 min)",
         cores=os.cpu_count())
    emit(BENCH, case, "compile_s", compile_s, "s", cameras=C, points=P, observations=O,
         **base, baseline_value=peer_compile_s)
    emit(BENCH, case, "solve_s", solve_s, "s", **base,
         baseline_value=peer_s if same_cost else None, baseline_note=note,
         **({"speedup": peer_s / solve_s} if same_cost else {}))
    emit(BENCH, case, "iterations", info.summary()["iterations"], "iterations", **base,
         baseline_value=int(sol.state.iter_num))
    emit(BENCH, case, "final_cost", cost, "cost", **base, baseline_value=peer_cost,
         relative_difference=(peer_cost - cost) / cost)


def run_schur_case(name: str, repeats: int) -> None:
    C, P, k = SCHUR_CASES[name]
    config = BAConfig(max_iterations=10)
    times = {}
    for schur in ("pairs", "dense", "auto"):
        s, p = _problem(C, P, k, schur)
        compile_s, solve_s, (out, info) = _solve_timed(p, config, repeats)
        times[schur] = solve_s
        extra = dict(baseline="pairs", baseline_value=times["pairs"]) if schur != "pairs" \
            else {}
        emit(BENCH, f"{name}_{schur}", "solve_s", solve_s, "s", picked=p.schur,
             cameras=C, points=P, observations=int(s.uv.shape[0]),
             iterations=int(info.iterations), final_rmse_px=float(info.final_rmse_px),
             compile_s=compile_s, load_per_core=round(os.getloadavg()[0] / os.cpu_count(), 2),
             **extra)


def run_motion(n: int, repeats: int = 20) -> None:
    rng = np.random.default_rng(1)
    T = look_at(np.array([0.3, -5.0, 0.4]), np.zeros(3))
    X = rng.normal(0, 1.0, (n, 3))
    uv = project_np(T, X, K_DEFAULT)[0] + rng.normal(0, 1.0, (n, 2))
    T0 = T.copy()
    T0[:3, 3] += [0.1, -0.05, 0.08]
    args = [jnp.asarray(a, jnp.float32) for a in (T0, X, uv, K_DEFAULT)]
    t0 = time.perf_counter()
    compiled = motion_only.lower(*args).compile()
    compile_s = time.perf_counter() - t0
    best = np.inf
    for _ in range(repeats):
        t0 = time.perf_counter()
        out, info = jax.block_until_ready(compiled(*args))
        best = min(best, time.perf_counter() - t0)
    case = f"motion_only_{n}obs"
    emit(BENCH, case, "compile_s", compile_s, "s")
    emit(BENCH, case, "solve_s", best, "s")
    emit(BENCH, case, "iterations", int(info.iterations), "iterations",
         reason=info.summary()["reason"])
    emit(BENCH, case, "final_rmse_px", float(info.final_rmse_px), "px")


def main() -> None:
    ap = parser(__doc__)
    ap.add_argument("--scipy-cap", type=float, default=None,
                    help="wall-clock cap of every scipy run in seconds (default per case; "
                         "20 with --quick)")
    dense_name = f"{DENSE_CASE[0]}cam_{DENSE_CASE[1]}pts_dense"
    ap.add_argument("--case", choices=[f"{C}cam_{P // 1000}k" for C, P in CASES] + [dense_name]
                    + list(SCHUR_CASES),
                    help="run only this BA case (and no motion-only cases)")
    args = ap.parse_args()
    cases = CASES[:1] if args.quick else CASES
    for name in () if args.quick else SCHUR_CASES:
        if args.case in (None, name):
            run_schur_case(name, repeats=5)
    if args.case:
        cases = [(C, P) for C, P in CASES if f"{C}cam_{P // 1000}k" == args.case]
    for C, P in cases:
        cap = args.scipy_cap or (20.0 if args.quick else SCIPY_CAPS[(C, P)])
        run_case(C, P, cap, repeats=2 if args.quick else 3)
    if args.case in (None, dense_name):
        run_dense_peer(*DENSE_CASE, repeats=2 if args.quick else 3)
    for n in () if args.case else (200,) if args.quick else (200, 1000):
        run_motion(n)


if __name__ == "__main__":
    main()
