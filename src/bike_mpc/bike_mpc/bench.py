"""Benchmark of one MPC step against the bare OSQP solve and a cvxpy (DPP) formulation.

Workload: the sequence of states of a closed-loop run (bike_model plant, bike_balance PID,
this MPC) on the ``short`` track at 14 km/h with the paper's noise, recorded once per
horizon. Then, on that same sequence:

* ``step``: :meth:`MpcTracker.step` (reference extraction, QP vector update, solve, result),
  wall time around the call;
* ``solve``: the bare ``OSQP.solve()`` of the same QP inside those steps
  (:attr:`MpcResult.solve_time_s`);
* ``cvxpy``: the same (condensed) QP written in cvxpy with Parameters (DPP, compiled once),
  solved by OSQP warm-started with the same settings, wall time of ``Problem.solve``;
* ``cvxpy_default``: the same cvxpy problem with ``Problem.solve()``'s defaults.

Garbage collection is disabled during the timed loops (all three alike).
"""

from __future__ import annotations

import argparse
import gc
import json
import sys
import time
import warnings

import numpy as np

__all__ = ["record_states", "time_steps", "cvxpy_replay", "run_benchmark", "main"]


#: Output bounds over the first 1 s of the prediction (docs/mpc.md, Benchmark): equal to
#: "all steps" at Hp = 10; at Hp = 50 the far horizon is unbounded.
BOUND_STEPS = 10


def bench_config(hp: int, kmh: float = 14.0, bound_steps: int | None = None):
    from .config import MpcConfig

    k = BOUND_STEPS if bound_steps is None else bound_steps
    return MpcConfig(Hp=hp, nominal_speed=kmh / 3.6, bound_steps=min(k, hp))


def record_states(hp: int, track: str = "short", kmh: float = 14.0, seed: int = 1):
    """Closed-loop run; returns the list of ``(MpcState, t)`` handed to the MPC."""
    from bike_balance.pid import BalancePid
    from bike_model.linear import TABLE2_GAINS
    from bike_model.noise import PaperNoise
    from bike_model.params import BikeParams
    from bike_model.plant import Plant, upright_state
    from bike_model.track import load_track

    from .state import state_from_plant
    from .tracker import MpcTracker

    v = kmh / 3.6
    traj = load_track(track)
    trk = MpcTracker(BikeParams(), TABLE2_GAINS, bench_config(hp, kmh))
    trk.set_path(traj)
    noise = PaperNoise(seed)
    plant = Plant(BikeParams(), disturbance=noise.disturbance)
    plant.reset(upright_state(v, x=traj.xy[0, 0], y=traj.xy[0, 1], psi=traj.psi[0]))
    pid = BalancePid(TABLE2_GAINS)
    out = []
    phi_ref, v_cmd = 0.0, v
    for i in range(60000):
        s = plant.state
        if i % 10 == 0:
            st = state_from_plant(s, pid.diagnostics if i else None, TABLE2_GAINS)
            res = trk.step(st, plant.t)
            if res.goal_reached:
                break
            out.append((st, plant.t))
            phi_ref, v_cmd = res.phi_ref, res.v_cmd
        plant.advance(pid.update(phi_ref, s[4] + noise.lean_noise(), s[6], 0.01), v_cmd, 0.01)
        if plant.fallen:
            break
    return out


def _tracker(hp: int, kmh: float, track: str):
    from bike_model.track import load_track

    from .tracker import MpcTracker

    trk = MpcTracker(config=bench_config(hp, kmh))
    trk.set_path(load_track(track))
    return trk


def time_steps(hp: int, states, repeats: int = 3, kmh: float = 14.0, track: str = "short",
               with_stats: bool = False):
    """Step and bare-solve times (s) over ``repeats`` passes of ``states`` (with
    ``with_stats``: also the iteration counts and the number of steps not solved)."""
    step_t, solve_t, its = [], [], []
    nfail = 0
    for _ in range(repeats):
        trk = _tracker(hp, kmh, track)
        trk.step(*states[0])  # warm-up outside the timing (first call allocations)
        trk.reset()
        gc.collect()
        gc.disable()
        try:
            pc = time.perf_counter
            for st, t in states:
                t0 = pc()
                res = trk.step(st, t)
                step_t.append(pc() - t0)
                solve_t.append(res.solve_time_s)
                its.append(res.iterations)
                nfail += res.status != "solved"
        finally:
            gc.enable()
    if with_stats:
        return np.array(step_t), np.array(solve_t), np.array(its), nfail
    return np.array(step_t), np.array(solve_t)


