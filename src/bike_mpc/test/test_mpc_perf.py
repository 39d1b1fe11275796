"""Solver accuracy and status of the condensed QP on closed-loop states (not timed)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from bike_mpc import bench
from bike_mpc.qp import MpcQp

TIGHT = dict(eps_abs=1e-9, eps_rel=1e-9, max_iter=400000, polish=True, time_limit=0.0,
             warm_start=False)


@pytest.fixture(scope="module")
def qp_data_hp10():
    states = bench.record_states(10)
    trk, data, _ = bench._record_qp_data(10, states, 14.0, "short")
    return trk.qp, data


def _random_reachable(rng, data, n):
    """``n`` consecutive closed-loop QPs from a random start (the warm start is the previous
    sample's solution, as in the loop), the states perturbed a little (still reachable)."""
    out = []
    i0 = int(rng.integers(0, len(data) - n))
    for i in range(i0, i0 + n):
        x0, r, up, held = data[i]
        x0 = x0.copy()
        x0[5:] += rng.normal(0.0, [2e-3, 2e-3, 1e-3, 5e-4])
        out.append((x0, r, up + rng.normal(0.0, [5e-3, 1e-3]), held))
    return out


def test_warm_started_solve_agrees_with_cold_tight_solve(qp_data_hp10):
    qp, data = qp_data_hp10
    A, B, C = qp.model
    warm = MpcQp(A, B, C, qp.config)
    cold = MpcQp(A, B, C, replace(qp.config, **TIGHT))
    rng = np.random.default_rng(3)
    errs, costs = [], []
    for d in _random_reachable(rng, data, 150):
        warm.update(*d)
        sw = warm.solve()
        cold.update(*d)
        sc = cold.solve()
        assert sw.ok and sc.status == "solved"
        errs.append(np.abs(sw.U[0] - sc.U[0]).max())
        costs.append(abs(sw.cost - sc.cost) / max(1.0, abs(sc.cost)))
    # eps 1e-4, check_termination 25: first input within 2e-2 (seen 1.1e-2), objective 2 %
    assert max(errs) < 2e-2, max(errs)
    assert np.median(errs) < 5e-3
    assert max(costs) < 2e-2


def test_hp50_closed_loop_solves_return_solved():
    """Hp = 50 with the benchmark's bound_steps = 10 (output bounds over the first 1 s):
    every closed-loop QP solves within max_iter (with bounds over all 50 steps ~0.5 % did
    not, docs/mpc.md)."""
    states = bench.record_states(50)
    trk, data, _ = bench._record_qp_data(50, states, 14.0, "short")
    qp = trk.qp
    A, B, C = qp.model
    # the configured iteration limit, no wall-clock limit (the test machine is shared)
    q = MpcQp(A, B, C, replace(qp.config, time_limit=0.0))
    statuses = []
    for d in data:
        q.update(*d)
        statuses.append(q.solve().status)
    bad = [s for s in statuses if s != "solved"]
    assert not bad, (len(bad), len(statuses), sorted(set(bad)))
