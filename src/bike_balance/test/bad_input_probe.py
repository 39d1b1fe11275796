"""Test helper process: feeds balance_node good and bad input and records what it answers.

Phases (100 Hz states stamped with the node clock, tracking at 10 Hz while on):

  good      1.0 s  valid states, tracking lean 0.05 rad
  notrack   0.9 s  valid states, no tracking (the setpoint must ramp to 0)
  nan       0.5 s  states with phi = NaN (every other one also an Inf speed)
  recover   0.5 s  valid states
  stale     0.4 s  valid states stamped 0.2 s in the past
  recover2  0.4 s  valid states
  invalid   0.4 s  states with valid = false
  recover3  0.4 s  valid states
  stopped   0.6 s  no states at all

For each phase: the commands (count, enabled, disabled), the entries into zero-command
(``entries``: an enabled command followed by a disabled one), the BalanceStatus states and
counters at its end, the /diagnostics levels, the longest gaps between the probe's own state
sends (``send_gap``) and between the commands it received (``cmd_gap``) [s], and for the bad
phases the time from the last valid state sent to the first disabled command received. Prints
one JSON line.
"""

import json
import math
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS
from bike_msgs.msg import BalanceStatus, BikeState, SteerRateCommand, TrackingCommand

PHASES = [("good", 1.0), ("notrack", 0.9), ("nan", 0.5), ("recover", 0.5), ("stale", 0.4),
          ("recover2", 0.4), ("invalid", 0.4), ("recover3", 0.4), ("stopped", 0.6)]
BAD = ("nan", "stale", "invalid", "stopped")


def main():
    from bike_common.realtime import apply_realtime

    apply_realtime()  # $BIKE_RT_PRIORITY from the test, before rclpy.init (threads inherit)
    rclpy.init()
    node = Node("bad_input_probe")
    clock = node.get_clock()
    pub_state = node.create_publisher(BikeState, topics.STATE, CONTROL_QOS)
    pub_track = node.create_publisher(TrackingCommand, topics.TRACKING_CMD, CONTROL_QOS)
    phase = {"name": None}
    rec = {name: {"cmds": 0, "enabled": 0, "disabled": 0, "entries": 0, "states": {},
                  "setpoints": [], "diag": [], "first_disabled": None, "status": None,
                  "send_gap": 0.0, "cmd_gap": 0.0} for name, _ in PHASES}
    rec["before"] = {"cmds": 0}
    last_valid_sent = {"t": None}
    last = {"cmd_t": None, "enable": None, "sent_t": None}

    def gap(r, key, t_prev, t):
        if t_prev is not None and key in r:
            r[key] = max(r[key], t - t_prev)

    def cur():
        return rec[phase["name"]] if phase["name"] else rec["before"]

    def on_cmd(msg):
        r = cur()
        r["cmds"] += 1
        now = time.monotonic()
        gap(r, "cmd_gap", last["cmd_t"], now)
        last["cmd_t"] = now
        if last["enable"] and not msg.enable and "entries" in r:
            r["entries"] += 1
        last["enable"] = msg.enable
        if msg.enable:
            r["enabled"] = r.get("enabled", 0) + 1
        else:
            r["disabled"] = r.get("disabled", 0) + 1
            if r.get("first_disabled") is None and last_valid_sent["t"] is not None:
                r["first_disabled"] = time.monotonic() - last_valid_sent["t"]
        if not msg.enable and msg.steer_rate != 0.0:
            r["nonzero_disabled"] = True

    def on_status(msg):
        r = cur()
        if "states" not in r:
            return
        r["states"][str(msg.state)] = r["states"].get(str(msg.state), 0) + 1
        r["setpoints"].append(msg.lean_setpoint)
        r["status"] = {"state": msg.state, "rejected_nan": msg.rejected_nan,
                       "rejected_stale": msg.rejected_stale,
                       "stale_tracking": msg.stale_tracking, "steer_rate": msg.steer_rate}

    def on_diag(msg):
        r = cur()
        for st in msg.status:
            if st.hardware_id == "balance_node" and "diag" in r:
                r["diag"].append({"level": st.level[0] if isinstance(st.level, bytes)
                                  else int(st.level), "message": st.message,
                                  "values": {kv.key: kv.value for kv in st.values}})

    node.create_subscription(SteerRateCommand, topics.STEER_RATE_CMD, on_cmd, CONTROL_QOS)
    node.create_subscription(BalanceStatus, topics.BALANCE_STATUS, on_status, DEFAULT_QOS)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, DEFAULT_QOS)

    # wait for the node (its subscription and its command publisher)
    deadline = time.monotonic() + 20.0
    while time.monotonic() < deadline and (pub_state.get_subscription_count() == 0 or
                                           node.count_publishers(topics.STEER_RATE_CMD) == 0):
        rclpy.spin_once(node, timeout_sec=0.05)
    for _ in range(20):  # let discovery settle
        rclpy.spin_once(node, timeout_sec=0.01)

    k = 0
    t_next = time.monotonic()
    for name, dur in PHASES:
        phase["name"] = name
        t_end = time.monotonic() + dur
        while time.monotonic() < t_end:
            now = time.monotonic()
            if now >= t_next:
                t_next += 0.01
                stamp_ns = clock.now().nanoseconds
                m = BikeState(valid=True, v=14.0 / 3.6)
                m.phi = 0.01 * math.sin(k * 0.05)
                m.delta = 0.0
                if name == "nan":
                    m.phi = math.nan
                    if k % 2:
                        m.v = math.inf
                elif name == "stale":
                    stamp_ns -= 200_000_000
                elif name == "invalid":
                    m.valid = False
                if name != "stopped":
                    m.header.stamp.sec, m.header.stamp.nanosec = divmod(stamp_ns, 1_000_000_000)
                    pub_state.publish(m)
                    sent = time.monotonic()
                    gap(cur(), "send_gap", last["sent_t"], sent)
                    last["sent_t"] = sent
                    if name not in BAD:
                        last_valid_sent["t"] = time.monotonic()
                if name == "good" and k % 10 == 0:
                    tc = TrackingCommand(lean_setpoint=0.05, speed=14.0 / 3.6)
                    tc.header.stamp = clock.now().to_msg()
                    pub_track.publish(tc)
                k += 1
            rclpy.spin_once(node, timeout_sec=max(0.0, min(0.005, t_next - time.monotonic())))
    t_end = time.monotonic() + 1.2   # one more 1 Hz diagnostics
    while time.monotonic() < t_end:
        rclpy.spin_once(node, timeout_sec=0.02)
    for r in rec.values():
        sp = r.pop("setpoints", [])
        if sp:
            r["setpoint_first"], r["setpoint_last"] = sp[0], sp[-1]
            r["setpoint_monotone_down"] = all(b <= a + 1e-12 for a, b in zip(sp[:-1], sp[1:],
                                                                          strict=True))
    print(json.dumps(rec), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
