"""``bike faults run`` (bike_bringup.faults): the fault specs, and one graph ride per
docs/safety.md fault row implemented so far (marker ``ride``).

The rides are short (an early fault on the short track, the ride ends once the bike has
stopped or fallen, or a few seconds after a sensor fault): about 20 s each. Expected outcomes
(docs/safety.md, issue 16): MPC or estimator killed: a controlled stop within 25 m, no fall
while faster than 1.0 m/s; GNSS lost for a while: DEGRADED, then TRACKING again, no fall; IMU
dropout of 100 ms: the ride goes on in TRACKING, no fall.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from bike_bringup.faults import (
    LOCKSTEP_KILLS,
    NAN_NODES,
    Fault,
    FaultError,
    ecu_faults,
    ecu_summary,
    lockstep_takes,
    nan_target,
    needed_plant,
    parse_fault,
    plant_params,
    run_fault,
    unjump,
)
from bike_common.lockstep import DROPPABLE


def test_fault_specs():
    assert parse_fault("kill:mpc_node") == Fault("kill", "mpc_node")
    assert parse_fault("kill:recorder") == Fault("kill", "recorder")
    assert parse_fault("gnss-loss:0").seconds == 0.0
    assert parse_fault("steer-encoder-loss") == Fault("steer-encoder-loss", "0")  # for good
    assert parse_fault("clock-jump:-5").seconds == -5.0
    assert parse_fault("disk-full") == Fault("disk-full")
    assert plant_params(parse_fault("imu-dropout:0.1"), 2.0) == {
        "fault_imu_dropout_at_s": 2.0, "fault_imu_dropout_s": 0.1}
    assert plant_params(parse_fault("wheel-encoder-loss"), 2.0) == {
        "fault_wheel_loss_at_s": 2.0, "fault_wheel_loss_s": 0.0}
    assert plant_params(parse_fault("clock-jump:10"), 3.0) == {
        "fault_clock_jump_at_s": 3.0, "fault_clock_jump_s": 10.0}
    assert plant_params(parse_fault("kill:supervisor"), 2.0) == {}
    assert ecu_faults(parse_fault("can-bus-off:0.5"), 2.0) == ["bus-off:2:0.5"]
    assert ecu_faults(parse_fault("ecu-silent"), 2.5) == ["silent:2.5"]
    assert ecu_faults(parse_fault("imu-dropout:0.1"), 2.0) == ["imu-dropout:2:0.1"]
    assert ecu_faults(parse_fault("gnss-loss:0"), 2.0) == ["gnss-loss:2"]    # for good
    assert needed_plant(parse_fault("kill:can_bridge_node")) == "can"
    assert needed_plant(parse_fault("steer-encoder-loss")) == "sim"
    assert needed_plant(parse_fault("gnss-loss:1")) is None      # sim plant node or ECU
    assert needed_plant(parse_fault("imu-dropout:0.1")) is None
    assert needed_plant(parse_fault("disk-full")) is None
    assert plant_params(parse_fault("gnss-jump:20"), 2.0) == {
        "fault_gnss_jump_at_s": 2.0, "fault_gnss_jump_m": 20.0, "fault_gnss_jump_s": 0.099}
    assert plant_params(parse_fault("gyro-bias:0.05"), 2.0) == {
        "fault_gyro_step_at_s": 2.0, "fault_gyro_step_rad_s": 0.05}
    assert needed_plant(parse_fault("imu-stuck:1")) == "sim"
    assert parse_fault("freeze:mpc_node:1.5") == Fault("freeze", "mpc_node:1.5")
    assert needed_plant(parse_fault("freeze:can_bridge_node:1")) == "can"
    assert not lockstep_takes(parse_fault("freeze:mpc_node:1"))   # it would hold the plant
    assert parse_fault("nan:estimator_node") == Fault("nan", "estimator_node:0.5")  # default
    assert nan_target(parse_fault("nan:balance_node:0.2")) == ("balance_node", 0.2)
    assert lockstep_takes(parse_fault("nan:mpc_node"))   # injected while the plant holds
    assert needed_plant(parse_fault("nan:mpc_node")) is None
    for bad in ("kill:plant", "gnss-loss:x", "imu-dropout:0", "disk-full:3", "gnss-loss:-1",
                "clock-jump:0", "clock-jump:nan", "can-bus-off:0", "ecu-silent:1", "bogus",
                "imu-stuck:0", "gyro-bias:0", "gyro-bias:2", "gnss-jump:20:-1", "gnss-jump:x",
                "gnss-drift:nan", "steer-encoder-offset:1.5", "wheel-encoder-stuck:-1",
                "freeze:mpc_node", "freeze:mpc_node:-1", "freeze:mpc_node:0",
                "freeze:mpc_node:61", "freeze:plant:1", "nan:supervisor", "nan:mpc_node:0",
                "nan:mpc_node:11", "nan:mpc_node:x", "nan"):
        with pytest.raises(FaultError):
            parse_fault(bad)


def test_lockstep_takes_the_faults_it_can_go_on_without():
    """Balance answers every tick (a lockstep plant would wait for it for good); the CAN
    path's bridge holds no process back (no kill there) and a silent ECU leaves the graph
    nothing to answer; a clock step would move the lockstep graph's own clock. The MPC,
    the supervisor, the recorder and the estimator can go: the plant holds while one is
    killed and goes on without it (bike_common.lockstep.DROPPABLE). The ECU's gnss-loss
    and imu-dropout run on its plant time; a bus-off silences every frame, and with it the
    lockstep graph (faults.CAN_LOCKSTEP_FAULTS)."""
    for fault, plant in (("kill:balance_node", "sim"), ("kill:mpc_node", "can"),
                         ("ecu-silent", "can"), ("kill:can_bridge_node", "can"),
                         ("can-bus-off:0.2", "can"), ("clock-jump:10", "sim")):
        assert not lockstep_takes(parse_fault(fault), plant)
        with pytest.raises(FaultError, match="needs the wall clock"):
            run_fault(parse_fault(fault), 1.0, plant=plant, lockstep=True)
    for fault in ("kill:mpc_node", "kill:supervisor", "kill:recorder",
                  "kill:estimator_node", "disk-full",
                  "gnss-loss:1", "imu-dropout:0.1", "steer-encoder-loss"):
        assert lockstep_takes(parse_fault(fault)), fault
    for fault in ("gnss-loss:1", "imu-dropout:0.1"):
        assert lockstep_takes(parse_fault(fault), "can"), fault
    assert set(LOCKSTEP_KILLS) == set(DROPPABLE)


def test_a_fault_on_the_wrong_plant_is_refused_before_any_process_starts():
    with pytest.raises(FaultError, match="--plant can"):
        run_fault(parse_fault("ecu-silent"), 1.0, plant="sim")
    with pytest.raises(FaultError, match="--plant sim"):
        run_fault(parse_fault("steer-encoder-loss"), 1.0, plant="can")


def test_unjump_puts_stepped_stamps_back_on_one_time_line():
    samples = [(0.01 * k, k) for k in range(5)] + [(0.01 * k - 5.0, k) for k in range(5, 9)]
    fixed = unjump(samples, -5.0)
    assert [round(t, 6) for t, _ in fixed] == [round(0.01 * k, 6) for k in range(9)]
    assert unjump(samples[:5], -5.0) == samples[:5]     # no step: unchanged


def test_the_ecu_summary_is_read_past_a_log_line_written_into_it(tmp_path):
    """The CAN server's log as a fresh-clone CI run had it: the ECU's summary line, and the
    remote server's thread's log message written before the summary's newline."""
    (tmp_path / "can_server.log").write_text(
        "virtual_ecu: on virtual ...\n"
        'virtual_ecu summary {"plant_time_s": 42.3, "fallen": false, "sim_steps": 4231}'
        "2026-12-25 03:02:18,854 Websocket closed: Status: 1000, reason: \n")
    assert ecu_summary(tmp_path) == {"plant_time_s": 42.3, "fallen": False, "sim_steps": 4231}
    assert ecu_summary(tmp_path / "none") is None


