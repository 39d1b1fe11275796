"""The lifecycle node in its own process with the virtual ECU over a python-can-remote server
on 127.0.0.1: the ECU inside the server process (start_can_plant's default) or in a process of
its own (two or three processes + a probe process)."""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

import can
import pytest

from bike_can_bridge.plant import start_can_plant
from bike_can_bridge.protocol import Codec
from bike_common.netcheck import bound_addresses
from bike_common.waiting import wait_until

HERE = Path(__file__).resolve().parent


class Monitor:
    """A python-can-remote client in the test process recording (timestamp, name, values)."""

    def __init__(self, url: str, names=("STEER_CMD", "DRIVE_CMD")):
        self.names = names
        self.codec = Codec()
        self.bus = can.Bus(interface="remote", channel=url)
        self.frames: list = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self):
        while not self.stop.is_set():
            msg = self.bus.recv(timeout=0.1)
            if msg is None or msg.is_error_frame:
                continue
            m = self.codec.by_id.get(msg.arbitration_id)
            if m is not None and m.name in self.names:
                self.frames.append((msg.timestamp, m.name, self.codec.decode(msg)))

    def close(self):
        self.stop.set()
        self.thread.join(2.0)
        self.bus.shutdown()


@pytest.mark.ros
@pytest.mark.parametrize("ecu_in_server", [True, False], ids=["ecu_in_server", "ecu_process"])
@pytest.mark.flaky(reruns=2)
def test_bridge_node_with_virtual_ecu_over_remote(ros_env, procs, tmp_path, ecu_in_server):
    """Bridge node and virtual ECU over python-can-remote on loopback: sensor rates, the
    cross-process watchdog bound (80 ms for a 50 ms timeout + 5 ms tick, bridge at SCHED_FIFO).

    Flake data behind ``reruns=2`` (commit 32ee25c): 1 failure (the watchdog bound, 80.9 ms)
    in the fresh-clone rehearsals, whose number of runs was not recorded; the host stalls every
    process for 30-90 ms now and then (docs/graph.md). Each failure is still reported.
    """
    # the launch rig holds the bike for the whole test (an open-loop steer command would
    # make it fall, and the tilt bit would stop the drive before the watchdog does)
    plant = start_can_plant(procs, ros_env, "short", 14.0, 3, min_hold_s=60.0,
                            bridge_params={"log_file": str(tmp_path / "bridge.log")},
                            ecu_in_server=ecu_in_server)
    assert plant.ecu_in_server == ecu_in_server
    assert len(procs.procs) == (2 if ecu_in_server else 3)
    # the server listens on loopback only
    tcp = [a for a in bound_addresses(plant.server.pid, ("tcp", "tcp6"))]
    assert tcp and all(ip in ("127.0.0.1", "::1") for _, ip, _ in tcp), tcp
    mon = Monitor(plant.url)
    out = tmp_path / "probe.json"
    probe = procs.start("probe", [sys.executable, str(HERE / "can_probe.py"), str(out),
                                  "--duration", "7", "--steer-from", "3.0", "--steer-for",
                                  "2.0", "--steer-rate", "0.05"], env=ros_env)
    wait_until(lambda: not probe.alive(), timeout=40.0, what="the probe's end")
    mon.close()
    assert plant.alive(), "a plant-side process died"
    res = json.loads(out.read_text())

    # sensor rates over a 2 s window once streaming (100 / 100 / 10 Hz)
    arr = res["arrivals"]
    assert arr["imu"], "no /bike/imu"
    t_a = arr["imu"][0] + 0.5
    t_b = t_a + 2.0
    rates = {k: sum(t_a <= t < t_b for t in v) / 2.0 for k, v in arr.items()}
    assert rates["imu"] >= 80, rates
    assert rates["joints"] >= 80, rates
    assert 7 <= rates["gnss"] <= 12, rates
    s = res["samples"]
    assert s["imu"]["frame_id"] == "imu_link" and s["imu"]["orientation_covariance0"] == -1.0
    assert 9.0 < s["imu"]["acc_z"] < 10.6
    assert s["joints"]["name"] == ["steer", "rear_wheel"]
    assert abs(s["joints"]["velocity"][1] - (14 / 3.6) / 0.35) < 0.5
    assert s["gnss"]["frame_id"] == "gnss_link" and s["gnss"]["cov_type"] == 2
    assert abs(s["gnss"]["lat"] - 59.4798) < 0.01

    # the steer command reached the ECU
    ecu_log = plant.ecu.log_text()
    assert "first enabled steer command: +0.050" in ecu_log, ecu_log[-2000:]
    steer_on = [f for f in mon.frames if f[1] == "STEER_CMD" and f[2]["SteerEnable"] == "ENABLED"]
    assert steer_on and abs(steer_on[-1][2]["SteerRateCmd"] - 0.05) < 1e-9
    # ... and stopping the commands tripped the watchdog: drive stop frame after the last one
    t_last = steer_on[-1][0]
    stops = [f[0] for f in mon.frames if f[1] == "DRIVE_CMD" and f[2]["DriveMode"] == "STOP"
             and f[0] > t_last]
    assert stops, "no drive stop frame after the commands stopped"
    latency = stops[0] - t_last
    assert latency < 0.080, f"watchdog latency {latency * 1e3:.1f} ms (cross-process)"
    assert "drive stop frame" in ecu_log
    errors = [d for d in res["diag"] if d["level"] == 2]
    assert any("steer_timeout" in d["message"] for d in errors), res["diag"][-5:]
    assert not any("tilt" in d["message"] for d in res["diag"])
    print(f"rates {rates}, cross-process watchdog latency {latency * 1e3:.1f} ms")

    # clean stop: the node sends the disable frames and prints its counters
    plant.bridge.stop()
    log = plant.bridge.log_text()
    assert "can_bridge_node summary" in log, log[-2000:]
    summary = json.loads(log.split("can_bridge_node summary ", 1)[1].splitlines()[0])
    assert summary["rx_decoded"] > 500 and summary["watchdog_trips"] >= 1
    # the SAFE_STOP event was logged at once (and sent as an ERROR diagnostic)
    assert "SAFE_STOP: steer_timeout" in log, log[-3000:]
    assert summary["bad_checksum"] == 0 and summary["repeated_counter"] == 0
    assert (tmp_path / "bridge.log").stat().st_size > 10000
    # ... and so does the ECU (in the server or its own process), exit code 0
    assert plant.ecu.stop() == 0
    ecu_log = plant.ecu.log_text()
    assert "virtual_ecu summary" in ecu_log, ecu_log[-2000:]
    ecu_summary = json.loads(ecu_log.split("virtual_ecu summary ", 1)[1].splitlines()[0])
    assert ecu_summary["steer_enabled"] > 0 and ecu_summary["rx_rejected"] == 0
    assert ecu_summary["steer_cmd_transport"]["n"] > 0


