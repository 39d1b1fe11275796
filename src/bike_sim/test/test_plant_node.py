"""plant_node in its own process: sensor topics at their rates, release, fall, bad commands."""

import json
import sys
from pathlib import Path

import pytest

from bike_common import topics
from bike_common.rosenv import executable

pytestmark = pytest.mark.ros
PROBE = Path(__file__).with_name("plant_probe.py")


def _run(procs, ros_env, mode, duration, *params):
    args = [executable("bike_sim", "plant_node"), "--ros-args", "-p", "min_hold_s:=0.5"]
    for p in params:
        args += ["-p", p]
    plant = procs.start("plant", args, env=ros_env)
    probe = procs.start("probe", [sys.executable, PROBE, str(duration), mode], env=ros_env)
    probe.popen.wait(timeout=duration + 30)
    out = json.loads(probe.log_text().strip().splitlines()[-1])
    assert plant.alive(), plant.log_text()
    assert plant.stop() == 0, plant.log_text()
    return out, plant.log_text()


def test_sensor_topics_at_their_rates(procs, ros_env):
    out, log = _run(procs, ros_env, "listen", 4.0)
    rates = out["rates"]
    for name, hz in ((topics.IMU, 100), (topics.JOINT_STATES, 100), (topics.GNSS, 10),
                     (topics.GROUND_TRUTH, 100), (topics.PLANT_STATUS, 10)):
        assert abs(rates[name] - hz) / hz < 0.1, (name, rates)
    assert out["status"]["fallen"] is False and out["status"]["fall_reason"] == ""
    # the exit summary reports the longest publish call per topic (a reliable writer can
    # block in publish: see bike_common.node.PUBLISH_DEPTH)
    line = next(ln for ln in log.splitlines() if ln.startswith("plant_node summary "))
    summary = json.loads(line.split(" ", 2)[2])
    assert {topics.IMU, topics.JOINT_STATES, topics.GNSS, topics.GROUND_TRUTH} <= set(
        summary["publish_max_ms"]), summary
    assert isinstance(summary["publish_over_5ms"], int)


def test_uncontrolled_bike_falls_and_the_plant_reports_it(procs, ros_env):
    out, log = _run(procs, ros_env, "zero", 20.0, "seed:=3")
    assert out["status"]["fallen"] is True
    assert "FALL at t =" in log
    assert '"fallen": true' in log  # shutdown summary


def test_nan_commands_are_counted_and_the_plant_keeps_running(procs, ros_env):
    out, log = _run(procs, ros_env, "nan", 3.0)
    assert out["status"]["rejected"] > 0
    assert out["status"]["received"] >= out["status"]["rejected"]
    assert out["counts"][topics.IMU] > 100
    assert "rejected" in log


def test_the_point_mass_reports_no_tyre_figures(procs, ros_env):
    """The point mass has no tyres: its status's friction use is NaN (the markers and the
    ride's metrics then say nothing about the tyres rather than 0)."""
    out, _ = _run(procs, ros_env, "listen", 2.0, "plant_model:=pointmass")
    assert out["status"]["friction_use_rear"] is None is out["status"]["friction_use_front"]
    assert out["status"]["fall_reason"] == ""


def test_refuses_out_of_range_parameter(procs, ros_env):
    p = procs.start("plant", [executable("bike_sim", "plant_node"), "--ros-args",
                              "-p", "imu_rate_hz:=5000.0"], env=ros_env)
    assert p.popen.wait(timeout=20) == 2
    assert "imu_rate_hz" in p.log_text()


def test_whipple_plant_model_publishes_and_falls_uncontrolled(procs, ros_env):
    """plant_model whipple: the same topics at their rates; with the steer held (zero steer
    rate) the multibody bicycle falls, and the plant says why (lean or slide-out)."""
    out, _ = _run(procs, ros_env, "listen", 3.0, "plant_model:=whipple")
    for name, hz in ((topics.IMU, 100), (topics.GROUND_TRUTH, 100), (topics.GNSS, 10)):
        assert abs(out["rates"][name] - hz) / hz < 0.1, (name, out["rates"])
    # held by the launcher the tyres carry the bike upright: no lateral demand to speak of
    assert 0.0 <= out["status"]["friction_use_rear"] < 0.2, out["status"]
    assert 0.0 <= out["status"]["friction_use_front"] < 0.2, out["status"]
    out, log = _run(procs, ros_env, "zero", 20.0, "plant_model:=whipple", "seed:=3")
    assert out["status"]["fallen"] is True, log
    assert "FALL at t =" in log and ("(lean)" in log or "(slide-out)" in log), log
    # the status names the same reason as the log, and the falling bike loaded its tyres
    assert f"({out['status']['fall_reason']})" in log, (out["status"], log)
    assert max(out["status"]["friction_use_rear"], out["status"]["friction_use_front"]) > 0.2


@pytest.mark.parametrize("param, word", [("plant_model:=rocket", "rocket"),
                                         ("whipple_params:=/nonexistent.yaml", "whipple")])
def test_refuses_unknown_plant_model_or_parameter_set(procs, ros_env, param, word):
    argv = [executable("bike_sim", "plant_node"), "--ros-args", "-p", param]
    if "whipple_params" in param:
        argv += ["-p", "plant_model:=whipple"]
    p = procs.start("plant", argv, env=ros_env)
    assert p.popen.wait(timeout=20) == 2
    assert word in p.log_text()


def test_with_wait_for_start_the_clock_starts_on_the_service_or_after_the_wait(procs, ros_env):
    """wait_for_start_s: nothing is published until ~/start (bike run calls it once the
    graph is matched); never called here, the plant starts after the wait and says so."""
    out, log = _run(procs, ros_env, "listen", 5.0, "wait_for_start_s:=2.5")
    # 5 s of listening, the first 2.5 s silent: at most ~250 IMU samples of the 500
    assert 50 < out["counts"][topics.IMU] < 300, out["counts"]
    assert "~/start not called within 2.5 s" in log, log
