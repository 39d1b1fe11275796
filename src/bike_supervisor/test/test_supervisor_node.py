"""The supervisor node in its own process, fed a healthy graph's inputs by a probe process.

Expected: status at 20 Hz (rate_hz), STARTUP -> TRACKING once the inputs are fresh and the
estimate converged (the probe's covariance is below converge_pos_std / converge_lean_std),
then STOPPING (state_lost) after the probe stops /bike/state, and a /diagnostics ERROR for it;
a bad parameter is refused with exit code 2.
"""

import json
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