def test_cli_refuses_a_bad_fault_with_exit_2():
    out = subprocess.run([sys.executable, "-m", "bike_common.cli", "faults", "run", "--fault",
                          "kill:plant", "--at", "1"], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 2 and "kill:NODE" in out.stderr


@pytest.mark.parametrize("cmd", [["run"], ["faults", "run", "--fault", "ecu-silent", "--at",
                                             "1", "--plant", "can"]])
@pytest.mark.parametrize("bad, says", [(["--mu", "5"], "--mu must be in [0.05, 2]"),
                                       (["--plant-model", "whipple", "--whipple-params",
                                         "/nonexistent.yaml"], "whipple")])
def test_graph_commands_refuse_a_bad_plant_choice_with_exit_2(cmd, bad, says):
    """``bike run`` and ``bike faults run`` share bike_sim.plant_args' options and check."""
    out = subprocess.run([sys.executable, "-m", "bike_common.cli", *cmd, *bad],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and says in out.stderr, out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


def ride_case(test):
    """A graph ride (markers ros, slow, ride; two reruns: the shared host's stalls)."""
    for mark in (pytest.mark.flaky(reruns=2), pytest.mark.ride, pytest.mark.slow,
                 pytest.mark.ros):
        test = mark(test)
    return test


def lockstep_case(test):
    """A lockstep graph ride (markers ros, slow; no rerun: the ride is the same on any host,
    docs/graph.md): the faults the sim plant injects into its own samples."""
    for mark in (pytest.mark.slow, pytest.mark.ros):
        test = mark(test)
    return test


def _ride(tmp_path, ros_env, fault: str, at: float, *extra: str, ends=None) -> dict:
    # without viz_node: nothing here reads TF or markers, and one process less to start
    proc = subprocess.run([sys.executable, "-m", "bike_common.cli", "faults", "run",
                           "--fault", fault, "--at", str(at), "--out", str(tmp_path / "run"),
                           "--json", "--no-viz", *extra], capture_output=True, text=True,
                          timeout=240, env=ros_env)
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-3000:]
    rep = json.loads(proc.stdout.strip().splitlines()[-1])
    # the ride ended for a reason of the ride (not a process that died, a lockstep plant that
    # waited in vain, a graph that never reached the fault): else the logs say why
    assert rep["reason"] in (ends or RIDE_ENDS), _why(rep)
    # an unfinished file (the recorder's own flake under load) still gives the figures
    assert rep["recording_ok"] or rep.get("salvaged"), rep
    return rep


#: how a fault ride ends (bike_bringup.graph.run_graph's reasons)
RIDE_ENDS = ("stopped", "fall", "goal", "fault-window")


def _why(rep: dict) -> str:
    """The report's end, exit codes and each process log's warnings and errors (its last 15)."""
    lines = [f"ride ended: {rep['reason']}; exit codes {rep['exit_codes']}"]
    for log in sorted(Path(rep["out_dir"], "logs").glob("*.log")):
        said = [ln for ln in log.read_text(errors="replace").splitlines()
                if "[WARN]" in ln or "[ERROR]" in ln or "[FATAL]" in ln or "Traceback" in ln]
        lines += [f"--- {log.name}"] + said[-15:]
    return "\n".join(lines)


def _modes(rep) -> list[str]:
    """The supervisor's modes after the fault; a TRACKING first is dropped (the estimate
    converged only after ride time T: a slow start on a loaded host)."""
    after = [m[1] for m in rep["modes"] if m[0] >= 0.0]
    return after[1:] if after[:1] == ["TRACKING"] else after


def _controlled_stop(rep, node: str, reason: str) -> None:
    assert rep["exit_codes"][node] == -9
    modes = _modes(rep)
    if modes[:1] == ["DEGRADED"]:
        # the state's rate fell below its bound 50 ms before the loss timeout: the first
        # symptom of the same loss (seen once in 3 rides of the estimator at 4.5 s)
        assert rep["modes"][-len(modes)][2].endswith("rate_low"), rep["modes"]
        modes = modes[1:]
    # STOPPED, or the fall at the end of the stop (< 1 m/s, below) first
    assert modes[0] == "STOPPING" and modes[1] in ("STOPPED", "ESTOP"), rep["modes"]
    assert next(m[2] for m in rep["modes"] if m[1] == "STOPPING") == reason
    assert rep["stop_distance_m"] is not None and rep["stop_distance_m"] <= 25.0, rep
    if rep["fell"]:   # a riderless bike falls once it has stopped: not while riding
        assert rep["fell_after_stop"] or abs(rep["fell_at_speed_mps"]) < 1.0, rep
    # measured 8.4-10.1 deg (the MPC at 4.5 s, 3 rides): the end of the stop, where the
    # riderless bike slows below what it can balance at; a stop that drops it reaches 30+
    assert rep["max_lean_deg"] < 12.0, rep


@lockstep_case
@pytest.mark.parametrize("at", [2.0, 4.5])   # on the straight; at the first curve (29 m)
@pytest.mark.parametrize("node, reason", [("mpc_node", "mpc_lost"),
                                          ("estimator_node", "state_lost")])
def test_killed_chain_node_gives_a_controlled_stop(tmp_path, ros_env, node, reason, at):
    """At 20 km/h, killed on the straight (2 s) or where the first curve begins (4.5 s: the
    bike released at 4 m, at about 29 m; the curve is 30-43 m), in lockstep (the plant holds
    while it is killed, then goes on without it; without the estimator balance rides on its
    IMU fallback): a controlled stop within 25 m, no fall while faster than 1 m/s."""
    rep = _ride(tmp_path, ros_env, f"kill:{node}", at, "--speed-kmh", "20", "--lockstep")
    _controlled_stop(rep, node, reason)


@lockstep_case
@pytest.mark.parametrize("node", ["mpc_node", "estimator_node"])
def test_killed_chain_node_on_the_whipple_plant_gives_a_controlled_stop(tmp_path, ros_env,
                                                                        node):
    """The MPC or the estimator killed on the Carvallo-Whipple plant at 14 km/h (the estimator
    with its Whipple roll model; without it, balance on its IMU fallback, driven by each IMU
    sample): a controlled stop within 25 m, no fall while faster than 1 m/s (measured 8.9 m and
    12.7-13.6 m; at 20 km/h 18.3 m and 21.8-23.4 m, docs/safety.md), in lockstep."""
    rep = _ride(tmp_path, ros_env, f"kill:{node}", 2.0, "--plant-model", "whipple",
                "--lockstep")
    assert _modes(rep)[0] == "STOPPING", rep["modes"]
    assert rep["stop_distance_m"] is not None and rep["stop_distance_m"] <= 25.0, rep
    if rep["fell"]:
        assert rep["fell_after_stop"] or abs(rep["fell_at_speed_mps"]) < 1.0, rep


def _gnss_loss(rep) -> None:
    modes = _modes(rep)
    assert modes[:2] == ["DEGRADED", "TRACKING"], rep["modes"]
    assert next(m[2] for m in rep["modes"] if m[1] == "DEGRADED") == "gnss_lost"
    assert not rep["fell"] and rep["reason"] == "fault-window", rep


@lockstep_case
def test_gnss_loss_degrades_and_recovers(tmp_path, ros_env):
    _gnss_loss(_ride(tmp_path, ros_env, "gnss-loss:3", 2.0, "--window", "6", "--lockstep"))


@lockstep_case
def test_gnss_loss_on_the_can_path_degrades_and_recovers(tmp_path, ros_env):
    """The virtual ECU stops the GNSS frames for 3 s (lockstep: the bridge steps the ECU)."""
    _gnss_loss(_ride(tmp_path, ros_env, "gnss-loss:3", 2.0, "--window", "6", "--plant", "can",
                     "--lockstep"))


def _imu_dropout(rep) -> None:
    assert "STOPPING" not in _modes(rep) and "ESTOP" not in _modes(rep), rep["modes"]
    assert not rep["fell"] and rep["reason"] == "fault-window", rep


@lockstep_case
def test_imu_dropout_of_100ms_keeps_riding(tmp_path, ros_env):
    """No IMU sample for 100 ms: the lockstep plant goes on with the commands it holds over
    the ticks nothing answers (11 of them, its summary's ``unanswered``)."""
    rep = _ride(tmp_path, ros_env, "imu-dropout:0.1", 2.0, "--window", "4", "--lockstep")
    _imu_dropout(rep)
    line = next(ln for ln in (tmp_path / "run" / "logs" / "plant.log").read_text().splitlines()
                if ln.startswith("plant_node summary "))
    assert json.loads(line.split(" ", 2)[2])["lockstep"]["unanswered"] in (10, 11), line


@lockstep_case
def test_imu_dropout_of_100ms_on_the_can_path_keeps_riding(tmp_path, ros_env):
    """No IMU frame for 100 ms (lockstep): the bridge steps on over the 10 ticks nothing
    answers (its summary's ``unanswered``); the ride goes on in TRACKING, no fall."""
    rep = _ride(tmp_path, ros_env, "imu-dropout:0.1", 2.0, "--window", "4", "--plant", "can",
                "--lockstep")
    _imu_dropout(rep)
    assert _summary(rep, "can_bridge_node")["lockstep"]["unanswered"] in (10, 11), rep


@lockstep_case
def test_killed_supervisor_plant_and_balance_stop_on_their_own(tmp_path, ros_env):
    """Supervisor silent for 200 ms (of plant time: in lockstep): the plant ramps its drive
    down, balance's lean limit goes to 0, the MPC stands by: a controlled stop without any
    supervisor mode after the fault."""
    rep = _ride(tmp_path, ros_env, "kill:supervisor", 2.0, "--speed-kmh", "20", "--lockstep")
    assert rep["exit_codes"]["supervisor"] == -9 and _modes(rep) == []
    assert rep["stop_distance_m"] is not None and rep["stop_distance_m"] <= 25.0, rep
    if rep["fell"]:
        assert rep["fell_after_stop"] or abs(rep["fell_at_speed_mps"]) < 1.0, rep
    log = (tmp_path / "run" / "logs" / "plant.log").read_text()
    assert "acting as STOPPING on its own (supervisor_lost)" in log


@ride_case
def test_killed_balance_on_the_can_path_stops_steer_and_drive(tmp_path, ros_env):
    """Balance killed (CAN path): the bridge's steer watchdog (50 ms) goes to SAFE_STOP and
    sends drive STOP frames, the supervisor STOPPING (balance_lost); the bike falls (expected:
    nothing balances it any more, issue 16). The 60 ms bound from the last enabled steer
    frame to the drive stop frame is measured here from the bridge's CAN log (and by
    test_can_bridge_core.py on a virtual bus)."""
    rep = _ride(tmp_path, ros_env, "kill:balance_node", 2.0, "--plant", "can")
    assert rep["exit_codes"]["balance_node"] == -9
    assert rep["exit_codes"]["can_bridge_node"] == 0, rep
    # the supervisor misses balance after its 0.5 s input timeout (checked at 20 Hz), or sees
    # the bridge's SAFE_STOP first; a fall before that (0.54 s after the kill in 1 of 10
    # local runs, 0.65-0.8 s in the others) goes to ESTOP at once
    first = next(m for m in rep["modes"] if m[0] >= 0.0 and m[1] != "TRACKING")
    if first[1] == "ESTOP":
        assert first[2] == "fallen" and first[0] <= 0.5 + 0.05 + 0.02, rep["modes"]
    else:
        assert first[1] == "STOPPING" and first[2] in (
            "balance_lost", "can_bridge_node_error"), rep["modes"]
    assert rep["fell"] and rep["truth_from"] == "/bike/state"
    logs = tmp_path / "run" / "logs"
    line = next(ln for ln in (logs / "can_bridge_node.log").read_text().splitlines()
                if ln.startswith("can_bridge_node summary "))
    bridge = json.loads(line.split(" ", 2)[2])
    assert bridge["watchdog_trips"] >= 1 and "steer_timeout" in bridge["reasons"], bridge
    assert "drive stop frame" in (logs / "can_server.log").read_text()
    # at the bridge, from its CAN log: last enabled steer frame -> disabled steer, drive STOP
    stop = rep["bridge_stop_ms"]
    assert stop is not None and stop["drive_ms"] <= 60.0 and stop["steer_ms"] <= 60.0, stop


def _after(rep) -> list[str]:
    return [m[1] for m in rep["modes"] if m[0] >= 0.0]


@lockstep_case
@pytest.mark.parametrize("fault", ["kill:recorder", "disk-full"])
def test_recording_faults_leave_the_ride_alone(tmp_path, ros_env, fault):
    """Recorder killed or its disk full at 2 s (lockstep: the plant holds while the recorder
    writes what it holds, then the fault): the ride goes on untouched (outcome from the
    orchestrator's own subscriptions), what was written reads (directly or salvaged) up to
    within 1.5 s of the fault."""
    rep = _ride(tmp_path, ros_env, fault, 2.0, "--window", "4", "--lockstep")
    assert rep["outcome_from"] == "orchestrator"
    assert not rep["fell"] and not {"STOPPING", "ESTOP", "DEGRADED"} & set(_after(rep)), rep
    assert rep["recording_ok"] and rep["recorded_until_s"] >= -1.5, rep
    log = (tmp_path / "run" / "logs" / "recorder.log").read_text()
    if fault == "kill:recorder":
        assert rep["exit_codes"]["recorder"] == -9
    else:   # the recorder stayed up, said why, and exited cleanly
        assert rep["exit_codes"]["recorder"] == 0, log[-2000:]
        assert "the recording stopped" in log and "is unfinished" in log, log[-2000:]


@lockstep_case
@pytest.mark.parametrize("fault", ["steer-encoder-loss", "wheel-encoder-loss"])
def test_lost_encoder_degrades_the_ride(tmp_path, ros_env, fault):
    """An encoder reads NaN from 2 s on: the estimator says so (ERROR after 0.5 s without an
    accepted sample), the supervisor degrades the ride (upright, slowing to 3 m/s); no fall."""
    rep = _ride(tmp_path, ros_env, fault, 2.0, "--window", "4", "--lockstep")
    degraded = [m for m in rep["modes"] if m[0] >= 0.0 and m[1] == "DEGRADED"]
    assert degraded and degraded[0][2] == "estimator_node_error" and degraded[0][0] < 2.0, rep
    assert not rep["fell"] and rep["max_lean_deg"] < 15.0, rep


@lockstep_case
@pytest.mark.parametrize("fault", ["gyro-bias:0.05", "gnss-jump:20", "gnss-drift:0.5",
                                   "wheel-encoder-stuck:1", "steer-encoder-offset:0.05"])
def test_value_faults_leave_the_ride_going(tmp_path, ros_env, fault):
    """Issue 25 item 6, at 20 km/h from 2 s for 6 s (lockstep): a gyro bias step of 0.05
    rad/s, one GNSS fix 20 m off, the fixes drifting at 0.5 m/s, the wheel encoder stuck for
    1 s, the steer encoder 0.05 rad off: no mode change, no fall (docs/safety.md has each
    measured). None of them is detected: the rides say what the bike does meanwhile."""
    rep = _ride(tmp_path, ros_env, fault, 2.0, "--speed-kmh", "20", "--window", "6",
                "--lockstep")
    assert not rep["fell"] and rep["reason"] == "fault-window", rep
    assert _after(rep) == [], rep["modes"]
    assert rep["max_lean_deg"] < 20.0, rep   # measured 14.5-18.8 deg (the first curve)


@lockstep_case
def test_a_run_of_gnss_fixes_20_m_off_degrades_the_ride(tmp_path, ros_env):
    """Five seconds of fixes 20 m east: the estimate follows them (no outlier gate yet), the
    MPC sees the bike 16-17 m off the path: DEGRADED (off_path), no fall."""
    rep = _ride(tmp_path, ros_env, "gnss-jump:20:5", 2.0, "--speed-kmh", "20", "--window",
                "6", "--lockstep")
    assert not rep["fell"], rep
    assert [m[1:] for m in rep["modes"] if m[0] >= 0.0][:1] == [["DEGRADED", "off_path"]], rep


def _summary(rep: dict, node: str) -> dict:
    """The JSON summary a node prints at exit (``NODE summary {...}`` in its log)."""
    log = Path(rep["out_dir"], "logs", f"{'plant' if node == 'plant_node' else node}.log")
    for line in reversed(log.read_text(errors="replace").splitlines()):
        if line.startswith(f"{node} summary "):
            return json.loads(line.split(" ", 2)[2])
    raise AssertionError(f"no summary in {log}")


@lockstep_case
@pytest.mark.parametrize("node", NAN_NODES)
def test_a_node_publishing_nan_for_half_a_second_leaves_the_ride_going(tmp_path, ros_env,
                                                                       node):
    """Issue 25 item 6, ``nan:NODE``: the node publishes NaN in its outputs for 0.5 s at 2 s
    (14 km/h, lockstep). Each consumer refuses the NaN and counts it: balance the states
    (its IMU fallback balances meanwhile) and the tracking commands (the lean setpoint ramps
    to 0), the plant the steer-rate commands (the motor keeps the last good one). The bike
    rides on (no fall, the window's end); the count says the NaN did come. The supervisor
    notices the refusals (issue 25 item 3) as the advisory reason ``<consumer>_refusing``
    from the fault on, and changes no mode (docs/safety.md: a DEGRADED slow-down made these
    rides lean more)."""
    rep = _ride(tmp_path, ros_env, f"nan:{node}", 2.0, "--window", "4", "--lockstep")
    assert not rep["fell"] and rep["reason"] == "fault-window", _why(rep)
    refuser = "balance" if node == "estimator_node" else "plant"
    onsets = [r for t, r in rep["reasons"] if t >= -0.5]   # the fault's tick, to 10 ms
    assert f"{refuser}_refusing" in onsets, rep["reasons"]
    assert [m[1] for m in rep["modes"] if m[0] >= -0.5] in ([], ["TRACKING"]), rep["modes"]
    if node in ("estimator_node", "balance_node"):
        # 0.5 s of the 100 Hz outputs: 50 or 51 (the window's edge on the 10 ms ticks)
        published = _summary(rep, node)["nan_fault"]["published"]
        assert 45 <= published <= 52, published
    if node == "estimator_node":
        # balance refuses every NaN state (it answers each state, its fallback's command
        # stamped with it, so the plant waits for every one; a tick sent again is refused
        # again). Before the fallback's commands carried the state's stamp, the plant could
        # go on before a grid state was taken: 43 of 49 counted in a fresh-clone CI run
        published = _summary(rep, node)["nan_fault"]["published"]
        assert _summary(rep, "balance_node")["rejected_nan"] >= published, _why(rep)
    if node == "balance_node":   # every NaN command refused by the plant (and answering)
        published = _summary(rep, node)["nan_fault"]["published"]
        assert _summary(rep, "plant_node")["rejected"] >= published, _why(rep)
    if node == "mpc_node":   # 10 Hz: 5 or 6 commands
        assert "fault injection: publishing NaN for 0.5 s" in Path(
            rep["out_dir"], "logs", "mpc_node.log").read_text()


@pytest.mark.ride
@pytest.mark.slow
@pytest.mark.ros
def test_a_frozen_mpc_gives_a_controlled_stop(tmp_path, ros_env):
    """Issue 25 item 6: the MPC SIGSTOPped for 1 s at 2 s (real time: a lockstep plant would
    wait for it): STOPPING (mpc_lost) after its 0.5 s timeout, and the stop holds after the
    MPC thaws; a controlled stop within 25 m, no fall while riding. At 14 km/h (at 20 km/h
    it stopped in 21.0-23.1 m in 3 rides, docs/safety.md: too close to 25 m for a test)."""
    rep = _ride(tmp_path, ros_env, "freeze:mpc_node:1", 2.0, "--window", "10")
    assert rep["exit_codes"]["mpc_node"] == 0, rep["exit_codes"]   # thawed, exited cleanly
    after = [m for m in rep["modes"] if m[0] >= 0.0]
    assert after[0][1:] == ["STOPPING", "mpc_lost"], rep["modes"]
    assert "TRACKING" not in [m[1] for m in after], rep["modes"]   # the stop is latched
    assert rep["stop_distance_m"] is not None and rep["stop_distance_m"] <= 25.0, rep
    if rep["fell"]:
        assert rep["fell_after_stop"] or abs(rep["fell_at_speed_mps"]) < 1.0, rep


@ride_case
@pytest.mark.parametrize("step", ["10", "-5"])
def test_plant_clock_jump_keeps_tracking(tmp_path, ros_env, step):
    """Every stamp of the plant steps by +10 s / -5 s at 2 s: no false stop (no mode change),
    no blind consumer (the path is still followed through the first curve: before the balance
    loop aged the tracking command on its monotonic arrival, a +10 s step left the bike riding
    straight on), no fall."""
    # window 7 s: the ride reaches 9 s, well into the first curve (30-43 m at 3.9 m/s). With
    # 4 s it ended on the curve's approach, and the lean there (1.6-8.8 deg between rides) said
    # more about the host's launch timing than about the bike
    rep = _ride(tmp_path, ros_env, f"clock-jump:{step}", 2.0, "--window", "7")
    assert _after(rep) in ([], ["TRACKING"]), rep["modes"]
    assert not rep["fell"] and rep["cross_track_max_m"] < 0.5, rep
    assert rep["max_lean_deg"] > 5.0, rep   # it leaned into the first curve


@ride_case
@pytest.mark.parametrize("fault, falls", [("kill:can_bridge_node", True),
                                          ("ecu-silent", True),
                                          ("can-bus-off:0.2", False)])
def test_can_path_faults(tmp_path, ros_env, fault, falls):
    """CAN path at 2 s. Bridge killed or ECU silent: nothing carries sensors or commands any
    more, the ECU's own protections act (steer 0 after 100 ms without STEER_CMD, steer and
    drive stopped after 200 ms without a bridge heartbeat, or the drive ramp), balance has no
    IMU (ERROR: zero steer), the supervisor STOPPING; the bike falls (expected: nothing
    balances it). A 0.2 s bus-off: the same reactions, then a controlled stop with the bus
    back, no fall while faster than 1 m/s."""
    # with the bridge gone nothing carries the ECU's truth to bike run: the ride ends at the
    # window's timeout
    rep = _ride(tmp_path, ros_env, fault, 2.0, "--plant", "can", "--window", "6",
                ends=RIDE_ENDS + ("timeout",) if fault == "kill:can_bridge_node" else None)
    ecu = rep["ecu"]
    assert ecu is not None, rep
    assert _after(rep)[:1] == ["STOPPING"], rep["modes"]
    if fault == "kill:can_bridge_node":
        assert rep["exit_codes"]["can_bridge_node"] == -9
        assert ecu["bridge_timeouts"] >= 1 and ecu["cmd_timeouts"] >= 1, ecu
    if fault == "ecu-silent":
        assert ecu["tx_fault_dropped"] > 0 and ecu["drive_timeouts"] >= 1, ecu
    if fault.startswith("can-bus-off"):
        assert ecu["rx_fault_dropped"] > 0 and ecu["tx_fault_dropped"] > 0, ecu
    if falls:
        assert rep["fell"], rep
    else:
        assert not rep["fell"] or rep["fell_after_stop"] or \
            abs(rep["fell_at_speed_mps"]) < 1.0, rep
        assert rep["stop_distance_m"] is not None and rep["stop_distance_m"] <= 25.0, rep
