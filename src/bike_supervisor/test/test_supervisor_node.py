"""The supervisor node in its own process, fed a healthy graph's inputs by a probe process.

Expected: status at 20 Hz (rate_hz), STARTUP -> TRACKING once the inputs are fresh and the
estimate converged (the probe's covariance is below converge_pos_std / converge_lean_std),
then STOPPING (state_lost) after the probe stops /bike/state, and a /diagnostics ERROR for it;
a bad parameter is refused with exit code 2.
"""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bike_common.rosenv import executable

pytestmark = pytest.mark.ros
PROBE = Path(__file__).with_name("supervisor_probe.py")


def test_status_rate_and_transitions(procs, ros_env):
    sup = procs.start("supervisor", [executable("bike_supervisor", "supervisor")], env=ros_env)
    probe = procs.start("probe", [sys.executable, str(PROBE), "2.0", "12.0"], env=ros_env)
    probe.popen.wait(timeout=60)
    out = json.loads(probe.log_text().strip().splitlines()[-1])
    names = [m[1] for m in out["modes"]]
    assert names[:3] == ["STARTUP", "TRACKING", "STOPPING"], out["modes"]
    assert "state_lost" in out["modes"][2][2]
    assert abs(out["rate_hz"] - 20.0) < 2.0, out["rate_hz"]
    assert out["last"]["lean_limit"] < 0.5   # ramping to 0 in STOPPING
    assert any(level == 2 and msg == "STOPPING" for level, msg in out["diag"]), out["diag"]
    assert sup.stop() == 0, sup.log_text()
    log = sup.log_text()
    assert "mode STOPPING (state_lost)" in log
    summary = json.loads(next(ln for ln in log.splitlines()
                              if ln.startswith("supervisor summary ")).split(" ", 2)[2])
    assert [m[1] for m in summary["modes"]][:3] == ["STARTUP", "TRACKING", "STOPPING"]


def test_refuses_a_bad_parameter(procs, ros_env):
    p = procs.start("supervisor", [executable("bike_supervisor", "supervisor"), "--ros-args",
                                   "-p", "decel_stopping:=0.0"], env=ros_env)
    assert p.popen.wait(timeout=30) == 2
    assert "decel_stopping" in p.log_text()


def test_with_require_arm_the_ride_starts_at_bike_arm(procs, ros_env):
    """Issue 25 item 2: STARTUP holds (waiting_for_arm) until the operator's arm; ``bike
    arm`` arms (exit 0), a second arm while riding is refused (exit 1); the statuses carry
    the session and the arm count the consumers latch on (bike_common.command_gate)."""
    sup = procs.start("supervisor", [executable("bike_supervisor", "supervisor"), "--ros-args",
                                     "-p", "require_arm:=true"], env=ros_env)
    probe = procs.start("probe", [sys.executable, str(PROBE), "100.0", "8.0"], env=ros_env)
    assert sup.wait_for_log("waiting for the operator's arm", timeout=30.0), sup.log_text()
    arm = [sys.executable, "-m", "bike_common.cli", "arm", "--timeout", "10"]
    first = subprocess.run(arm, capture_output=True, text=True, timeout=60, env=ros_env)
    assert first.returncode == 0 and "armed" in first.stdout, first.stdout + first.stderr
    assert sup.wait_for_log("mode TRACKING", timeout=10.0), sup.log_text()
    again = subprocess.run(arm, capture_output=True, text=True, timeout=60, env=ros_env)
    assert again.returncode == 1 and "already armed (TRACKING)" in again.stderr, again.stderr
    probe.popen.wait(timeout=60)
    out = json.loads(probe.log_text().strip().splitlines()[-1])
    assert [m[1] for m in out["modes"]][:2] == ["STARTUP", "TRACKING"], out["modes"]
    assert out["last"]["arm_seq"] == 1 and out["last"]["session"] != 0, out["last"]
    assert sup.stop() == 0, sup.log_text()
