"""balance_node on bad input, in its own process, driven by bad_input_probe.py (one run, many
checks): NaN/Inf, stale and invalid states are not used and counted; without valid states the
command goes to zero (enable false) within the state timeout + one period and /diagnostics and
BalanceStatus say ERROR; a stale tracking command ramps the lean setpoint to zero
(STATE_NO_TRACKING); valid states bring the controller back.
"""

import json
import sys
from pathlib import Path

import pytest

from bike_common.procs import ProcessGroup
from bike_common.realtime import RT_PRIORITY_ENV
from bike_common.rosenv import dds_env, executable, pick_domain_id

pytestmark = pytest.mark.ros
PROBE = Path(__file__).with_name("bad_input_probe.py")
STATE_OK, STATE_NO_TRACKING, STATE_ERROR = "0", "1", "2"
PHASES = ("good", "notrack", "nan", "recover", "stale", "recover2", "invalid", "recover3",
          "stopped")   # bad_input_probe.PHASES
BAD = ("nan", "stale", "invalid", "stopped")
DIAG_OK, DIAG_WARN, DIAG_ERROR = 0, 1, 2
TIMEOUT, PERIOD = 0.05, 0.01
#: transport and scheduling on a shared 2-core machine, on top of timeout + one period
SLACK = 0.02


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    if not executable("bike_balance", "balance_node").exists():
        pytest.fail("the workspace is not built: run `make build`", pytrace=False)
    env = dds_env(pick_domain_id())
    group = ProcessGroup(log_dir=tmp_path_factory.mktemp("bad_input"))
    # SCHED_FIFO where permitted, as bike run runs the node (bike_bringup.graph.RT_PRIORITIES) and
    # the probe above it: the timing checks (no stale state while states flow at 100 Hz, the
    # zero command within timeout + period) failed once in six fresh-clone runs at normal
    # priority (a >50 ms stall on the shared 2 cores)
    try:
        bal = group.start("balance", [executable("bike_balance", "balance_node")],
                          env={**env, RT_PRIORITY_ENV: "25"})
        probe = group.start("probe", [sys.executable, PROBE],
                            env={**env, RT_PRIORITY_ENV: "30"})
        probe.popen.wait(timeout=60)
        lines = [ln for ln in probe.log_text().splitlines() if ln.startswith("{")]
        assert lines, probe.log_text()
        out = json.loads(lines[-1])
        assert bal.alive(), bal.log_text()
        out["_log"] = bal.log_text()
        yield out
    finally:
        group.stop_all()


def _stalled(r) -> bool:
    """A stall longer than the state timeout in a phase: between the probe's own state sends
    or between the commands it received (the shared 2 cores gave such stalls in CI)."""
    return max(r["send_gap"], r["cmd_gap"]) > TIMEOUT


def test_nothing_is_published_before_the_first_valid_state(run):
    assert run["before"]["cmds"] == 0


def test_good_states_are_answered_with_enabled_commands_and_the_tracking_setpoint(run):
    g = run["good"]
    assert g["cmds"] >= 80 and (g["disabled"] == 0 or _stalled(g)), g
    assert g["status"]["state"] == 0, g
    assert g["setpoint_last"] == pytest.approx(0.05), g
    assert g["status"]["rejected_nan"] == 0 and g["status"]["rejected_stale"] == 0, g


def test_stale_tracking_ramps_the_setpoint_to_zero(run):
    r = run["notrack"]
    assert r["states"].get(STATE_NO_TRACKING, 0) > 20, r
    assert r["setpoint_monotone_down"], r
    assert r["setpoint_first"] == pytest.approx(0.05) and r["setpoint_last"] == 0.0, r
    assert r["disabled"] == 0 or _stalled(r), r       # still controlling: upright
    assert r["status"]["stale_tracking"] > 20, r
    assert r["status"]["stale_tracking"] > run["good"]["status"]["stale_tracking"], r
    assert any(d["level"] == DIAG_WARN for d in r["diag"]), r["diag"]


@pytest.mark.parametrize("phase", ["nan", "stale", "invalid", "stopped"])
def test_bad_or_missing_states_zero_the_command_within_timeout_plus_a_period(run, phase):
    r = run[phase]
    assert r["first_disabled"] is not None, r
    assert r["first_disabled"] <= TIMEOUT + PERIOD + SLACK, r
    assert r["first_disabled"] >= TIMEOUT - 0.01, r   # not before the timeout
    assert not r.get("nonzero_disabled"), r           # disabled commands carry rate 0
    assert r["status"]["state"] == 2 and r["status"]["steer_rate"] == 0.0, r
    assert r["states"].get(STATE_ERROR, 0) > 10, r
    # diagnostics ERROR (published at once on the change of state, then at 1 Hz)
    assert any(d["level"] == DIAG_ERROR for d in r["diag"]), r["diag"]


def test_rejections_are_counted(run):
    def counter(phase, key):
        return run[phase]["status"][key]

    # (a phase's last status can precede its last message: compare with later phases)
    assert counter("recover", "rejected_nan") >= 45       # 50 NaN/Inf states sent
    assert counter("recover2", "rejected_nan") == counter("recover", "rejected_nan")
    assert counter("recover2", "rejected_stale") > counter("recover", "rejected_stale") + 30
    final = run["stopped"]["diag"][-1]["values"]
    assert int(final["rejected_invalid"]) >= 35           # 40 valid=false states sent
    assert int(final["rejected_nan"]) == counter("recover", "rejected_nan")
    # one ERROR per bad phase (nan, stale, invalid, stopped), and the counter says so
    entries = {name: run[name]["entries"] for name in PHASES}
    assert int(final["errors_entered"]) == sum(entries.values()), entries
    assert all(entries[name] == 1 for name in BAD), entries
    # with valid states flowing, only a stall longer than the timeout stops the controller
    for name in set(PHASES) - set(BAD):
        assert entries[name] == 0 or _stalled(run[name]), (name, run[name])
    assert run["stopped"]["status"]["rejected_stale"] > counter("recover3", "rejected_stale")


@pytest.mark.parametrize("phase", ["recover", "recover2", "recover3"])
def test_valid_states_bring_the_controller_back(run, phase):
    r = run[phase]
    assert r["enabled"] >= 30, r
    assert r["status"]["state"] == 1, r   # controlling; tracking still stale -> NO_TRACKING


def test_the_node_logged_the_error_and_the_recovery(run):
    assert "commanding zero steer rate" in run["_log"]
    assert "lean setpoint ramps to zero" in run["_log"]
