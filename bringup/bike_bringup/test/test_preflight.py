"""``bike preflight`` (bike_bringup.preflight, preflight_node): the checks on their own
(expected values: the bounds in preflight's docstring), and, marker ``ros``, against the sim
plant on its stand, healthy and with each check made to fail once (plant_node's fault
parameters, a second steer publisher, a ride the disk cannot hold)."""

from __future__ import annotations

import json
import math
import subprocess
import sys

import numpy as np
import pytest

from bike_bringup import preflight as pf
from bike_common.rosenv import executable
from bike_common.waiting import wait_until


def test_each_check_on_its_own():
    assert pf.check_rate("imu", np.arange(0, 5, 0.01), 5.0).result == pf.PASS
    assert pf.check_rate("imu", np.arange(0, 5, 0.015), 5.0).result == pf.WARN
    assert pf.check_rate("gnss", [], 5.0).result == pf.FAIL
    assert pf.check_gravity([(0.0, 0.0, 9.81)] * 10).result == pf.PASS
    assert pf.check_gravity([(0.0, 0.0, 9.0)] * 10).result == pf.FAIL
    assert pf.check_gyro_bias([(0.0, 0.02, 0.0)] * 10).result == pf.WARN
    assert pf.check_gyro_bias([(0.1, 0.0, 0.0)] * 10).result == pf.FAIL
    assert pf.check_encoders([0.0, math.nan], [0.0, 0.0]).result == pf.FAIL
    assert pf.check_encoders([0.0, 0.0], [0.0, 3.0]).result == pf.PASS
    assert pf.check_gnss([0, -1], [0.02, 0.02]).result == pf.FAIL
    assert pf.check_gnss([0, 0], [0.02, 3.0]).result == pf.FAIL
    assert pf.check_gnss([0, 0], [math.nan, math.nan]).result == pf.WARN
    assert pf.check_can({"bus_off_events": "1"}).result == pf.FAIL
    assert pf.check_can({"rx_error_frames": "3"}).result == pf.WARN
    assert pf.check_can({"bus_off_events": "0", "rx_error_frames": "0"}).result == pf.PASS
    assert pf.check_can(None).result == pf.FAIL
    assert pf.check_steer([], [], [], [], others=["balance_node"]).result == pf.FAIL
    assert pf.worst([pf.Check("a", pf.PASS, ""), pf.Check("b", pf.WARN, "")]) == pf.WARN
    # the e-stop round trip: 150 ms PASS, 500 ms WARN (three / ten 20 Hz status periods)
    ok = {"status_seen": True, "estop_ms": 60.0, "released": True, "why": ""}
    assert pf.check_estop(ok).result == pf.PASS
    assert pf.check_estop({**ok, "estop_ms": 300.0}).result == pf.WARN
    assert pf.check_estop({**ok, "estop_ms": 900.0}).result == pf.FAIL
    assert pf.check_estop({**ok, "estop_ms": None}).result == pf.FAIL
    assert pf.check_estop({**ok, "released": None}).result == pf.WARN      # stays latched
    assert pf.check_estop({**ok, "status_seen": False}).result == pf.FAIL  # no supervisor
    assert pf.check_estop(None).result == pf.WARN                          # not run


def _preflight(env, *args):
    return subprocess.run([sys.executable, "-m", "bike_common.cli", "preflight", "--json",
                           "--seconds", "2", *args], capture_output=True, text=True,
                          timeout=120, env=env)


def _stand(procs, env, name, *params):
    p = procs.start(name, [str(executable("bike_sim", "plant_node")), "--ros-args",
                           "-p", "stand:=true", "-p", "disturbance:=false",
                           "-p", "speed_kmh:=0.0", *params], env=env)
    wait_until(lambda: "on the stand" in p.log_text() or not p.alive(), 60.0,
               what="the plant on its stand")
    assert p.alive(), p.log_text()
    return p


def _results(out) -> dict:
    return {c["name"]: c["result"] for c in json.loads(out.stdout)["checks"]}


@pytest.mark.ros
def test_preflight_against_the_sim_on_its_stand(ros_env, procs, tmp_path):
    plant = _stand(procs, ros_env, "plant")
    out = _preflight(ros_env, "--steer-test", "--out", str(tmp_path))
    assert out.returncode == 0, out.stdout + out.stderr
    res = _results(out)
    assert res.pop("encoders") == pf.WARN            # the wheel did not turn on the stand
    assert res.pop("e-stop") == pf.WARN              # not run (--estop-test: its own test)
    assert set(res.values()) == {pf.PASS}, res
    # a ride this disk cannot hold: FAIL, exit 1
    out = _preflight(ros_env, "--out", str(tmp_path), "--ride-s", "1e12")
    assert out.returncode == 1 and _results(out)["disk"] == pf.FAIL
    assert procs.stop_all() == {"plant": 0}, plant.log_text()[-2000:]


@pytest.mark.ros
def test_each_sensor_fault_fails_its_check(ros_env, procs):
    # gyro bias 0.1 rad/s, GNSS lost, the steer encoder reading NaN: from the start
    _stand(procs, ros_env, "plant_faults", "-p", "fault_gyro_bias_rad_s:=0.1",
           "-p", "fault_gnss_loss_at_s:=0.0", "-p", "fault_steer_loss_at_s:=0.0")
    out = _preflight(ros_env)
    assert out.returncode == 1, out.stdout + out.stderr
    res = _results(out)
    assert res["gyro bias"] == res["gnss rate"] == res["gnss fix"] == res["encoders"] == \
        pf.FAIL, res
    assert res["imu rate"] == res["gravity"] == pf.PASS, res
    procs.stop_all()


@pytest.mark.ros
def test_a_silent_imu_and_a_second_steer_publisher_fail(ros_env, procs):
    _stand(procs, ros_env, "plant_no_imu", "-p", "fault_imu_dropout_at_s:=0.0")
    procs.start("other_steer", [sys.executable, "-m", "bike_bringup.steer_excite_node"],
                env=ros_env)
    out = _preflight(ros_env, "--steer-test")
    assert out.returncode == 1, out.stdout + out.stderr
    res = _results(out)
    assert res["imu rate"] == res["gravity"] == res["gyro bias"] == pf.FAIL, res
    steer = next(c for c in json.loads(out.stdout)["checks"] if c["name"] == "steer response")
    assert steer["result"] == pf.FAIL and "steer_excite" in steer["why"], steer
    procs.stop_all()


@pytest.mark.ros
def test_the_estop_round_trip_on_the_stand(ros_env, procs):
    """``--estop-test`` with the supervisor (operator release on): ESTOP seen within 150 ms,
    released to STOPPED; without a supervisor the check FAILs (exit 1)."""
    _stand(procs, ros_env, "plant")
    out = _preflight(ros_env, "--estop-test")
    estop = next(c for c in json.loads(out.stdout)["checks"] if c["name"] == "e-stop")
    assert estop["result"] == pf.FAIL and "supervisor" in estop["why"], estop
    assert out.returncode == 1
    sup = procs.start("supervisor", [str(executable("bike_supervisor", "supervisor")),
                                     "--ros-args", "-p", "operator_release:=true"], env=ros_env)
    wait_until(lambda: "supervisor" in sup.log_text() or not sup.alive(), 60.0,
               what="the supervisor up")
    out = _preflight(ros_env, "--estop-test")
    estop = next(c for c in json.loads(out.stdout)["checks"] if c["name"] == "e-stop")
    assert estop["result"] == pf.PASS and "released to STOPPED" in estop["why"], estop
    assert "e-stop requested" in sup.log_text() and "e-stop released" in sup.log_text()
    procs.stop_all()
