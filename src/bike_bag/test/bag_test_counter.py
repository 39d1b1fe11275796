"""Counting subscriber for the replay tests (its own process; needs rclpy).

``--topic NAME=pkg/msg/Type[:latched]`` (repeatable) and optionally ``--clock``. Counts the
messages and the first/last receive times per topic until SIGINT, then writes JSON to
``--out``. Touches ``--ready`` once the subscriptions exist; with ``--live PATH`` it also
rewrites the counts so far to PATH whenever they changed (at most every 50 ms), so that a test
can wait until what it expects has arrived.
"""

import argparse
import importlib
import json
import signal
import time
from pathlib import Path

import rclpy
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", required=True)
    ap.add_argument("--ready", required=True)
    ap.add_argument("--topic", action="append", default=[])
    ap.add_argument("--clock", action="store_true")
    ap.add_argument("--live", default=None)
    a = ap.parse_args()
    stop = {"flag": False}
    signal.signal(signal.SIGINT, lambda *_: stop.update(flag=True))
    signal.signal(signal.SIGTERM, lambda *_: stop.update(flag=True))
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bag_test_counter")
    stats = {}

    def make_cb(name):
        def cb(_msg):
            s = stats[name]
            now = time.time()
            s["count"] += 1
            s.setdefault("first", now)
            s["last"] = now
        return cb

    for spec in a.topic:
        name, _, rest = spec.partition("=")
        type_name, _, flag = rest.partition(":")
        pkg, _, cls = type_name.split("/")
        msg_type = getattr(importlib.import_module(f"{pkg}.msg"), cls)
        if flag == "latched":
            qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                             durability=DurabilityPolicy.TRANSIENT_LOCAL)
        else:
            qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT)
        stats[name] = {"count": 0}
        node.create_subscription(msg_type, name, make_cb(name), qos)
    if a.clock:
        stats["/clock"] = {"count": 0}
        clock_cb = make_cb("/clock")

        def on_clock(msg):
            clock_cb(msg)
            stats["/clock"]["last_value"] = msg.clock.sec + msg.clock.nanosec * 1e-9

        node.create_subscription(Clock, "/clock", on_clock,
                                 QoSProfile(depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT))
    Path(a.ready).write_text("ok")
    written = None
    while not stop["flag"]:
        rclpy.spin_once(node, timeout_sec=0.05)
        counts = {k: v["count"] for k, v in stats.items()}
        if a.live and counts != written:
            tmp = Path(a.live + ".tmp")
            tmp.write_text(json.dumps(counts))
            tmp.replace(a.live)
            written = counts
    Path(a.out).write_text(json.dumps(stats))
    node.destroy_node()
    rclpy.try_shutdown()


if __name__ == "__main__":
    main()
