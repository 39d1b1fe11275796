"""The python-can-remote server with the virtual ECU inside (``bike_can_bridge.can_server
--ecu``): sensor frames with sender stamps to a websocket client, commands back to the ECU,
the ECU summary and exit code 0 on SIGINT (no rclpy)."""

from __future__ import annotations

import json
import signal
import subprocess
import time

import can

from bike_can_bridge.can_server import _parser
from bike_can_bridge.plant import ecu_options, free_port, remote_url, server_argv, wait_for_port
from bike_can_bridge.protocol import Codec


def test_ecu_options_after_ecu_flag():
    a = _parser().parse_args(["-p", "5", "--ecu", "--track", "short", "--seed", "4",
                              "--no-disturbance"])
    assert a.port == 5 and a.ecu == ["--track", "short", "--seed", "4", "--no-disturbance"]
    assert _parser().parse_args(["-p", "5"]).ecu is None
    argv = server_argv(5, "bike", ecu=ecu_options(seed=4))
    assert argv[1:3] == ["-m", "bike_can_bridge.can_server"] and "127.0.0.1" in argv
    assert argv[argv.index("--ecu") + 1:][:2] == ["--track", "short"]


def test_server_with_ecu_inside(tmp_path):
    port = free_port()
    log = tmp_path / "server.log"
    with open(log, "wb") as out:
        proc = subprocess.Popen(server_argv(port, ecu=ecu_options(seed=2, min_hold_s=60.0)),
                                stdout=out, stderr=subprocess.STDOUT)
    try:
        assert wait_for_port(port), log.read_text()
        codec = Codec()
        bus = can.Bus(interface="remote", channel=remote_url(port), preserve_timestamps=True)
        seen: dict[str, int] = {}
        ages = []
        t_end = time.time() + 1.5
        while time.time() < t_end:
            # the bridge's heartbeat and a disabled steer command, at 50 Hz
            bus.send(codec.encode("BRIDGE_HEARTBEAT", {"BridgeState": "ACTIVE"},
                                  timestamp=time.time()))
            bus.send(codec.encode("STEER_CMD", {"SteerRateCmd": 0.0,
                                                "SteerEnable": "DISABLED"},
                                  timestamp=time.time()))
            t_next = time.time() + 0.02
            while (msg := bus.recv(max(0.0, t_next - time.time()))) is not None:
                m = codec.by_id.get(msg.arbitration_id)
                if m is not None:
                    seen[m.name] = seen.get(m.name, 0) + 1
                    if m.name == "IMU_GYRO":
                        ages.append(time.time() - msg.timestamp)
        bus.shutdown()
        assert seen.get("IMU_GYRO", 0) >= 100 and seen.get("STEER_ENC", 0) >= 100, seen
        assert seen.get("DRIVER_STATUS", 0) >= 50 and seen.get("GNSS_LAT", 0) >= 10, seen
        # sender stamps (sample times): the age at the client is small, never negative
        ages.sort()
        assert -0.002 < ages[0] and ages[len(ages) // 2] < 0.05, ages
    finally:
        proc.send_signal(signal.SIGINT)
        rc = proc.wait(10)
    text = log.read_text()
    assert rc == 0, text[-2000:]
    summary = json.loads(text.split("virtual_ecu summary ", 1)[1].splitlines()[0])
    assert summary["steer_cmds"] >= 50 and summary["bridge_heartbeats"] >= 50, summary
    assert summary["rx_rejected"] == 0 and summary["tx_failed"] == 0, summary
