"""BikeEstimator API and robustness: NaN, gating, outages, delayed and reordered messages."""

import functools
import math

import numpy as np
import pytest

from bike_estimation import BikeEstimator, Estimate, EstimatorConfig
from bike_estimation.model import N_STATE, STATE_NAMES
from bike_estimation.scenario import Run, deliver, run_filter, simulate, wrap


@functools.cache
def _run(seed=3, duration=30.0, gnss_enu=True):
    return simulate(None, 14.0, seed=seed, duration=duration, sensors="suite",
                    gnss_enu=gnss_enu)


def _p0():
    return np.diag([0.05, 0.05, 0.02, 0.05, 0.01, 0.02, 0.005, 0.1, 0.005, 0.005]) ** 2


def _est(run, **cfg):
    return BikeEstimator(None, EstimatorConfig(**cfg), x0=run.truth[0], P0=_p0(), t0=0.0)


def _err(trace, run):
    e = trace.x - run.truth
    e[:, 2] = wrap(e[:, 2])
    return e


def test_api_estimate_fields_and_stats():
    run = _run()
    est = _est(run)
    run_filter(run, est)
    e = est.estimate()
    assert isinstance(e, Estimate)
    assert e.state.shape == (N_STATE,) and e.cov.shape == (N_STATE, N_STATE)
    for i, name in enumerate(STATE_NAMES):
        assert getattr(e, name) == e.state[i]
    assert e.valid and e.t == est.t == pytest.approx(run.t[-1])
    assert len(e.bike_state_covariance()) == 64
    assert e.as_dict()["phi"] == e.phi
    for name in ("imu", "steer", "wheel", "gnss"):
        s = est.stats[name]
        for f in ("accepted", "rejected_nan", "rejected_gate", "dropped_late", "NIS"):
            assert hasattr(s, f)
        assert s.accepted > 0 and s.rejected_nan == 0 and s.dropped_late == 0
    assert est.stats["imu"].accepted == len(run.t)
    # estimate(t) ahead of the filter predicts without changing the filter
    x_before = est.x.copy()
    ahead = est.estimate(est.t + 0.2)
    np.testing.assert_array_equal(est.x, x_before)
    assert ahead.x == pytest.approx(e.x + 0.2 * e.v * math.cos(e.psi), abs=0.05)
    assert np.trace(ahead.cov) > np.trace(e.cov)


def test_nan_and_inf_messages_are_rejected_and_counted():
    run = _run()
    counter = {"n": 0}
    injected = {"imu": 0, "steer": 0, "wheel": 0, "gnss": 0}

    def corrupt(t, kind, data):
        if kind == "command":
            return [(t, kind, data)]
        counter["n"] += 1
        if counter["n"] % 7:
            return [(t, kind, data)]
        injected[kind] += 1
        bad = math.nan if counter["n"] % 2 else math.inf
        if kind == "imu":
            g = data[0].copy()
            g[1] = bad
            return [(t, kind, (g, data[1]))]
        if kind == "gnss":
            return [(t, kind, (bad, data[1], data[2]))]
        return [(t, kind, bad)]

    est = _est(run)
    tr = run_filter(run, est, transform=corrupt)
    assert np.all(np.isfinite(tr.x)) and np.all(np.isfinite(tr.P))
    for kind, n in injected.items():
        assert n > 0
        assert est.stats[kind].rejected_nan == n
    est.on_imu(math.nan, [0, 0, 0], [0, 0, 9.8])        # NaN stamp
    assert est.stats["imu"].rejected_nan == injected["imu"] + 1
    e = _err(tr, run)
    assert np.degrees(np.sqrt(np.mean(e[100:, 4] ** 2))) < 0.5


def test_gnss_jump_of_20m_is_rejected_and_track_undisturbed():
    run = _run()
    clean = run_filter(run, _est(run))
    t_jump = 15.0

    def jump(t, kind, data):
        if kind == "gnss" and abs(t - t_jump) < 1e-6:
            return [(t, kind, (data[0] + 20.0, data[1], data[2]))]
        return [(t, kind, data)]

    est = _est(run)
    tr = run_filter(run, est, transform=jump)
    assert est.stats["gnss"].rejected_gate == 1
    assert est.stats["gnss"].nis_last < est.stats["gnss"].gate
    dev = np.hypot(tr.x[:, 0] - clean.x[:, 0], tr.x[:, 1] - clean.x[:, 1])
    assert dev.max() < 0.1


