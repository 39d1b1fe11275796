"""Processes of the balance-node benchmark (:mod:`bike_balance.bench`).

* ``balance_relay`` (:func:`relay_main`): the latency floor, a minimal rclpy node that answers
  every BikeState on ``state_topic`` with a SteerRateCommand on ``cmd_topic`` at once (header
  stamped with the node clock, ``state_stamp`` copied), with the same QoS and executor
  (``run_node``: SingleThreadedExecutor) as ``balance_node``.
* ``balance_bench_driver`` (:func:`driver_main`): publishes BikeState at ``--rate-hz`` to the
  balance node (``/bike/state``) and, half a period later, to the relay, plus a 10 Hz
  TrackingCommand; timestamps the returning commands (``time.perf_counter_ns`` in the
  subscription callback) and matches them to the sent states by ``state_stamp``. Prints one
  JSON line with the round trips (ms), the command inter-arrival jitter ``|dt - T|`` (ms),
  the driver's own send jitter and the BalanceStatus loop period and compute time.

The states are sent from a thread that sleeps to absolute deadlines (``time.sleep``), while
the main thread spins the executor, so a publish never waits behind a callback's scheduling.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import threading
import time

import numpy as np
import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from bike_common import topics
from bike_common.node import (
    CONTROL_PUB_QOS,
    CONTROL_QOS,
    DEFAULT_QOS,
    ParamSpec,
    declare_parameters,
    run_node,
)
from bike_msgs.msg import BalanceStatus, BikeState, SteerRateCommand, TrackingCommand

RELAY_STATE = "/bench/relay/state"
RELAY_CMD = "/bench/relay/cmd"


class RelayNode(Node):
    """Answers each state at once (the floor of the benchmark)."""

    def __init__(self):
        super().__init__("balance_relay")
        p = declare_parameters(self, (
            ParamSpec("state_topic", topics.STATE, "BikeState input"),
            ParamSpec("cmd_topic", topics.STEER_RATE_CMD, "SteerRateCommand output"),
        ), read_only=True)
        self._clock = self.get_clock()
        self._msg = SteerRateCommand(enable=True)
        self._msg.header.frame_id = topics.BASE_FRAME
        self.pub = self.create_publisher(SteerRateCommand, p["cmd_topic"], CONTROL_PUB_QOS)
        self.create_subscription(BikeState, p["state_topic"], self.on_state, CONTROL_QOS)

    def on_state(self, msg: BikeState) -> None:
        m = self._msg
        m.header.stamp.sec, m.header.stamp.nanosec = divmod(self._clock.now().nanoseconds,
                                                            1_000_000_000)
        m.steer_rate = -msg.phi
        m.state_stamp = msg.header.stamp
        self.pub.publish(m)


def relay_main(args=None):
    sys.exit(run_node(RelayNode, args))


# ------------------------------------------------------------------------------ driver
def _pct(values, q) -> float:
    return float(np.percentile(np.asarray(values), q)) if len(values) else math.nan


class _Stream:
    """One state -> command path: what was sent when, and when its answers came back."""

    def __init__(self, node: Node, state_topic: str, cmd_topic: str):
        self.pub = node.create_publisher(BikeState, state_topic, CONTROL_PUB_QOS)
        self.sent: dict[int, tuple[int, int]] = {}   # state stamp ns -> (index, perf ns)
        self.recv: list[tuple[int, int]] = []        # (perf ns, state stamp ns)
        self.cmd_topic = cmd_topic
        node.create_subscription(SteerRateCommand, cmd_topic, self.on_cmd, CONTROL_QOS)

    def on_cmd(self, msg: SteerRateCommand) -> None:
        t = time.perf_counter_ns()
        st = msg.state_stamp
        self.recv.append((t, st.sec * 1_000_000_000 + st.nanosec))

    def ready(self, node: Node) -> bool:
        return self.pub.get_subscription_count() > 0 and node.count_publishers(
            self.cmd_topic) > 0

    def stats(self, first_index: int, period_ns: int) -> dict:
        lat, arrivals = [], {}
        for t, key in self.recv:
            hit = self.sent.get(key)
            if hit is None or hit[0] < first_index or hit[0] in arrivals:
                continue
            arrivals[hit[0]] = t
            lat.append((t - hit[1]) * 1e-6)
        jit = [abs(arrivals[k + 1] - arrivals[k] - period_ns) * 1e-6
               for k in arrivals if k + 1 in arrivals]
        sends = sorted(v for v in self.sent.values() if v[0] >= first_index)
        send_jit = [abs(b[1] - a[1] - period_ns) * 1e-6
                    for a, b in zip(sends, sends[1:], strict=False) if b[0] == a[0] + 1]
        n_sent = len(sends)
        return {"n": len(lat), "lost": n_sent - len(lat), "p50_ms": _pct(lat, 50),
                "p99_ms": _pct(lat, 99), "max_ms": max(lat) if lat else math.nan,
                "jitter_p50_ms": _pct(jit, 50), "jitter_p99_ms": _pct(jit, 99),
                "send_jitter_p99_ms": _pct(send_jit, 99)}


def driver_main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="balance-node benchmark driver")
    ap.add_argument("--duration", type=float, default=60.0, help="measured seconds (60)")
    ap.add_argument("--warmup", type=float, default=2.0, help="seconds sent, not counted (2)")
    ap.add_argument("--rate-hz", type=float, default=100.0)
    ap.add_argument("--connect-timeout", type=float, default=30.0)
    ap.add_argument("--no-relay", action="store_true", help="drive only the balance node")
    args, ros_args = ap.parse_known_args(argv)
    # The sender thread must get the GIL at its deadline: the default 5 ms switch interval
    # would let the executor thread keep it for up to 5 ms (measured as send jitter).
    sys.setswitchinterval(1e-4)
    from bike_common.realtime import apply_realtime

    sched = apply_realtime()  # $BIKE_RT_PRIORITY (the benchmark sets it), before rclpy.init
    rclpy.init(args=[sys.argv[0], *ros_args])
    node = Node("balance_bench_driver")
    clock = node.get_clock()
    period_ns = int(round(1e9 / args.rate_hz))
    bal = _Stream(node, topics.STATE, topics.STEER_RATE_CMD)
    streams = [bal] if args.no_relay else [bal, _Stream(node, RELAY_STATE, RELAY_CMD)]
    pub_track = node.create_publisher(TrackingCommand, topics.TRACKING_CMD, CONTROL_PUB_QOS)
    loop_periods: list[float] = []
    compute: list[float] = []
    status_states: dict[int, int] = {}

    def on_status(msg: BalanceStatus) -> None:
        status_states[msg.state] = status_states.get(msg.state, 0) + 1
        if msg.loop_period > 0:
            loop_periods.append(msg.loop_period)
        compute.append(msg.compute_time)

    node.create_subscription(BalanceStatus, topics.BALANCE_STATUS, on_status, DEFAULT_QOS)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    result: dict = {}

    def send_loop() -> None:
        deadline = time.monotonic() + args.connect_timeout
        while not all(s.ready(node) for s in streams):
            if time.monotonic() > deadline:
                result["error"] = "subscribers/publishers not matched in time"
                return
            time.sleep(0.05)
        time.sleep(0.5)  # let the last discovery settle
        n_warm = int(round(args.warmup * args.rate_hz))
        n = n_warm + int(round(args.duration * args.rate_hz))
        result["first_index"] = n_warm
        pc = time.perf_counter_ns
        t0 = pc() + 20_000_000
        offsets = [i * period_ns // len(streams) for i in range(len(streams))]
        track = TrackingCommand(speed=14.0 / 3.6)
        for k in range(n):
            for s, off in zip(streams, offsets, strict=True):
                wait = (t0 + k * period_ns + off - pc()) * 1e-9
                if wait > 0:
                    time.sleep(wait)
                now_ns = clock.now().nanoseconds
                m = BikeState(valid=True, v=14.0 / 3.6)
                m.header.stamp.sec, m.header.stamp.nanosec = divmod(now_ns, 1_000_000_000)
                m.header.frame_id = topics.MAP_FRAME
                tk = k / args.rate_hz
                m.phi = 0.02 * math.sin(2.0 * math.pi * 0.5 * tk)
                m.phi_dot = 0.02 * math.pi * math.cos(2.0 * math.pi * 0.5 * tk)
                m.delta = 0.01 * math.sin(2.0 * math.pi * 0.5 * tk)
                s.sent[now_ns] = (k, pc())
                s.pub.publish(m)
                if s is bal and k % 10 == 0:
                    track.header.stamp = m.header.stamp
                    track.lean_setpoint = 0.01 * math.sin(2.0 * math.pi * 0.1 * tk)
                    pub_track.publish(track)
        time.sleep(0.3)  # stragglers

    sender = threading.Thread(target=send_loop, daemon=True)
    sender.start()
    try:
        while sender.is_alive() and rclpy.ok():
            executor.spin_once(timeout_sec=0.05)
    except (KeyboardInterrupt, ExternalShutdownException):
        return 130
    if "error" in result:
        print(json.dumps(result), flush=True)
        rclpy.try_shutdown()
        return 1
    first = result["first_index"]
    out = {"rate_hz": args.rate_hz, "duration_s": args.duration, "scheduling": sched,
           "balance": bal.stats(first, period_ns),
           "status": {"n": len(loop_periods), "states": status_states,
                      "period_jitter_p99_ms": _pct([abs(p * 1e9 - period_ns) * 1e-6
                                                    for p in loop_periods], 99),
                      "compute_p50_ms": _pct(compute, 50) * 1e3,
                      "compute_p99_ms": _pct(compute, 99) * 1e3}}
    if len(streams) > 1:
        out["relay"] = streams[1].stats(first, period_ns)
    print(json.dumps(out), flush=True)
    executor.shutdown(timeout_sec=1.0)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(driver_main())