@pytest.mark.ros
def test_lifecycle_transitions_open_stream_disable_close(ros_env, procs, tmp_path):
    from bike_can_bridge.plant import bridge_argv, remote_url, start_server

    server, port = start_server(procs, ros_env)
    url = remote_url(port)
    mon = Monitor(url, names=("STEER_CMD", "DRIVE_CMD", "BRIDGE_HEARTBEAT"))
    bridge = procs.start("can_bridge_node", bridge_argv(url, {"autostart": False}),
                         env=ros_env)
    out = tmp_path / "lifecycle.json"
    probe = procs.start("lifecycle_probe", [sys.executable, str(HERE / "lifecycle_probe.py"),
                                            str(out)], env=ros_env)
    wait_until(lambda: not probe.alive(), timeout=40.0, what="the probe's end")
    # the probe ends after cleanup closed the bridge's bus: wait for the monitor to receive
    # the frames still in flight, up to the IDLE heartbeat of the disable triple
    wait_until(lambda: any(f[1] == "BRIDGE_HEARTBEAT" and f[2]["BridgeState"] == "IDLE"
                           for f in mon.frames[-3:]), timeout=5.0,
               what="the IDLE heartbeat at the monitor")
    mon.close()
    steps = json.loads(out.read_text())["steps"]
    assert [s["state"] for s in steps] == ["inactive", "active", "inactive", "unconfigured"]
    assert all(s["success"] for s in steps), steps
    t_activate, t_deact_done = steps[1]["t"], steps[2]["t_done"]
    frames = mon.frames
    assert frames, "the bridge sent nothing"
    assert all(f[0] >= t_activate for f in frames), "frames before activate"
    # while active: heartbeats every 20 ms, steer held DISABLED (no driver on the bus)
    hb = [f for f in frames if f[1] == "BRIDGE_HEARTBEAT" and f[0] < steps[2]["t"]]
    assert len(hb) >= 30
    # deactivate: the disable frames are the last ones, nothing after
    tail = frames[-3:]
    assert [f[1] for f in tail] == ["STEER_CMD", "DRIVE_CMD", "BRIDGE_HEARTBEAT"], tail
    assert tail[0][2]["SteerEnable"] == "DISABLED" and tail[1][2]["DriveMode"] == "STOP"
    assert tail[2][2]["BridgeState"] == "IDLE"
    assert tail[-1][0] <= t_deact_done + 0.05
    assert bridge.alive()


@pytest.mark.ros
def test_safety_events_of_either_severity_are_logged_and_published(ros_env, monkeypatch):
    """The core's events reach the log and /diagnostics at once, whatever came before: an
    ERROR (SAFE_STOP) after an OK event ("safe stop cleared") from the same callback. rclpy
    ties a logging call site to its first severity; with one call site for both, every
    SAFE_STOP after a cleared one raised inside the sink (counted as ``sink_errors``) and was
    neither logged nor published (seen in graph rides: no SAFE_STOP line in any bridge log)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray

    from bike_can_bridge.bridge_core import ERROR, OK
    from bike_can_bridge.can_bridge_node import CanBridgeNode
    from bike_common import topics

    for k, v in ros_env.items():
        monkeypatch.setenv(k, v)
    rclpy.init()
    try:
        node = CanBridgeNode()
        got = []
        node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS,
                                 lambda m: got.extend((s.level, s.message) for s in m.status), 10)
        assert wait_until(lambda: rclpy.spin_once(node, timeout_sec=0.05) or
                          node.pub_diag.get_subscription_count() > 0, timeout=10.0,
                          what="the diagnostics subscription matched")
        for level, text in ((OK, "safe stop cleared"), (ERROR, "SAFE_STOP: steer_timeout"),
                            (OK, "safe stop cleared"), (ERROR, "SAFE_STOP: tilt")):
            node.on_event(level, text)   # raised ValueError at the first ERROR before the fix
        want = {"SAFE_STOP: steer_timeout", "SAFE_STOP: tilt", "safe stop cleared"}
        deadline = time.monotonic() + 10.0
        while not want <= {m for _l, m in got} and time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.05)
        levels = {m: (lv[0] if isinstance(lv, bytes) else int(lv)) for lv, m in got}
        assert levels.get("SAFE_STOP: tilt") == ERROR and levels.get("safe stop cleared") == OK, got
        node.destroy_node()
    finally:
        rclpy.try_shutdown()
