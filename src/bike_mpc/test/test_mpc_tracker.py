"""MpcTracker: solver-failure fallback, rejected inputs, goal, speed changes, config files."""

from __future__ import annotations

import math

import numpy as np
import pytest

from bike_model.linear import TABLE2_GAINS
from bike_mpc.config import MpcConfig, MpcConfigError, config_from_dict, load_config
from bike_mpc.state import MpcState, pid_model_states
from bike_mpc.tracker import MpcTracker

V, TS = 14.0 / 3.6, 0.1


def _line(n=200, step=V * TS):
    s = np.arange(n) * step
    return np.column_stack([np.zeros(n), s, np.zeros(n)])


def _state(x=0.0, y=0.0, psi=0.0, **kw):
    base = dict(phi=0.0, phi_dot=0.0, delta=0.0, delta_dot=0.0)
    base.update(kw)
    return MpcState(x=x, y=y, psi=psi, **base)


def _finite(res):
    return math.isfinite(res.v_cmd) and math.isfinite(res.phi_ref)


def test_solved_step_on_a_line_goes_straight_at_nominal_speed():
    trk = MpcTracker()
    trk.set_path(_line())
    res = trk.step(_state(), 0.0)
    assert res.status == "solved" and res.ok
    assert res.v_cmd == pytest.approx(V, abs=0.02)
    assert abs(res.phi_ref) < 1e-3
    assert res.predicted_xy.shape == (11, 2) and res.reference_xy.shape == (10, 2)
    assert res.cross_track_m == pytest.approx(0.0, abs=1e-9)


def test_offset_bike_leans_towards_the_path():
    trk = MpcTracker()
    trk.set_path(_line())
    res = trk.step(_state(y=-1.0), 0.0)  # path 1 m to the left
    assert res.cross_track_m == pytest.approx(1.0)
    # in bike_model's convention phi > 0 leans left; the PID first steers away (counter-
    # steering), so the plan is a left lean
    assert res.phi_ref > 0.01


def test_solver_failure_uses_shifted_plan_then_safe_stop():
    trk = MpcTracker()
    trk.set_path(_line())
    t = 0.0
    for _ in range(3):
        res = trk.step(_state(x=t * V, y=-0.5), t)
        t += TS
    assert res.ok
    plan = res.u_plan.copy()
    trk.qp.set_max_iter(1)  # force "maximum iterations reached"
    outs = []
    for _ in range(4):
        outs.append(trk.step(_state(x=t * V, y=-0.5), t))
        t += TS
    assert [o.status for o in outs] == ["fallback", "fallback", "safe_stop", "safe_stop"]
    assert all("maximum iterations" in o.solver_status for o in outs)
    assert [o.fallback_count for o in outs] == [1, 2, 3, 4]
    np.testing.assert_allclose([outs[0].v_cmd, outs[0].phi_ref], plan[1])
    np.testing.assert_allclose([outs[1].v_cmd, outs[1].phi_ref], plan[2])
    # safe command: lean 0 at once (a move within |dphi*| <= pi/3), the speed ramps down to
    # 0.5 v at the move bound
    assert outs[2].phi_ref == 0.0
    assert outs[2].v_cmd == pytest.approx(max(0.5 * V, outs[1].v_cmd - 0.2))
    assert outs[3].v_cmd == pytest.approx(max(0.5 * V, outs[2].v_cmd - 0.2))
    assert all(_finite(o) for o in outs)
    trk.qp.set_max_iter(4000)
    v_last = outs[-1].v_cmd
    res = trk.step(_state(x=t * V, y=-0.5), t)
    assert res.ok and res.fallback_count == 0
    # recovering from the safe command respects the input-move bound
    assert abs(res.v_cmd - v_last) <= 0.2 + 1e-12


def test_diagnostics_are_those_of_their_own_step_when_read_later():
    """Cross-track, heading, progress and the prediction are computed on first access (after
    the command is out); read late they still describe the step that made them."""
    trk = MpcTracker()
    trk.set_path(_line())
    first = trk.step(_state(y=-1.0, psi=0.1), 0.0)
    second = trk.step(_state(x=V * TS, y=-0.2, psi=-0.05), TS)
    assert second.cross_track_m == pytest.approx(0.2)
    assert second.heading_err_rad == pytest.approx(0.05)
    assert first.cross_track_m == pytest.approx(1.0)
    assert first.heading_err_rad == pytest.approx(-0.1)
    assert first.progress_m == pytest.approx(0.0)
    # the prediction starts at the pose of its step, in the map frame
    np.testing.assert_allclose(first.predicted_xy[0], [0.0, -1.0], atol=1e-9)
    np.testing.assert_allclose(second.predicted_xy[0], [V * TS, -0.2], atol=1e-9)
    # a failed step publishes the last prediction shifted by one sample
    last = trk.step(_state(x=2 * V * TS, y=-0.1), 2 * TS)
    trk.qp.set_max_iter(1)
    failed = trk.step(_state(x=3 * V * TS, y=1.0, psi=0.2), 3 * TS)
    assert failed.status == "fallback"
    np.testing.assert_allclose(failed.predicted_xy, last.predicted_xy[1:])
    # a value set explicitly wins over the deferred one
    second.cross_track_m = 5.0
    assert second.cross_track_m == 5.0


