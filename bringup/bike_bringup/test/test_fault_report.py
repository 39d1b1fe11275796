"""fault_report and start_figures on a synthetic recording whose answers are known by
construction (no graph): the bike is released at t = 1 s and rolls at 5 m/s along x; the
fault comes at ride time 2 s (t = 3 s); from t = 3.3 s it decelerates at 1 m/s^2 and stops at
t = 8.3 s, having covered 5 * 0.3 + 5^2 / 2 = 14 m since the fault; it falls at t = 8.6 s.
The balance lean setpoint is 0.5 deg for the first 3 s of the ride, 5 deg after; the steer
1 deg, the MPC's setpoint 0.7 deg."""

from __future__ import annotations

import math

import pytest

pytestmark = pytest.mark.ros   # the message definitions come from the installed bike_msgs

T0 = 1_700_000_000_000_000_000


def _write(path):
    from bike_bag.bagfile import BagWriter
    from bike_bag.synthetic import encoder, stamp

    now = {"t": 0.0}
    w = BagWriter(path, chunk_seconds=0.5, clock=lambda: now["t"], overwrite=True)
    chans = {}
    for topic, typ in (("/sim/ground_truth", "bike_msgs/msg/BikeState"),
                       ("/bike/plant/status", "bike_msgs/msg/PlantStatus"),
                       ("/bike/supervisor/status", "bike_msgs/msg/SupervisorStatus"),
                       ("/bike/cmd/steer_rate", "bike_msgs/msg/SteerRateCommand"),
                       ("/bike/balance/status", "bike_msgs/msg/BalanceStatus"),
                       ("/bike/tracking_cmd", "bike_msgs/msg/TrackingCommand")):
        enc, text = encoder(typ)
        chans[topic] = (w.add_topic(topic, typ, text, {}), enc)
    events = []

    def add(t, topic, msg):
        cid, enc = chans[topic]
        events.append((int(round(t * 1e9)), cid, bytes(enc(msg))))

    x, v = 0.0, 5.0
    for k in range(1000):   # 10 s at 100 Hz
        t = k * 0.01
        if t > 3.3:
            v = max(0.0, 5.0 - (t - 3.3))
        fallen = t >= 8.6
        add(t, "/sim/ground_truth", {"header": {"stamp": stamp(T0 + int(round(t * 1e9)))},
                                     "x": x, "v": v, "phi": 0.01 if t < 8.0 else 0.5,
                                     "delta": math.radians(1.0), "fallen": fallen,
                                     "covariance": [0.0] * 64})
        x += v * 0.01
        if t >= 1.0:
            add(t, "/bike/cmd/steer_rate", {"header": {"stamp": stamp(T0)}, "enable": True})
            sp = 0.5 if t < 4.05 else 5.0   # (the window ends at 4.0 s)
            add(t, "/bike/balance/status", {"lean_setpoint": math.radians(sp)})
        if k % 10 == 0:
            add(t, "/bike/plant/status", {
                "header": {"stamp": stamp(T0 + int(round(t * 1e9)))}, "sim_time": t,
                "held": t < 1.0, "commands_received": 0 if t < 1.0 else k,
                "fallen": fallen})
            if t >= 1.5:
                add(t, "/bike/tracking_cmd", {"lean_setpoint": math.radians(0.7)})
        if k % 5 == 0:
            mode = ("STARTUP" if t < 1.5 else "TRACKING" if t < 3.5 else "STOPPING"
                    if t < 8.3 else "STOPPED" if t < 8.6 else "ESTOP")
            add(t, "/bike/supervisor/status", {
                "header": {"stamp": stamp(T0 + int(round(t * 1e9)))}, "mode_name": mode,
                "reasons": [] if mode == "TRACKING" else ["mpc_lost"]})
    events.sort(key=lambda e: (e[0], e[1]))
    for t, cid, data in events:
        now["t"] = t / 1e9
        w.write(cid, T0 + t, data)
    w.finish()


def test_fault_report_from_the_recording(tmp_path):
    from bike_bringup.faults import fault_report, parse_fault

    path = tmp_path / "run.mcap"
    _write(path)
    rep = fault_report(path, parse_fault("kill:mpc_node"), 2.0)
    assert rep["recording_ok"] and not rep["completed"]
    assert rep["fell"] and rep["fell_at_speed_mps"] == 0.0
    assert rep["stop_distance_m"] == pytest.approx(14.0, abs=0.1)
    # while faster than 1 m/s the lean was 0.01 rad
    assert rep["max_lean_deg"] == pytest.approx(math.degrees(0.01), abs=0.01)
    assert [m[1] for m in rep["modes"]] == ["STARTUP", "TRACKING", "STOPPING", "STOPPED",
                                           "ESTOP"]
    assert rep["modes"][2] == [pytest.approx(0.5, abs=0.02), "STOPPING", "mpc_lost"]


def test_fault_report_of_an_unreadable_recording(tmp_path):
    from bike_bringup.faults import fault_report, parse_fault

    bad = tmp_path / "bad.mcap"
    bad.write_bytes(b"not an mcap at all")
    rep = fault_report(bad, parse_fault("gnss-loss:0"), 1.0)
    assert rep["recording_ok"] is False and "recording_error" in rep
    assert "salvage_error" in rep and rep["fell"] is False


