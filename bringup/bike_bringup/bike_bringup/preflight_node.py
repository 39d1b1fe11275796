"""``bike preflight [--can] [--steer-test] [--estop-test] [--json]``: the checks of
:mod:`bike_bringup.preflight` against what runs on this ROS domain (the sim plant on its
stand, or the CAN bridge with the bike on its stand), with an rclpy node of its own.

It listens ``--seconds`` (5) to ``/bike/imu``, ``/bike/joint_states``, ``/bike/gnss`` and
``/diagnostics``; with ``--steer-test`` it then commands a small steer-rate sine
(0.15 rad/s at 1 Hz for 3 s: about 1.4 deg of steer) on ``/bike/cmd/steer_rate`` and
compares the response with Eq. 11's at the best delay (not a fit: a slow sine cannot tell A
from a delay); with ``--estop-test`` it calls the supervisor's ``~/estop``, times the ESTOP
status it publishes and releases it (``~/release_estop``, where the supervisor offers it).
One ``PASS|WARN|FAIL name: why`` line per check; exit 0 when none
FAILs, 1 otherwise, 2 on bad arguments.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from bike_bringup import preflight as pf

SINE_AMPLITUDE = 0.15    # rad/s
SINE_HZ = 1.0
SINE_S = 3.0
#: how long to wait for the first IMU sample's publisher before the window [s]
DISCOVERY_S = 10.0


#: the e-stop round trip: how long a supervisor status may take to come at all, and the
#: ESTOP (then STOPPED after the release) after its call [s]
ESTOP_STATUS_WAIT_S = 3.0
ESTOP_WAIT_S = 1.0


class _Spinner:
    """``spin_once`` of rclpy's default executor, as bike_bringup.graph.trigger wants."""

    def __init__(self, node):
        self.node = node

    def spin_once(self, timeout_sec: float) -> None:
        import rclpy

        rclpy.spin_once(self.node, timeout_sec=timeout_sec)


def estop_round_trip(node) -> dict:
    """Press the e-stop (the supervisor's ``~/estop``), time the ESTOP status, release it
    (``~/release_estop`` where offered): what :func:`bike_bringup.preflight.check_estop`
    reads."""
    from bike_bringup.graph import trigger
    from bike_common import topics
    from bike_common.node import DEFAULT_QOS
    from bike_msgs.msg import SupervisorStatus

    seen: list = []
    sub = node.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS,
                                   lambda m: seen.append((time.monotonic(), m.mode)),
                                   DEFAULT_QOS)
    spin = _Spinner(node)
    r = {"status_seen": False, "estop_ms": None, "released": None, "why": ""}

    def wait_for(mode, since, limit):
        end = time.monotonic() + limit
        while time.monotonic() < end:
            hit = next((t for t, m in seen if m == mode and t >= since), None)
            if hit is not None:
                return hit
            spin.spin_once(0.01)
        return None

    try:
        end = time.monotonic() + ESTOP_STATUS_WAIT_S
        while not seen and time.monotonic() < end:
            spin.spin_once(0.05)
        r["status_seen"] = bool(seen)
        if not seen:
            return r
        t0 = time.monotonic()
        ok, r["why"] = trigger(node, spin, "/supervisor/estop", t0 + ESTOP_WAIT_S)
        if not ok:
            return r
        hit = wait_for(SupervisorStatus.MODE_ESTOP, t0, ESTOP_WAIT_S)
        if hit is None:
            return r
        r["estop_ms"] = (hit - t0) * 1e3
        if "/supervisor/release_estop" not in {n for n, _ in node.get_service_names_and_types()}:
            return r
        t1 = time.monotonic()
        ok, r["why"] = trigger(node, spin, "/supervisor/release_estop", t1 + ESTOP_WAIT_S)
        r["released"] = bool(ok and wait_for(SupervisorStatus.MODE_STOPPED, t1,
                                             ESTOP_WAIT_S) is not None)
        return r
    finally:
        node.destroy_subscription(sub)


