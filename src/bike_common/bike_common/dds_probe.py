"""DDS probe: two processes exchange every bike_msgs type and check field-exact round trips.

``dds_probe echo`` republishes every ``/probe/<Type>/ping`` on ``/probe/<Type>/pong``;
``dds_probe send --seed S --rounds N`` publishes seeded random messages of every type, waits
for the echoes and prints one JSON line ``{"ok": bool, "types": {...}, "mismatches": [...]}``.
With ``--hold S`` the sender keeps exchanging for S more seconds (the socket test reads the
processes' UDP sockets meanwhile). Exit code 0 when every round trip was exact.
"""

from __future__ import annotations

import argparse
import json
import random
import sys
import time

import rclpy
from rclpy.node import Node

from bike_common.msgfill import diff, fill, message_class, to_plain
from bike_common.node import CONTROL_QOS, run_node

TYPES = ("BikeState", "TrackingCommand", "SteerRateCommand", "MpcStatus", "BalanceStatus",
         "PlantStatus")


class Echo(Node):
    def __init__(self):
        super().__init__("dds_probe_echo")
        self._subs = []
        for t in TYPES:
            cls = message_class(f"bike_msgs/{t}")
            pub = self.create_publisher(cls, f"/probe/{t}/pong", CONTROL_QOS)
            self._subs.append(self.create_subscription(
                cls, f"/probe/{t}/ping", lambda m, p=pub: p.publish(m), CONTROL_QOS))


def _send(seed: int, rounds: int, timeout: float, hold: float) -> int:
    rclpy.init()
    node = Node("dds_probe_send")
    rng = random.Random(seed)
    got: dict[str, list] = {t: [] for t in TYPES}
    pubs = {}
    for t in TYPES:
        cls = message_class(f"bike_msgs/{t}")
        pubs[t] = node.create_publisher(cls, f"/probe/{t}/ping", CONTROL_QOS)
        node.create_subscription(cls, f"/probe/{t}/pong", lambda m, t=t: got[t].append(m),
                                 CONTROL_QOS)
    result = {"ok": False, "types": {}, "mismatches": []}
    try:
        deadline = time.monotonic() + timeout
        # wait for the echo to match both directions of every type
        while time.monotonic() < deadline and not all(
                pubs[t].get_subscription_count() > 0
                and node.count_publishers(f"/probe/{t}/pong") > 0 for t in TYPES):
            rclpy.spin_once(node, timeout_sec=0.05)
        ok = True
        for t in TYPES:
            cls = message_class(f"bike_msgs/{t}")
            exact = 0
            for _ in range(rounds):
                sent = fill(cls(), rng)
                got[t].clear()
                pubs[t].publish(sent)
                t_end = time.monotonic() + 2.0
                while not got[t] and time.monotonic() < t_end:
                    rclpy.spin_once(node, timeout_sec=0.01)
                if not got[t]:
                    result["mismatches"].append(f"{t}: no echo")
                    ok = False
                    continue
                d = diff(to_plain(sent), to_plain(got[t][-1]))
                if d:
                    ok = False
                    result["mismatches"] += [f"{t}.{x}" for x in d[:5]]
                else:
                    exact += 1
            result["types"][t] = exact
        result["ok"] = ok
        t_hold = time.monotonic() + hold
        while time.monotonic() < t_hold:
            pubs[TYPES[0]].publish(fill(message_class(f"bike_msgs/{TYPES[0]}")(), rng))
            rclpy.spin_once(node, timeout_sec=0.01)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    print(json.dumps(result), flush=True)
    return 0 if result["ok"] else 1


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    p = argparse.ArgumentParser(prog="dds_probe", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="mode", required=True)
    sub.add_parser("echo")
    s = sub.add_parser("send")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--rounds", type=int, default=5)
    s.add_argument("--timeout", type=float, default=20.0)
    s.add_argument("--hold", type=float, default=0.0)
    args, _ros = p.parse_known_args(argv)
    if args.mode == "echo":
        return run_node(Echo)
    return _send(args.seed, args.rounds, args.timeout, args.hold)


if __name__ == "__main__":
    sys.exit(main())