def test_replayed_outlier_is_not_forced_in_by_re_runs():
    """A 20 m GNSS jump, then late IMU samples stamped before it: each one re-runs the filter
    over the jump.  The jump is one rejection, however often it is replayed; with
    ``gate_max_consecutive`` 2 a streak counted per replay reached 3 at the third re-run and
    forced the jump in (CI, estimator_node: a 3.5 m position error)."""
    run = _run(duration=20.0)
    t_jump = next(t for t, kind, _d in run.events if kind == "gnss" and t > 10.0)
    imu_before = [ev for ev in run.events if ev[1] == "imu" and t_jump - 0.09 < ev[0] < t_jump]
    clean = _est(run, gate_max_consecutive=2)
    est = _est(run, gate_max_consecutive=2)
    for t, kind, data in run.events:
        deliver(clean, t, kind, data)
        if kind == "gnss" and t == t_jump:
            deliver(est, t, kind, (data[0] + 20.0, data[1], data[2]))
            continue
        deliver(est, t, kind, data)
        if t_jump < t < t_jump + 0.08 and kind == "imu" and imu_before:  # before the next fix
            late = imu_before.pop(0)
            deliver(est, late[0] - 1e-4, late[1], late[2])  # re-runs from before the jump
    assert est.n_reruns >= 5 and est.stats["imu"].delayed == est.n_reruns
    g = est.stats["gnss"]
    assert (g.rejected_gate, g.forced) == (1, 0)
    assert g.accepted == clean.stats["gnss"].accepted - 1
    assert math.hypot(est.x[0] - clean.x[0], est.x[1] - clean.x[1]) < 0.1


def test_gnss_outage_dead_reckons_with_growing_covariance():
    run = _run()
    t0, t1 = 10.0, 15.0

    def outage(t, kind, data):
        if kind == "gnss" and t0 < t < t1:
            return []
        return [(t, kind, data)]

    tr = run_filter(run, _est(run), transform=outage)
    e = _err(tr, run)
    i0 = int(np.searchsorted(tr.t, t0))
    i1 = int(np.searchsorted(tr.t, t1)) - 1
    pos = np.hypot(e[:, 0], e[:, 1])
    growth = pos[i0:i1 + 1].max() - pos[i0]
    assert growth < 1.0
    var = tr.P[i0:i1 + 1, 0, 0] + tr.P[i0:i1 + 1, 1, 1]
    assert np.all(np.diff(var) > 0)              # grows monotonically while dead-reckoning
    assert var[-1] > 4 * var[0]
    assert pos[i1 + 20] < 0.1                   # pulled back after the first fixes


def _feed(est, events):
    for ev in events:
        deliver(est, *ev)


def test_delayed_messages_within_window_equal_in_order_processing():
    """Every GNSS fix arrives 150 ms late (after 15 IMU samples): the re-run from the saved
    history gives the same estimate as in-order delivery."""
    run = _run(duration=10.0)
    ref_est = _est(run)
    _feed(ref_est, run.events)
    delay = 0.15
    held, events = [], []
    for t, kind, data in run.events:
        while held and held[0][0] + delay <= t:
            events.append(held.pop(0))
        (held if kind == "gnss" else events).append((t, kind, data))
    events.extend(held)
    est = _est(run)
    _feed(est, events)
    n_gnss = sum(1 for ev in run.events if ev[1] == "gnss")
    assert est.stats["gnss"].delayed == n_gnss
    assert est.stats["gnss"].dropped_late == 0
    assert est.stats["gnss"].accepted == ref_est.stats["gnss"].accepted == n_gnss
    assert est.t == ref_est.t
    np.testing.assert_allclose(est.x, ref_est.x, atol=1e-8)
    np.testing.assert_allclose(est.P, ref_est.P, atol=1e-12)
    # the history answers estimates in the past
    past = est.estimate(est.t - 0.1)
    assert past.t == pytest.approx(est.t - 0.1)
    assert past.x == pytest.approx(est.x[0] - 0.1 * est.x[3] * math.cos(est.x[2]), abs=0.02)


def test_too_old_messages_are_dropped_and_counted():
    run = _run(duration=5.0)
    est = _est(run, history_window_s=0.3)
    run_filter(run, est)
    t = est.t
    x = est.x.copy()
    assert not est.on_gnss_enu(t - 1.0, 100.0, 100.0)
    assert not est.on_imu(t - 0.5, [0, 0, 0], [0, 0, 9.8])
    assert not est.on_steer(t - 0.31, 0.3)
    assert est.stats["gnss"].dropped_late == 1
    assert est.stats["imu"].dropped_late == 1
    assert est.stats["steer"].dropped_late == 1
    np.testing.assert_array_equal(est.x, x)


