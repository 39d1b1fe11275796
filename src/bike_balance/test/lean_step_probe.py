"""Test helper process: lean-step scenario for balance_node against the plant.

Stands in for the estimator: republishes /sim/ground_truth as /bike/state, one sample per
``--period-ms`` of stamp time (the plant then samples faster than 100 Hz so that the sample
forwarded is fresh; see test_balance_node.py), with the Sec. V-A lean measurement noise
(std 10^-1.5 deg, bike_model.noise.PaperNoise, ``--lean-noise-seed``); stamps unchanged.
Relaying here rather than in a process of its own saves a DDS hop and a process on the
shared machine.

Publishes /bike/tracking_cmd at 10 Hz: lean 0, then ``--step-deg`` from ``--step-at`` s after
the balance node's first status message, speed ``--speed-kmh``. Records phi from
/sim/ground_truth and after ``--duration`` s prints one JSON line: fallen, the lean before the
step and in the last second (deg), the node's state changes and counters (from its
/diagnostics, published on every change of state: lighter than its 100 Hz status). All times
are node clock (``--sim-time``: the plant's /clock).
"""

import argparse
import json
import math
import time

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node
from rclpy.parameter import Parameter

from bike_common import topics
from bike_common.node import CONTROL_QOS, DEFAULT_QOS, stamp_to_ns
from bike_msgs.msg import BalanceStatus, BikeState, TrackingCommand


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=5.0)
    ap.add_argument("--step-at", type=float, default=2.0)
    ap.add_argument("--step-deg", type=float, default=5.0)
    ap.add_argument("--speed-kmh", type=float, default=14.0)
    ap.add_argument("--sim-time", action="store_true")
    ap.add_argument("--period-ms", type=float, default=10.0)
    ap.add_argument("--lean-noise-seed", type=int, default=None)
    ap.add_argument("--timeout", type=float, default=40.0, help="wall-clock limit [s]")
    args = ap.parse_args()
    rclpy.init()
    overrides = [Parameter("use_sim_time", value=True)] if args.sim_time else []
    node = Node("lean_step_probe", parameter_overrides=overrides)
    clock = node.get_clock()
    t0 = None          # ns, first BalanceStatus
    truth = []         # (t rel s, phi deg, fallen)
    states = []        # balance_node state names seen on /diagnostics (1 Hz and on change)
    diag = {}          # the balance_node's last diagnostic values
    pub = node.create_publisher(TrackingCommand, topics.TRACKING_CMD, CONTROL_QOS)
    pub_state = node.create_publisher(BikeState, topics.STATE, CONTROL_QOS)
    noise = None
    if args.lean_noise_seed is not None:
        from bike_model.noise import PaperNoise

        noise = PaperNoise(args.lean_noise_seed).lean_noise
    period_ns = int(round(args.period_ms * 1e6))
    next_ns = 0
    done = False
    status_sub = None

    def on_status(msg):
        # only the first one (t0): 100 Hz callbacks would load the machine for nothing
        nonlocal t0, status_sub
        stamp = stamp_to_ns(msg.header.stamp)
        if t0 is None and stamp > 0:   # a status stamped before the node had a clock is no t0
            t0 = stamp
            node.destroy_subscription(status_sub)

    def on_diag(msg):
        for st in msg.status:
            if st.hardware_id == "balance_node":
                diag.clear()
                diag.update({kv.key: kv.value for kv in st.values})
                if t0 is not None:
                    states.append(diag.get("state"))

    def on_truth(msg):
        nonlocal next_ns
        t = stamp_to_ns(msg.header.stamp)
        if t >= next_ns:
            # relay first (latency); next one a period later, with half a plant step of slack
            next_ns = t + period_ns - 500_000
            phi = msg.phi
            if noise is not None:
                msg.phi += noise()
            pub_state.publish(msg)
            msg.phi = phi
        if t0 is not None and not done:
            truth.append(((t - t0) * 1e-9, math.degrees(msg.phi), msg.fallen))

    def send():
        now = clock.now().nanoseconds
        if now == 0:
            return
        m = TrackingCommand(speed=args.speed_kmh / 3.6)
        m.header.stamp = clock.now().to_msg()
        if t0 is not None and (now - t0) * 1e-9 >= args.step_at:
            m.lean_setpoint = math.radians(args.step_deg)
        pub.publish(m)

    status_sub = node.create_subscription(BalanceStatus, topics.BALANCE_STATUS, on_status,
                                          DEFAULT_QOS)
    node.create_subscription(BikeState, topics.GROUND_TRUTH, on_truth, DEFAULT_QOS)
    node.create_subscription(DiagnosticArray, topics.DIAGNOSTICS, on_diag, DEFAULT_QOS)
    node.create_timer(0.1, send)
    wall_end = time.monotonic() + args.timeout
    while time.monotonic() < wall_end:
        rclpy.spin_once(node, timeout_sec=0.01)
        if t0 is not None and (clock.now().nanoseconds - t0) * 1e-9 >= args.duration:
            break
        if truth and truth[-1][2]:
            break
    done = True
    t_diag = time.monotonic() + 1.2   # one more 1 Hz diagnostics message: the final counters
    while time.monotonic() < t_diag:
        rclpy.spin_once(node, timeout_sec=0.05)
    before = [p for t, p, _ in truth if 0.5 <= t < args.step_at]
    last = [p for t, p, _ in truth if t >= args.duration - 1.0]
    out = {
        "started": t0 is not None,
        "samples": len(truth),
        "t_end": truth[-1][0] if truth else None,
        "fallen": any(f for _, _, f in truth),
        "max_abs_before_deg": max((abs(p) for p in before), default=None),
        "mean_last_s_deg": sum(last) / len(last) if last else None,
        "min_last_s_deg": min(last, default=None),
        "max_last_s_deg": max(last, default=None),
        "max_abs_deg": max((abs(p) for _, p, _ in truth), default=None),
        "states": states, "diag": diag,
    }
    print(json.dumps(out), flush=True)
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
