"""estimator_node in its own process, fed by the real plant_node (bike_sim)."""

import json
import sys
from pathlib import Path

import pytest

from bike_common.rosenv import executable

pytestmark = pytest.mark.ros
PROBE = Path(__file__).with_name("estimator_probe.py")


def _summary(log: str) -> dict:
    for line in reversed(log.splitlines()):
        if line.startswith("estimator_node summary "):
            return json.loads(line.split(" ", 2)[2])
    raise AssertionError("no summary in the estimator log:\n" + log[-3000:])


def _run(procs, ros_env, mode, duration, est_params=(), path=True):
    est_args = [executable("bike_estimation", "estimator_node"), "--ros-args"]
    for p in est_params:
        est_args += ["-p", p]
    est = procs.start("estimator", est_args, env=ros_env)
    if path:
        procs.start("path", [executable("bike_sim", "path_publisher")], env=ros_env)
    probe = procs.start("probe", [sys.executable, PROBE, str(duration), mode], env=ros_env)
    if path:   # the latched path must reach the estimator before the first fix (else the
        # heading comes from the GNSS motion: discovery took > 1.5 s once in CI)
        assert est.wait_for_log("reference path:", timeout=30.0), est.log_text()
    plant = procs.start("plant", [executable("bike_sim", "plant_node")], env=ros_env)
    probe.popen.wait(timeout=duration + 30)
    lines = probe.log_text().strip().splitlines()
    assert lines, "probe printed nothing"
    out = json.loads(lines[-1])
    assert est.alive(), est.log_text()
    assert est.stop() == 0, est.log_text()   # SIGINT: clean exit
    plant.stop()
    return out, est.log_text()


def _check_tracking(out):
    assert out["valid"] > 300, out
    assert abs(out["rate_hz"] - 100.0) <= 10.0, out
    assert out["stamps_increasing"], out
    assert out["matched"] > 200, out
    assert out["max_pos_m"] < 0.5, out
    assert out["max_psi_deg"] < 3.0, out
    assert out["max_phi_deg"] < 1.0, out


def test_state_at_100hz_tracks_ground_truth(procs, ros_env):
    out, log = _run(procs, ros_env, "track", 7.0)
    _check_tracking(out)
    d = out["diag"]
    assert d["initialised"] == "True" and d["heading_source"] == "reference_path", d
    for name in ("imu", "gnss"):
        assert float(d[f"{name}.rate_hz"]) > 0
    assert abs(float(d["imu.rate_hz"]) - 100.0) < 15.0, d
    assert abs(float(d["gnss.rate_hz"]) - 10.0) < 3.0, d
    assert "initialised at" in log


def test_survives_malformed_and_out_of_order_messages(procs, ros_env):
    # no reference path: the heading comes from the GNSS motion
    out, log = _run(procs, ros_env, "inject", 8.0, path=False)
    _check_tracking(out)
    inj, d = out["injected"], out["diag"]
    assert len(inj) == 12 and min(inj.values()) >= 2, inj
    assert d["heading_source"] == "gnss_motion", d
    # the 1 Hz diagnostics report every kind of rejection ...
    for key in ("imu.rejected_nan", "imu.rejected_stamp", "imu.dropped_late", "imu.delayed",
                "wheel.malformed", "joints.malformed", "joints.rejected_stamp",
                "steer.rejected_nan", "wheel.rejected_nan", "steer.rejected_gate",
                "gnss.rejected_nan", "gnss.rejected_gate", "gnss.malformed"):
        assert int(d[key]) >= 1, (key, d)
    for key in ("imu.nis_mean", "gnss.nis_mean", "imu.rate_hz", "state.rate_hz"):
        assert float(d[key]) > 0, (key, d)
    # ... and the final counts match what was injected
    s = _summary(log)
    st, nd = s["stats"], s["node"]
    assert st["imu"]["rejected_nan"] == inj["imu_nan"] + inj["imu_inf"], s
    assert nd["imu"]["rejected_stamp"] == inj["imu_future"], s
    assert st["imu"]["dropped_late"] == inj["imu_late"], s
    assert nd["joints"]["rejected_stamp"] == inj["joints_zero_stamp"], s
    assert nd["joints"]["malformed"] == inj["joints_missing_names"], s
    assert st["gnss"]["rejected_nan"] == inj["gnss_nan"], s
    assert st["gnss"]["rejected_gate"] == inj["gnss_jump"], s
    assert nd["gnss"]["malformed"] == inj["gnss_no_fix"], s
    assert st["imu"]["accepted"] > 500, s


def test_initial_heading_parameter_and_refused_parameter(procs, ros_env):
    bad = procs.start("bad", [executable("bike_estimation", "estimator_node"), "--ros-args",
                              "-p", "wheel_radius:=-1.0"], env=ros_env)
    assert bad.popen.wait(timeout=20) == 2
    assert "wheel_radius" in bad.log_text()
    out, log = _run(procs, ros_env, "track", 5.0, est_params=["initial_heading:=0.0"],
                    path=False)
    assert out["diag"]["heading_source"] == "parameter", out
    assert out["max_psi_deg"] < 3.0 and out["max_pos_m"] < 0.5, out


LOCKSTEP_PROBE = Path(__file__).with_name("estimator_lockstep_probe.py")


def test_lockstep_a_lost_answer_is_asked_again_by_the_resent_tick(procs, ros_env):
    """Lockstep: the answer to the estimator's last state lost (a reader that matched late),
    the plant's resent tick has that state published again (so the MPC and balance answer it
    again) instead of the graph waiting for good; the answer then lets the next tick through.
    In one CI run a lockstep ride waited its 10 s timeout before the fault; the state of the
    tick waited behind a lost answer was not published again."""
    procs.start("estimator", [executable("bike_estimation", "estimator_node"), "--ros-args",
                              "-p", "lockstep:=true", "-p", "use_reference_path:=false"],
                env=ros_env)
    probe = procs.start("probe", [sys.executable, LOCKSTEP_PROBE, "30"], env=ros_env)
    probe.popen.wait(timeout=60)
    out = json.loads(probe.log_text().strip().splitlines()[-1])
    assert "error" not in out, (out, procs.procs[0].log_text()[-3000:])
    t0, t1 = out["base_ns"], out["base_ns"] + out["tick_ns"]
    assert set(out["after_tick0"]) == {t0}, out
    # tick 1 waited behind the answer to tick 0: the resend brought tick 0's state again
    assert t1 not in out["after_resend"] and out["after_resend"].count(t0) >= 2, out
    assert out["after_answer"][-1] == t1, out