def _record_qp_data(hp: int, states, kmh: float, track: str):
    """The QP data ``(x0, r, u_prev, held)`` of every step, and the step solutions."""
    trk = _tracker(hp, kmh, track)
    qp = trk.qp
    data, sols = [], []
    orig = qp.update

    def spy(x0, r, u_prev, held=None):
        data.append((x0.copy(), r.copy(), qp.clip_u_prev(u_prev),
                     None if held is None else held.copy()))
        return orig(x0, r, u_prev, held)

    qp.update = spy
    for st, t in states:
        res = trk.step(st, t)
        sols.append(res.u_plan.copy())
    return trk, data, sols


def cvxpy_problem(qp):
    """The QP of :class:`bike_mpc.qp.MpcQp` in cvxpy with Parameters (DPP).

    The same condensed problem: ``Y = Py x0 + G U`` (``Py x0 - r`` is the parameter ``e0``,
    as a user condensing the prediction would write it), slacks, hard input/move bounds.
    Returns ``(problem, params, U)`` with ``params`` = dict of ``e0, up, ylo, yhi``.
    """
    import cvxpy as cp

    cfg = qp.config
    N, M, nu, ny = cfg.Hp, cfg.Hu, qp.layout.nu, qp.layout.ny
    nB = qp.layout.nB  # bounded output rows (bound_steps)
    G = qp.G
    U = cp.Variable(M * nu)
    e0 = cp.Parameter(N * ny)   # free response minus reference, Py x0 - r
    up = cp.Parameter(nu)
    ylo = cp.Parameter(nB)      # bounds on G U (free response removed), y_1..y_K
    yhi = cp.Parameter(nB)
    dU = cp.hstack([U[:nu] - up, U[nu:] - U[:-nu]])
    wq = np.sqrt(np.tile(cfg.Q, N))
    ws = np.sqrt(np.tile(cfg.S, M))
    wr = np.sqrt(np.tile(cfg.R, M))
    GU = G @ U
    cost = (cp.sum_squares(cp.multiply(wq, GU + e0)) + cp.sum_squares(cp.multiply(ws, dU))
            + cp.sum_squares(cp.multiply(wr, U - np.tile(cfg.u_ref, M))))
    cons = [U >= np.tile(cfg.u_min, M), U <= np.tile(cfg.u_max, M),
            dU >= np.tile(cfg.du_min, M), dU <= np.tile(cfg.du_max, M)]
    GB = GU[:nB] if nB < N * ny else GU
    if cfg.soft_outputs:
        Sl = cp.Variable(nB, nonneg=True)
        cost = cost + qp.q[qp.layout.nU:] @ Sl + cfg.slack_l2 * cp.sum_squares(Sl)
        cons += [GB + Sl >= ylo, GB - Sl <= yhi]
    else:
        cons += [GB >= ylo, GB <= yhi]
    prob = cp.Problem(cp.Minimize(cost), cons)
    assert prob.is_dpp()
    return prob, dict(e0=e0, up=up, ylo=ylo, yhi=yhi), U


def cvxpy_replay(hp: int, states, kmh: float = 14.0, track: str = "short",
                 default_settings: bool = False):
    """cvxpy solve times (s) over the QPs of ``states``, and the largest difference of the
    first input to the MPC's own solution.

    ``default_settings=False``: OSQP, warm-started, with the MPC's tolerances, no polish,
    same ``check_termination`` / ``adaptive_rho`` (the fair comparison). ``True``:
    ``Problem.solve()`` with cvxpy's defaults (its default QP solver and tolerances).
    """
    import cvxpy as cp

    trk, data, sols = _record_qp_data(hp, states, kmh, track)
    qp = trk.qp
    cfg = qp.config
    prob, p, U = cvxpy_problem(qp)
    big = 1e6  # cvxpy parameters must be finite
    K = qp.layout.K
    nB = qp.layout.nB
    ymin = np.tile(cfg.y_min, K)
    ymax = np.tile(cfg.y_max, K)
    err_bound = cfg.output_bounds_on == "error"
    if default_settings:
        opts = {}
    else:
        opts = dict(solver=cp.OSQP, warm_start=True, eps_abs=cfg.eps_abs,
                    eps_rel=cfg.eps_rel, max_iter=cfg.max_iter, polish=cfg.polish,
                    adaptive_rho=cfg.adaptive_rho, check_termination=cfg.check_termination,
                    rho=cfg.rho, sigma=cfg.sigma, alpha=cfg.alpha, scaling=cfg.scaling,
                    verbose=False)

    def load(x0, r, up, held):
        rf = r.ravel()
        free = qp.Py @ x0
        p["e0"].value = free - rf
        p["up"].value = up
        off = rf[:nB] if err_bound else 0.0
        hi = ymax + off - free[:nB]
        if held is not None and err_bound:
            hi[1::qp.layout.ny][held[:K]] = big
        p["ylo"].value = np.maximum(ymin + off - free[:nB], -big)
        p["yhi"].value = np.minimum(hi, big)

    load(*data[0])
    prob.solve(**opts)  # compile (DPP) outside the timing
    times, diffs = [], []
    gc.collect()
    gc.disable()
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # "solution may be inaccurate"
            for (x0, r, up, held), sol in zip(data, sols, strict=True):
                load(x0, r, up, held)
                t0 = time.perf_counter()
                prob.solve(**opts)
                times.append(time.perf_counter() - t0)
                if U.value is not None:
                    diffs.append(float(np.abs(U.value[:2] - sol[0]).max()))
    finally:
        gc.enable()
    return np.array(times), (max(diffs) if diffs else float("nan"))