def test_infeasible_setting_falls_back_without_nan():
    """Hard output bounds on the outputs as printed (x <= 0.1 m): every solve is infeasible."""
    cfg = MpcConfig(soft_outputs=False, output_bounds_on="output")
    trk = MpcTracker(config=cfg)
    trk.set_path(_line())
    outs = [trk.step(_state(x=k * TS * V), k * TS) for k in range(4)]
    assert all("infeasible" in o.solver_status for o in outs)
    # no previous plan: hold the last command, then the safe command
    assert [o.status for o in outs] == ["fallback", "fallback", "safe_stop", "safe_stop"]
    assert outs[0].v_cmd == pytest.approx(V) and outs[2].v_cmd == pytest.approx(V - 0.2)
    assert all(_finite(o) for o in outs)


@pytest.mark.parametrize("field", ["x", "psi", "phi", "delta_dot", "e1"])
def test_nan_state_is_rejected_and_no_nan_comes_out(field):
    trk = MpcTracker()
    trk.set_path(_line())
    good = trk.step(_state(e1=0.0, e2=0.0), 0.0)
    assert good.ok
    kw = dict(x=0.4, y=0.0, psi=0.0, phi=0.0, phi_dot=0.0, delta=0.0, delta_dot=0.0,
              e1=0.0, e2=0.0)
    kw[field] = math.nan
    res = trk.step(MpcState(**kw), 0.1)
    assert res.status == "no_state" and res.rejected_states == 1 and _finite(res)
    np.testing.assert_allclose([res.v_cmd, res.phi_ref], good.u_plan[1])  # shifted plan
    res = trk.step(_state(x=0.8), math.inf)
    assert res.status == "no_state" and res.rejected_states == 2 and _finite(res)
    res = trk.step({"x": 0.8}, 0.2)  # missing fields
    assert res.status == "no_state" and _finite(res)


def test_no_path():
    res = MpcTracker().step(_state(), 0.0)
    assert res.status == "no_path" and res.v_cmd == 0.0 and res.phi_ref == 0.0


def test_goal_reached_commands_a_stop_and_latches():
    trk = MpcTracker()
    pts = _line(40)
    trk.set_path(pts)
    assert trk.step(_state(), 0.0).ok
    res = trk.step(_state(x=pts[-1, 1] - 0.5), 100.0)
    assert res.status == "goal" and res.goal_reached and res.v_cmd == 0.0
    res = trk.step(_state(x=pts[-1, 1] + 3.0), 100.1)
    assert res.goal_reached and res.v_cmd == 0.0 and res.phi_ref == 0.0
    trk.reset()
    assert trk.step(_state(), 0.0).ok


def test_random_states_never_give_nan():
    rng = np.random.default_rng(5)
    trk = MpcTracker()
    trk.set_path(_line(400))
    u_last = (V, 0.0)
    for k in range(40):
        st = MpcState(x=k * TS * V + rng.normal(0, 2), y=rng.normal(0, 2),
                      psi=rng.normal(0, 0.5), phi=rng.normal(0, 0.2),
                      phi_dot=rng.normal(0, 1), delta=rng.normal(0, 0.3),
                      delta_dot=rng.normal(0, 3))
        res = trk.step(st, k * TS)
        assert _finite(res)
        # the applied input is projected onto the hard bounds exactly
        assert 0.5 * V <= res.v_cmd <= 1.5 * V
        assert abs(res.phi_ref) <= math.pi / 6
        assert abs(res.v_cmd - u_last[0]) <= 0.2 + 1e-12
        assert abs(res.phi_ref - u_last[1]) <= math.pi / 3 + 1e-12
        u_last = (res.v_cmd, res.phi_ref)