def collect(seconds: float, steer_test: bool, estop_test: bool = False) -> dict:
    """The samples of the window (and of the steer test, and the e-stop round trip)."""
    import rclpy
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.node import Node
    from sensor_msgs.msg import Imu, JointState, NavSatFix

    from bike_common import topics
    from bike_common.msgconv import joint_value
    from bike_common.node import CONTROL_PUB_QOS, SENSOR_QOS
    from bike_msgs.msg import SteerRateCommand

    rclpy.init()
    node = Node("preflight")
    d = {"imu_t": [], "gyro": [], "accel": [], "js_t": [], "steer": [], "wheel_rate": [],
         "steer_rate": [], "gnss_t": [], "gnss_status": [], "gnss_sigma": [], "can": None,
         "cmd_t": [], "cmd_u": [], "others": [], "seconds": seconds, "estop": None}
    recording = {"on": False}

    def on_imu(m):
        if recording["on"]:
            d["imu_t"].append(time.monotonic())
            av, la = m.angular_velocity, m.linear_acceleration
            d["gyro"].append((av.x, av.y, av.z))
            d["accel"].append((la.x, la.y, la.z))

    def on_js(m):
        st = m.header.stamp.sec + m.header.stamp.nanosec * 1e-9
        if recording["on"]:
            d["js_t"].append(time.monotonic())
            d["steer"].append(joint_value(m, topics.JOINT_STEER, "position"))
            d["wheel_rate"].append(joint_value(m, topics.JOINT_REAR_WHEEL, "velocity"))
        d["steer_rate"].append((st, joint_value(m, topics.JOINT_STEER, "velocity")))

    def on_gnss(m):
        if recording["on"]:
            d["gnss_t"].append(time.monotonic())
            d["gnss_status"].append(m.status.status)
            cov = m.position_covariance
            known = m.position_covariance_type > 0 and cov[0] > 0 and cov[4] > 0
            d["gnss_sigma"].append(math.sqrt(max(cov[0], cov[4])) if known else math.nan)

    def on_diag(m):
        for s in m.status:
            if "can_bridge" in s.name:
                d["can"] = {kv.key: kv.value for kv in s.values}

    node.create_subscription(Imu, topics.IMU, on_imu, SENSOR_QOS)
    node.create_subscription(JointState, topics.JOINT_STATES, on_js, SENSOR_QOS)
    node.create_subscription(NavSatFix, topics.GNSS, on_gnss, SENSOR_QOS)
    node.create_subscription(DiagnosticArray, "/diagnostics", on_diag, 10)
    pub = node.create_publisher(SteerRateCommand, topics.STEER_RATE_CMD, CONTROL_PUB_QOS)
    try:
        end = time.monotonic() + DISCOVERY_S
        while time.monotonic() < end and node.count_publishers(topics.IMU) == 0:
            rclpy.spin_once(node, timeout_sec=0.1)
        recording["on"] = True
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            rclpy.spin_once(node, timeout_sec=0.05)
        recording["on"] = False
        if steer_test:
            d["others"] = sorted({i.node_name for i in node.get_publishers_info_by_topic(
                topics.STEER_RATE_CMD) if i.node_name != node.get_name()})
            d["steer_rate"].clear()
            t0 = time.monotonic()
            next_t = t0
            while time.monotonic() < t0 + SINE_S + 0.5:
                now = time.monotonic()
                if now >= next_t:
                    next_t += 0.01
                    k = now - t0
                    u = SINE_AMPLITUDE * math.sin(2 * math.pi * SINE_HZ * k) \
                        if k < SINE_S else 0.0
                    cmd = SteerRateCommand()
                    cmd.header.stamp = node.get_clock().now().to_msg()
                    cmd.header.frame_id = topics.BASE_FRAME
                    cmd.steer_rate, cmd.enable = float(u), True
                    pub.publish(cmd)
                    d["cmd_t"].append(cmd.header.stamp.sec + cmd.header.stamp.nanosec * 1e-9)
                    d["cmd_u"].append(u)
                rclpy.spin_once(node, timeout_sec=0.002)
        if estop_test:
            d["estop"] = estop_round_trip(node)
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    return d


def evaluate(d: dict, steer_test: bool, can: bool, out_dir: str, ride_s: float) -> list:
    s = d["seconds"]
    checks = [pf.check_rate("imu", d["imu_t"], s), pf.check_gravity(d["accel"]),
              pf.check_gyro_bias(d["gyro"]), pf.check_rate("joints", d["js_t"], s),
              pf.check_encoders(d["steer"], d["wheel_rate"]),
              pf.check_rate("gnss", d["gnss_t"], s),
              pf.check_gnss(d["gnss_status"], d["gnss_sigma"])]
    if steer_test:
        t = [x[0] for x in d["steer_rate"]]
        r = [x[1] for x in d["steer_rate"]]
        checks.append(pf.check_steer(t, r, d["cmd_t"], d["cmd_u"], d["others"]))
    else:
        checks.append(pf.Check("steer response", pf.WARN, "not run (--steer-test, with the "
                               "bike on its stand and the controllers off)"))
    checks.append(pf.check_disk(out_dir, ride_s))
    if can:
        checks.append(pf.check_can(d["can"]))
    checks.append(pf.check_estop(d.get("estop")))
    return checks


def _cmd(args: argparse.Namespace) -> int:
    if not (0 < args.seconds < math.inf and 0 < args.ride_s < math.inf):
        print("error: --seconds and --ride-s must be finite and > 0", file=sys.stderr)
        return 2
    d = collect(args.seconds, args.steer_test, args.estop_test)
    checks = evaluate(d, args.steer_test, args.can, args.out, args.ride_s)
    result = pf.worst(checks)
    if args.json:
        print(json.dumps({"result": result, "checks": [c.__dict__ for c in checks]}))
    else:
        for c in checks:
            print(c.line())
        print(f"preflight: {result}")
    return 1 if result == pf.FAIL else 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "preflight", help="check the bike's sensors, steer and disk before a ride",
        description="Against what runs on this ROS domain (the sim plant on its stand, or the "
        "CAN bridge with the bike on its stand): every sensor alive at its rate with "
        "plausible values (gravity, gyro bias at rest, GNSS fix and accuracy, encoders), "
        "the steer's response to a small sine against Eq. 11 (--steer-test), the disk's "
        "free space for the planned ride, the CAN bus's error counters (--can). One "
        "PASS/WARN/FAIL line per check; exit 0 when none fails.")
    p.add_argument("--seconds", type=float, default=5.0, help="listening window [s]")
    p.add_argument("--steer-test", action="store_true",
                   help="command a 0.15 rad/s, 1 Hz steer-rate sine for 3 s (the bike on its "
                   "stand, the controllers off)")
    p.add_argument("--can", action="store_true", help="also the CAN bridge's bus counters")
    p.add_argument("--estop-test", action="store_true",
                   help="press the supervisor's e-stop, time its ESTOP status and release it "
                   "(the bike on its stand; it ends in STOPPED: bike arm to ride)")
    p.add_argument("--out", default=".", help="where the ride will record (disk check)")
    p.add_argument("--ride-s", type=float, default=300.0,
                   help="planned ride length for the disk check [s] (default: %(default)s)")
    p.add_argument("--json", action="store_true", help="one JSON line")
    p.set_defaults(func=_cmd)