def test_fault_report_of_an_unfinished_recording_uses_what_was_written(tmp_path):
    """A recorder that did not finish its file (killed, or stopped by SIGKILL): the figures
    come from the complete records (bike_bag.salvage); recording_ok says it was unfinished."""
    from bike_bringup.faults import fault_report, parse_fault

    path = tmp_path / "run.mcap"
    _write(path)
    data = path.read_bytes()
    cut = tmp_path / "cut.mcap"
    cut.write_bytes(data[: int(len(data) * 0.95)])   # the footer and summary are gone
    rep = fault_report(cut, parse_fault("kill:mpc_node"), 2.0)
    assert rep["recording_ok"] is False and rep["salvaged"]
    assert rep["stop_distance_m"] == pytest.approx(14.0, abs=0.1)


def test_start_figures_from_the_recording(tmp_path):
    from bike_bringup.start_metrics import start_figures

    path = tmp_path / "run.mcap"
    _write(path)
    s = start_figures(path)
    assert s["released"] and s["window_s"] == 3.0
    assert s["max_lean_setpoint_deg"] == pytest.approx(0.5)   # 5 deg only after 3 s
    assert s["max_mpc_lean_setpoint_deg"] == pytest.approx(0.7)
    assert s["max_steer_deg"] == pytest.approx(1.0)
    assert s["goal_met"] is True
    assert s["first_tracking_cmd_s"] == pytest.approx(0.5, abs=0.02)


def test_start_figures_of_a_lockstep_recording_are_on_the_plant_clock(tmp_path):
    """A lockstep graph runs faster than real time: here the recorder receives each message
    at half its stamp (twice real time). The lean setpoint is 0.5 deg until stamp 4.05 s
    (ride time 3.05 s) and 5 deg after; the 3 s window must be 3 s of the plant's clock (the
    stamps, as a recording with /clock has them), not 3 s of receive time (which would reach
    stamp 7 s and see the 5 deg)."""
    from bike_bag.bagfile import BagWriter
    from bike_bag.synthetic import encoder, stamp
    from bike_bringup.start_metrics import start_figures

    path = tmp_path / "run.mcap"
    now = {"t": 0.0}
    w = BagWriter(path, chunk_seconds=0.5, clock=lambda: now["t"], overwrite=True)
    chans = {}
    for topic, typ in (("/clock", "rosgraph_msgs/msg/Clock"),
                       ("/sim/ground_truth", "bike_msgs/msg/BikeState"),
                       ("/bike/cmd/steer_rate", "bike_msgs/msg/SteerRateCommand"),
                       ("/bike/balance/status", "bike_msgs/msg/BalanceStatus")):
        enc, text = encoder(typ)
        chans[topic] = (w.add_topic(topic, typ, text, {}), enc)
    for k in range(800):   # 8 s of plant time at 100 Hz, received in 4 s
        t = k * 0.01
        st = stamp(int(round(t * 1e9)))
        msgs = [("/clock", {"clock": st}),
                ("/sim/ground_truth", {"header": {"stamp": st}, "delta": math.radians(1.0),
                                       "covariance": [0.0] * 64})]
        if t >= 1.0 - 1e-9:
            msgs += [("/bike/cmd/steer_rate", {"header": {"stamp": st}, "enable": True}),
                     ("/bike/balance/status", {"header": {"stamp": st}, "lean_setpoint":
                                               math.radians(0.5 if t < 4.05 else 5.0)})]
        now["t"] = 0.5 * t
        for topic, msg in msgs:
            cid, enc = chans[topic]
            w.write(cid, T0 + int(round(0.5 * t * 1e9)), bytes(enc(msg)))
    w.finish()
    s = start_figures(path)
    assert s["time_base"].startswith("header stamps")
    assert s["max_lean_setpoint_deg"] == pytest.approx(0.5)
    assert s["max_steer_deg"] == pytest.approx(1.0) and s["goal_met"] is True


def test_bridge_stop_ms_from_a_log_of_both_directions(tmp_path):
    """The bridge's CAN log (FrameLog: received frames and, through ``sent``, its own):
    enabled steer frames every 10 ms until t = 1.00 s, then the watchdog's DISABLED steer at
    1.051 s and drive STOP at 1.052 s -> 51 ms and 52 ms by construction. A received frame
    in between (any frame: here a heartbeat) is not a command."""
    from bike_bringup.faults import bridge_stop_ms
    from bike_can_bridge.canlog import FrameLog, open_writer, read_log
    from bike_can_bridge.protocol import Codec

    codec = Codec()
    path = tmp_path / "can.log"
    log = FrameLog(open_writer(path))
    for k in range(11):
        log.sent(codec.encode("STEER_CMD", {"SteerRateCmd": 0.1, "SteerEnable": "ENABLED"},
                              timestamp=0.9 + 0.01 * k))
        log.sent(codec.encode("DRIVE_CMD", {"SpeedCmd": 4.0, "DriveMode": "RUN"},
                              timestamp=0.9 + 0.01 * k + 0.001))
    log.on_message_received(codec.encode("BRIDGE_HEARTBEAT", {"BridgeState": "ACTIVE"},
                                         timestamp=1.02))
    log.sent(codec.encode("STEER_CMD", {"SteerRateCmd": 0.0, "SteerEnable": "DISABLED"},
                          timestamp=1.051))
    log.sent(codec.encode("DRIVE_CMD", {"SpeedCmd": 0.0, "DriveMode": "STOP"},
                          timestamp=1.052))
    log.stop()
    log.sent(codec.encode("DRIVE_CMD", {"SpeedCmd": 0.0, "DriveMode": "STOP"},
                          timestamp=2.0))   # after stop(): not written, no error
    frames = list(read_log(path))
    assert len(frames) == 25 and sum(not f.is_rx for f in frames) == 24
    assert bridge_stop_ms(path) == {"steer_ms": 51.0, "drive_ms": 52.0}