def test_speed_change_rebuilds_model_once_per_speed():
    from bike_model.track import load_track

    trk = MpcTracker()
    trk.set_path(load_track("short"))
    for k in range(3):
        trk.step(_state(x=k * TS * V), k * TS)
    assert len(trk.models) == 1
    qp14 = trk.qp
    trk.set_nominal_speed(20 / 3.6)
    assert len(trk.models) == 2 and trk.qp is not qp14
    assert trk.reference.spacing == pytest.approx(20 / 3.6 * TS)
    res = trk.step(_state(x=3 * TS * V), 3 * TS)
    assert res.ok and res.v_cmd <= V + 0.2 + 1e-4  # moves limited from the last command
    trk.set_nominal_speed(V)
    assert len(trk.models) == 2 and trk.qp is qp14


def test_pid_state_mapping_reproduces_the_pid_terms():
    g = TABLE2_GAINS
    rng = np.random.default_rng(2)
    for _ in range(10):
        e, i_term, d_term = rng.normal(0, [0.1, 2.0, 5.0])
        e1, e2 = pid_model_states(e, i_term, d_term, g)
        # Eq. 17: output C_R x_R + D_R e = Kp e + I + D
        out = (g.Ki - g.Kd * g.N ** 2) * e1 + g.Ki * g.N * e2 + (g.Kp + g.Kd * g.N) * e
        assert out == pytest.approx(g.Kp * e + i_term + d_term, rel=1e-9, abs=1e-9)
        assert g.Kd * g.N * (e - g.N * e1) == pytest.approx(d_term, rel=1e-9, abs=1e-12)


# ------------------------------------------------------------------------- config
def test_config_yaml_round_trip_and_expressions(tmp_path):
    p = tmp_path / "mpc.yaml"
    p.write_text("mpc:\n  Hp: 20\n  phi_ref_max: pi/8\n  y_max: [pi, 0.1, 50, pi/6, pi/3]\n"
                 "  slack_l1: 500\n")
    cfg = load_config(p)
    assert cfg.Hp == 20 and cfg.phi_ref_max == pytest.approx(math.pi / 8)
    assert cfg.slack_l1 == (500.0,) * 5 and cfg.y_max[3] == pytest.approx(math.pi / 6)
    assert config_from_dict(cfg.to_dict()) == cfg


def test_shipped_config_is_the_default():
    from pathlib import Path

    path = Path(__file__).resolve().parents[1] / "config" / "mpc.yaml"
    assert load_config(path) == MpcConfig()


@pytest.mark.parametrize("bad,key", [
    ({"Hp": 0}, "Hp"), ({"Hu": 11}, "Hu"), ({"Q": [1, 2]}, "Q"), ({"Q": [1, -1, 0, 0, 0]}, "Q"),
    ({"foo": 1}, "foo"), ({"du_max": [-0.1, 1]}, "du_max"), ({"Ts": "fast"}, "Ts"),
    ({"reference_mode": "magic"}, "reference_mode"), ({"soft_outputs": "yes"}, "soft_outputs"),
    ({"v_min_factor": 2.0}, "v_min_factor"), ({"y_min": [0, 0, 0, 1, 0]}, "y_min"),
    ({"speed_schedule": -0.1}, "speed_schedule"), ({"speed_schedule": "nan"}, "speed_schedule"),
])
def test_config_errors_name_the_key(bad, key):
    with pytest.raises(MpcConfigError, match=rf"^{key}\b"):
        config_from_dict(bad)


def test_config_file_errors(tmp_path):
    with pytest.raises(MpcConfigError, match="cannot read"):
        load_config(tmp_path / "missing.yaml")
    p = tmp_path / "bad.yaml"
    p.write_text("mpc: [1, 2\n")
    with pytest.raises(MpcConfigError, match="invalid YAML"):
        load_config(p)


# ------------------------------------------------------------------ roll_model: whipple
def test_whipple_roll_model_is_the_benchmark_roll_row_through_the_motor():
    """``roll_with_motor_ss`` of the Whipple set against Eq. 10's roll row written out with the
    motor (Eq. 11): the lean acceleration of a state and input, and the steer's reaction
    ``-M12 B / M11`` on the roll for a steer-rate command (absent on the point mass)."""
    from bike_model.linear import roll_with_motor_ss as pointmass_rwm
    from bike_model.params import BikeParams
    from bike_model.whipple_linear import roll_with_motor_ss, set_matrices

    mats = set_matrices("paper")
    v = 16 / 3.6
    A, B, C, _ = roll_with_motor_ss(mats, v)
    x = np.array([0.3, -0.2, 0.05, 0.02])     # [delta_dot, phi_dot, phi, delta]
    u = 0.7
    dd = -100 * x[0] + 100 * u                 # Eq. 11
    K = mats.g * mats.K0 + v * v * mats.K2
    phidd = -(mats.M[0, 1] * dd + v * mats.C1[0, 0] * x[1] + v * mats.C1[0, 1] * x[0]
              + K[0, 0] * x[2] + K[0, 1] * x[3]) / mats.M[0, 0]
    np.testing.assert_allclose(A @ x + B[:, 0] * u, [dd, phidd, x[1], x[0]], rtol=1e-12)
    assert C[0, 2] == 1.0
    assert B[1, 0] == pytest.approx(-mats.M[0, 1] * 100 / mats.M[0, 0]) and B[1, 0] < 0
    assert pointmass_rwm(BikeParams(), v).B[1, 0] == 0.0


