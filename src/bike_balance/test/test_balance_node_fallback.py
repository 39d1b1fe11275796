"""balance_node in its own process, driven by fallback_probe.py: with /bike/state gone and
/bike/imu still there it keeps commanding (enabled) in STATE_FALLBACK; with the IMU gone too
the commands are disabled (STATE_ERROR); the supervisor's lean limit (0.01 rad) clamps the
tracking command's 0.05 rad."""

import json
import sys
from pathlib import Path

import pytest

from bike_common.realtime import RT_PRIORITY_ENV
from bike_common.rosenv import executable

pytestmark = pytest.mark.ros
PROBE = Path(__file__).with_name("fallback_probe.py")
OK, NO_TRACKING, ERROR, FALLBACK = "0", "1", "2", "3"


def test_fallback_then_zero_and_the_supervisor_lean_limit(procs, ros_env):
    bal = procs.start("balance", [executable("bike_balance", "balance_node")],
                      env={**ros_env, RT_PRIORITY_ENV: "25"})
    probe = procs.start("probe", [sys.executable, str(PROBE)], env=ros_env)
    probe.popen.wait(timeout=60)
    lines = [ln for ln in probe.log_text().splitlines() if ln.startswith("{")]
    assert lines, probe.log_text()
    rec = json.loads(lines[-1])
    good, nostate, noimu = rec["good"], rec["nostate"], rec["noimu"]
    assert good["states"].get(OK, 0) > 50, good
    assert good["max_sp"] <= 0.01 + 1e-9, good        # 0.05 commanded, limit 0.01
    # state gone at the phase start: 50 ms (state_timeout_s) later the fallback takes over
    assert nostate["states"].get(FALLBACK, 0) > 30, nostate
    assert nostate["disabled"] == 0 and nostate["enabled"] > 30, nostate
    assert noimu["states"].get(ERROR, 0) > 10 and noimu["disabled"] > 10, noimu
    assert noimu["states"].get(FALLBACK, 0) <= 10, noimu   # at most imu_timeout_s of it
    assert bal.stop() == 0, bal.log_text()
    assert "FALLBACK, balancing on the lean from /bike/imu" in bal.log_text()
