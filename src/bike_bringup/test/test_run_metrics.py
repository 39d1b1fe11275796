"""run_metrics.metrics on hand-made runs (no graph, no rclpy)."""

from __future__ import annotations

import numpy as np
import pytest

from bike_bringup.recording import RunData
from bike_bringup.run_metrics import metrics
from bike_model.track import load_track


def _run(mpc_status):
    n = 50
    t = np.arange(n) * 0.01
    truth = np.zeros((n, 8))
    truth[:, 0] = 3.9 * t
    truth[:, 3] = 3.9
    m = len(mpc_status)
    e = np.zeros(0)
    return RunData(truth_t=t, truth=truth, truth_fallen=True, state_t=e,
                   state=np.zeros((0, 8)), mpc_t=np.arange(m) * 0.1,
                   mpc_status=np.asarray(mpc_status), mpc_progress=np.zeros(m),
                   steer_t=e, steer_rate=e, steer_latency=e, tracking_t=e, lean_setpoint=e,
                   speed_cmd=e, path_rows=np.zeros((0, 4)))


def test_a_fall_before_the_mpc_ever_commanded_is_a_clear_error_not_a_crash():
    """The Whipple graph ride that slid out in the soft start: every MPC cycle NO_STATE (5)
    or STANDBY (6); ``bike run`` printed an IndexError traceback there."""
    with pytest.raises(ValueError, match="never commanded"):
        metrics(_run([6, 5, 5, 5]), load_track("short"))