def test_whipple_roll_model_in_the_tracker():
    cfg = config_from_dict({"pid_model": "measured_derivative", "roll_model": "whipple"})
    trk = MpcTracker(config=cfg)
    trk.set_path(_line())
    res = trk.step(_state(y=-1.0), 0.0)  # path 1 m to the left: a left lean, as the point mass
    assert res.status == "solved" and res.phi_ref > 0.01
    A, _, _ = trk.models.get(14 / 3.6)
    A0, _, _ = MpcTracker(config=config_from_dict({"pid_model": "measured_derivative"})
                          ).models.get(14 / 3.6)
    assert not np.allclose(A, A0)
    with pytest.raises(MpcConfigError, match="roll_model"):
        config_from_dict({"roll_model": "whipple"})         # needs measured_derivative
    with pytest.raises(MpcConfigError, match="roll_model"):
        config_from_dict({"pid_model": "measured_derivative", "roll_model": "rocket"})
    with pytest.raises(MpcConfigError, match="roll_whipple_params"):
        config_from_dict({"roll_whipple_params": 3})


def test_lean_limit_bounds_the_plan_and_lifts_again():
    """The supervisor's lean limit is a bound of the QP (MpcTracker.set_lean_limit): every
    planned lean setpoint obeys it, and inf gives the configured pi/6 back."""
    from bike_model.track import load_track

    trk = MpcTracker()
    traj = load_track("short")
    trk.set_path(traj)
    x, y, psi = float(traj.xy[0, 0]), float(traj.xy[0, 1]), float(traj.psi[0])
    # 1 m to the side of the path: the unconstrained plan leans hard to come back
    st = {"x": x - math.sin(psi), "y": y + math.cos(psi), "psi": psi, "phi": 0.0, "phi_dot": 0.0,
          "delta": 0.0, "delta_dot": 0.0, "v": trk.nominal_speed}
    free = MpcTracker()
    free.set_path(traj)
    r_free = free.step(st, 0.0)
    assert abs(r_free.phi_ref) > math.radians(2.0)   # the case is one where the bound binds
    lim = math.radians(2.0)
    trk.set_lean_limit(lim)
    res = trk.step(st, 0.0)
    assert res.status == "solved"
    assert np.all(np.abs(res.u_plan[:, 1]) <= lim + 1e-9)
    trk.set_lean_limit(math.inf)
    assert trk.qp._ub[3] == pytest.approx(math.pi / 6)
    with pytest.raises(ValueError):
        trk.set_lean_limit(math.nan)


def test_speed_schedule_uses_the_model_of_the_reference_speed():
    """``speed_schedule``: the QP of a sample is the one built at the reference's own speed
    (mean point spacing over Ts, on the grid, within [v_min_factor, 1] v_nom), with that
    speed as ``u_r``; without it the nominal model stays."""
    v_slow = 0.8 * V                                    # 3.11 m/s -> grid 0.25: 3.0
    cfg = MpcConfig(speed_schedule=0.25)
    trk = MpcTracker(config=cfg)
    trk.set_path(_line(step=v_slow * TS))
    res = trk.step(_state(), 0.0)
    assert res.ok
    assert trk.scheduled_speed(trk.reference.points[:10]) == pytest.approx(3.0)
    A, B, C = trk.models.get(3.0)
    assert trk.qp.A is A and trk.qp.config.u_ref[0] == pytest.approx(3.0)
    assert trk.nominal_speed == pytest.approx(V)         # the run's speed is unchanged
    # a slower reference is held at v_min_factor v_nom; a faster one at v_nom
    assert trk.scheduled_speed(_line(step=0.2 * V * TS)) == pytest.approx(0.5 * V)
    assert trk.scheduled_speed(_line(step=1.3 * V * TS)) == pytest.approx(V)
    # over the nominal spacing the nominal QP is used again, and built only once
    trk.set_path(_line(step=V * TS))
    trk.step(_state(), 0.0)
    assert trk.qp.A is trk.models.get(V)[0] and trk.scheduled_speeds == {3.0, V}
    plain = MpcTracker()
    plain.set_path(_line(step=v_slow * TS))
    plain.step(_state(), 0.0)
    assert plain.qp.A is plain.models.get(V)[0] and not plain.scheduled_speeds