def run_benchmark(hps=(10, 50), repeats: int = 3, kmh: float = 14.0, track: str = "short",
                  extra: bool = False) -> dict:
    """``{"hp10": {step_p50_ms, step_p99_ms, solve_p50_ms, solve_p99_ms, cvxpy_p50_ms,
    cvxpy_p99_ms, cvxpy_default_p50_ms}, "hp50": {...}}`` (with ``extra``: also ratios,
    sample count, iterations, fallbacks, the largest first-input difference to cvxpy and the
    iteration-free overhead)."""
    out = {}
    for hp in hps:
        states = record_states(hp, track, kmh)
        step_t, solve_t, its, nfail = time_steps(hp, states, repeats, kmh, track,
                                                 with_stats=True)
        cv_t, diff = cvxpy_replay(hp, states, kmh, track)
        cvd_t, diff_d = cvxpy_replay(hp, states, kmh, track, default_settings=True)
        ms = lambda a, q: float(np.percentile(a, q) * 1e3)  # noqa: E731
        row = {"step_p50_ms": ms(step_t, 50), "step_p99_ms": ms(step_t, 99),
               "solve_p50_ms": ms(solve_t, 50), "solve_p99_ms": ms(solve_t, 99),
               "cvxpy_p50_ms": ms(cv_t, 50), "cvxpy_p99_ms": ms(cv_t, 99),
               "cvxpy_default_p50_ms": ms(cvd_t, 50)}
        if extra:
            row.update(cvxpy_default_p99_ms=ms(cvd_t, 99), samples=int(step_t.size),
                       iter_p50=float(np.median(its)), iter_p99=float(np.percentile(its, 99)),
                       not_solved=int(nfail),
                       step_over_solve_p50=row["step_p50_ms"] / row["solve_p50_ms"],
                       cvxpy_over_step_p50=row["cvxpy_p50_ms"] / row["step_p50_ms"],
                       cvxpy_default_over_step_p50=row["cvxpy_default_p50_ms"]
                       / row["step_p50_ms"],
                       overhead_p50_ms=ms(step_t - solve_t, 50),
                       max_abs_u0_diff_vs_cvxpy=diff, max_abs_u0_diff_vs_cvxpy_default=diff_d)
        out[f"hp{hp}"] = {k: (round(v, 4) if isinstance(v, float) else v) for k, v in row.items()}
    return out


def add_arguments(parser: argparse.ArgumentParser) -> None:
    from bike_common.cli import number_at_least

    parser.add_argument("--json", action="store_true", help="print the result as JSON")
    parser.add_argument("--hp", type=number_at_least(1, int), nargs="+", default=[10, 50],
                        help="prediction horizons (default 10 50)")
    parser.add_argument("--repeats", type=number_at_least(1, int), default=3,
                        help="timed passes")
    parser.add_argument("--bound-steps", type=int, default=BOUND_STEPS,
                        help="output bounds over the first K steps (default 10; 0: all)")
    parser.add_argument("--extra", action="store_true",
                        help="also ratios, cvxpy p99, sample count, cvxpy agreement")


def run_from_args(args: argparse.Namespace) -> int:
    global BOUND_STEPS
    BOUND_STEPS = args.bound_steps
    res = run_benchmark(tuple(args.hp), args.repeats, extra=args.extra or not args.json)
    if args.json:
        print(json.dumps(res))
    else:
        for key, row in res.items():
            print(key)
            for k, v in row.items():
                print(f"  {k:28s} {v}")
    return 0


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="bench_mpc", description=__doc__.split("\n")[0])
    add_arguments(parser)
    return run_from_args(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