def test_out_of_order_stamps_keep_the_filter_running():
    """Swap neighbouring IMU samples and deliver every 5th encoder sample 30 ms late."""
    run = _run()
    rng = np.random.default_rng(7)
    pending = []

    def shuffle(t, kind, data):
        out = []
        if pending and pending[0][0] + 0.03 <= t:
            out.append(pending.pop(0))
        if kind in ("steer", "wheel") and rng.random() < 0.2:
            pending.append((t, kind, data))
            return out
        out.append((t, kind, data))
        return out

    events = []
    for ev in run.events:
        events.extend(shuffle(*ev))
    # swap consecutive IMU messages
    imu_idx = [i for i, ev in enumerate(events) if ev[1] == "imu"]
    for a, b in zip(imu_idx[::2], imu_idx[1::2], strict=False):
        if rng.random() < 0.3:
            events[a], events[b] = events[b], events[a]
    est = _est(run)

    shuffled = Run(t=run.t, truth=run.truth, events=events)
    tr = run_filter(shuffled, est)
    assert est.n_reruns > 100
    assert est.stats["imu"].delayed > 100 and est.stats["steer"].delayed > 100
    assert np.all(np.isfinite(tr.x))
    e = _err(tr, run)
    assert np.degrees(np.sqrt(np.mean(e[100:, 4] ** 2))) < 0.5
    assert np.degrees(np.sqrt(np.mean(e[100:, 2] ** 2))) < 2.0


def test_covariance_stays_symmetric_positive_definite_over_a_long_hostile_run():
    """40 s with NaNs, a GNSS outage, jumps, late and reordered messages: after every sample
    P is symmetric and its smallest eigenvalue is positive."""
    run = _run(seed=11, duration=40.0)
    rng = np.random.default_rng(11)
    pending = []

    def hostile(t, kind, data):
        out = []
        if pending and pending[0][0] + 0.12 <= t:
            out.append(pending.pop(0))
        r = rng.random()
        if kind == "gnss" and 20.0 < t < 26.0:
            return out
        if kind == "gnss" and r < 0.05:
            return out + [(t, kind, (data[0] + rng.normal(0, 15), data[1], data[2]))]
        if kind != "command" and r < 0.02:
            bad = (np.full(3, np.nan), data[1]) if kind == "imu" else (
                (np.nan, data[1], data[2]) if kind == "gnss" else np.nan)
            return out + [(t, kind, bad)]
        if kind != "command" and r < 0.06:
            pending.append((t, kind, data))
            return out
        return out + [(t, kind, data)]

    est = _est(run)
    tr = run_filter(run, est, transform=hostile)
    P = tr.P
    assert np.all(np.isfinite(P))
    np.testing.assert_array_equal(P, np.transpose(P, (0, 2, 1)))
    assert np.linalg.eigvalsh(P).min() > 0.0
    e = _err(tr, run)
    assert np.degrees(np.sqrt(np.mean(e[100:, 4] ** 2))) < 0.5
    assert est.stats["gnss"].rejected_gate > 0


def test_geodetic_fix_equals_enu_fix():
    run_geo = _run(gnss_enu=False, duration=5.0)
    run_enu = _run(gnss_enu=True, duration=5.0)
    a = run_filter(run_geo, _est(run_geo))
    b = run_filter(run_enu, _est(run_enu))
    np.testing.assert_allclose(a.x, b.x, atol=1e-6)


def test_message_covariance_is_used():
    est = BikeEstimator(x0=np.zeros(8), P0=np.eye(10), t0=0.0)
    est.on_gnss_enu(0.0, 1.0, 0.0, cov=np.diag([0.01, 0.01, 1.0]))
    assert est.x[0] == pytest.approx(1.0 / 1.01 - 0.0, rel=1e-3)
    est2 = BikeEstimator(x0=np.zeros(8), P0=np.eye(10), t0=0.0)
    est2.on_gnss_enu(0.0, 1.0, 0.0, cov=None)               # config gnss_sigma_m = 0.5
    assert est2.x[0] == pytest.approx(1.0 / 1.25, rel=1e-3)
    est3 = BikeEstimator(x0=np.zeros(8), P0=np.eye(10), t0=0.0)
    est3.on_gnss_enu(0.0, 1.0, 0.0, cov=[np.nan] * 9)      # unusable covariance -> default
    assert est3.x[0] == pytest.approx(1.0 / 1.25, rel=1e-3)


def test_starts_without_initial_state_and_bootstraps_heading():
    run = simulate(None, 14.0, seed=5, duration=20.0, sensors="suite", gnss_enu=True)
    est = BikeEstimator(None, EstimatorConfig(), t0=0.0)
    assert not est.estimate().valid
    tr = run_filter(run, est)
    assert est.estimate().valid
    e = _err(tr, run)
    late = slice(int(np.searchsorted(run.t, 10.0)), None)
    assert np.degrees(np.abs(e[late, 2])).max() < 2.0
    assert np.hypot(e[late, 0], e[late, 1]).max() < 0.2
    assert np.degrees(np.sqrt(np.mean(e[late, 4] ** 2))) < 0.5


def test_without_commands_the_filter_still_tracks():
    run = _run()
    tr = run_filter(run, _est(run), use_commands=False)
    e = _err(tr, run)
    assert np.degrees(np.sqrt(np.mean(e[100:, 4] ** 2))) < 0.5
    assert np.degrees(np.sqrt(np.mean(e[100:, 2] ** 2))) < 2.0
