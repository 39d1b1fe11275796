"""mpc_node in its own process, fed by mpc_feeder.py (path + 100 Hz BikeState along it)."""

import json
import sys
from pathlib import Path

import pytest

from bike_common.rosenv import executable

pytestmark = pytest.mark.ros
FEEDER = Path(__file__).with_name("mpc_feeder.py")
SOLVED, GOAL, NO_PATH = 0, 3, 4
MODE_TRACKING, MODE_STOP = 0, 2


def _run(procs, ros_env, mode, duration, *params):
    args = [str(executable("bike_mpc", "mpc_node")), "--ros-args", "-p", "speed_kmh:=14"]
    for p in params:
        args += ["-p", p]
    node = procs.start("mpc_node", args, env=ros_env)
    feeder = procs.start("feeder", [sys.executable, str(FEEDER), str(duration), mode],
                         env=ros_env)
    assert feeder.popen.wait(timeout=duration + 30) == 0, feeder.log_text()
    out = json.loads(feeder.log_text().strip().splitlines()[-1])
    assert node.alive(), node.log_text()
    assert node.stop() == 0, node.log_text()
    return out, node.log_text()


def _rate(times, window=3.0):
    """Messages per second over ``window`` s from the first one."""
    t0 = times[0]
    return sum(1 for t in times if t0 <= t < t0 + window) / window


def test_command_every_cycle_time_origin_and_goal(procs, ros_env):
    out, log = _run(procs, ros_env, "follow", 5.0)
    cmds, stats = out["cmds"], out["stats"]
    assert abs(_rate([c[0] for c in cmds]) - 10.0) <= 1.0, len(cmds)
    assert abs(_rate([s[0] for s in stats]) - 10.0) <= 1.0, len(stats)
    # the bike starts 2 m along the path: the time index starts at the nearest point
    first = next(s for s in stats if s[1] == SOLVED)
    assert 2.0 <= first[2] <= 3.5, first
    assert "time origin: reference index" in log
    # goal reached on the 16 m path: STATUS_GOAL and a stop command, still every cycle
    goal_t = next(s[0] for s in stats if s[1] == GOAL)
    assert all(s[1] == GOAL for s in stats if s[0] > goal_t)
    after = [c for c in cmds if c[0] > goal_t + 0.05]
    assert len(after) >= 5 and all(c[1] == MODE_STOP and c[2] == 0.0 for c in after), after
    assert all(c[1] == MODE_TRACKING for c in cmds if c[0] < goal_t - 0.05)
    assert "GOAL reached" in log


def test_bad_inputs_are_rejected_counted_and_survived(procs, ros_env):
    out, log = _run(procs, ros_env, "bad", 5.0)
    cmds, stats = out["cmds"], out["stats"]
    # three bad paths first: NO_PATH every cycle, nothing commanded
    no_path = [s for s in stats if s[1] == NO_PATH]
    assert no_path and max(s[4] for s in no_path) == 3, no_path
    assert cmds and cmds[0][0] > no_path[-1][0] - 0.05
    assert "no valid path" in no_path[-1][5]
    # the valid path, then NaN states (counted) and one more bad path (old path kept)
    last = stats[-1]
    assert last[4] == 4 and last[3] > 10, last
    assert abs(_rate([c[0] for c in cmds]) - 10.0) <= 1.0, len(cmds)
    assert cmds[-1][0] > stats[-1][0] - 0.2  # still commanding at the end
    for text in ("1 pose(s)", "NaN/Inf", "repeated consecutive pose", "rejected /bike/state",
                 "out of range (lean 147422 deg", "NO_PATH", "keeping the previous path"):
        assert text in log, text


def test_new_path_replaces_the_old_one(procs, ros_env):
    out, log = _run(procs, ros_env, "replace", 4.0)
    stats = [s for s in out["stats"] if s[1] == SOLVED]
    assert stats
    # path A (bike at 2 m) for 2 s, then path B with the bike at 20 m along it
    t_switch = out["stats"][0][0] + 2.0
    before = [s[2] for s in stats if s[0] < t_switch - 0.5]
    late = [s[2] for s in stats if s[0] > t_switch + 1.0]
    assert before and max(before) < 12.0, before
    assert late and min(late) >= 20.0, late
    assert "path 2:" in log


def test_refuses_invalid_parameters(procs, ros_env):
    p = procs.start("mpc_node", [str(executable("bike_mpc", "mpc_node")), "--ros-args",
                                 "-p", "Hp:=3", "-p", "Hu:=5"], env=ros_env)
    assert p.popen.wait(timeout=30) == 2
    assert "Hu" in p.log_text()
