"""``replayer``: publish a recording's messages with their original timing.

The serialized CDR bytes are published as they are (``Publisher.publish(bytes)``), on
publishers with the recorded QoS (``offered_qos_profiles``: latched topics stay transient
local), at the log times scaled by ``--rate``; ``--clock`` adds rosgraph_msgs/Clock on /clock
with the recorded time. A file that is not MCAP, is truncated or has a type that cannot be
imported gives one ``error:`` line and exit code 2, before any ROS entity is created.
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

# bike_bag.bagfile / qos / schedule import mcap and yaml: imported in the functions, so that
# `bike --help` (which calls add_arguments) stays fast.


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("file", help="MCAP recording")
    p.add_argument("--rate", type=float, default=1.0, help="playback rate (2 = twice as fast)")
    p.add_argument("--topics", nargs="+", metavar="TOPIC",
                   help="play only these topics (names; commas also separate)")
    p.add_argument("--start", type=float, default=0.0, metavar="S",
                   help="skip the first S seconds of the recording")
    p.add_argument("--duration", type=float, default=None, metavar="D",
                   help="play at most D recorded seconds")
    p.add_argument("--loop", action="store_true", help="play again and again until stopped")
    p.add_argument("--clock", action="store_true",
                   help="publish rosgraph_msgs/Clock on /clock with the recorded time")
    p.add_argument("--clock-hz", type=float, default=100.0, help="/clock rate [Hz]")
    p.add_argument("--delay", type=float, default=0.5, metavar="S",
                   help="wait S seconds after creating the publishers (discovery)")
    p.add_argument("--wait-subscribers", type=float, default=0.0, metavar="S",
                   help="wait up to S seconds until every topic has a subscriber")
    p.add_argument("--quiet", action="store_true", help="no summary line")


@dataclass
class Plan:
    path: Path
    topics: dict[str, tuple[str, object, dict]]  # topic -> (type name, class, qos dict)
    schedule: object  # bike_bag.schedule.Schedule


def _message_class(type_name: str, topic: str):
    from bike_bag.bagfile import BagError

    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise BagError(f"{topic}: schema name {type_name!r} is not pkg/msg/Type")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError) as exc:
        raise BagError(f"{topic}: unknown message type {type_name} (not importable here: "
                       f"{exc})") from exc


def prepare(args: argparse.Namespace) -> Plan:
    """Check the file and the options; everything that can fail before ROS starts."""
    from bike_bag import qos as bagqos
    from bike_bag.bagfile import (
        MESSAGE_ENCODING,
        SCHEMA_ENCODING,
        BagError,
        check_file,
        open_reader,
    )
    from bike_bag.schedule import Schedule, window

    path = Path(args.file)
    check_file(path)
    with open(path, "rb") as f:
        _reader, header, summary = open_reader(f, path)
    if header.profile != "ros2":
        raise BagError(f"{path}: MCAP profile {header.profile!r}, not ros2")
    stats = summary.statistics
    if stats is None or stats.message_count == 0:
        raise BagError(f"{path}: no messages")
    wanted = None
    if args.topics:
        wanted = {t for arg in args.topics for t in arg.split(",") if t}
        have = {c.topic for c in summary.channels.values()}
        missing = sorted(wanted - have)
        if missing:
            raise BagError(f"{path}: no topic {', '.join(missing)} (has {', '.join(sorted(have))})")
    topics = {}
    for ch in summary.channels.values():
        if wanted is not None and ch.topic not in wanted:
            continue
        schema = summary.schemas.get(ch.schema_id)
        if schema is None or schema.encoding != SCHEMA_ENCODING \
                or ch.message_encoding != MESSAGE_ENCODING:
            raise BagError(f"{ch.topic}: not a ROS 2 channel (schema "
                           f"{schema.encoding if schema else 'none'!r}, messages "
                           f"{ch.message_encoding!r})")
        cls = _message_class(schema.name, ch.topic)
        try:
            offered = bagqos.profiles_from_yaml(ch.metadata.get(bagqos.METADATA_KEY, ""))
        except ValueError as exc:
            raise BagError(f"{ch.topic}: bad {bagqos.METADATA_KEY} metadata: {exc}") from exc
        topics[ch.topic] = (schema.name, cls, bagqos.replay_profile(offered))
    try:
        w = window(stats.message_start_time, stats.message_end_time, args.start, args.duration)
        schedule = Schedule(w, args.rate)
    except ValueError as exc:
        raise BagError(str(exc)) from exc
    if w.start_ns > stats.message_end_time:
        raise BagError(f"--start {args.start} s is past the end of the recording "
                       f"({(stats.message_end_time - stats.message_start_time) / 1e9:.3f} s)")
    return Plan(path, topics, schedule)


def _messages(plan: Plan):
    from mcap.reader import make_reader

    from bike_bag.bagfile import BagError

    w = plan.schedule.window
    with open(plan.path, "rb") as f:
        reader = make_reader(f)
        try:
            for _schema, channel, message in reader.iter_messages(
                    topics=list(plan.topics), start_time=w.start_ns, end_time=w.end_ns + 1,
                    log_time_order=True):
                yield channel.topic, message.log_time, message.data
        except BagError:
            raise
        except Exception as exc:  # noqa: BLE001 - a corrupt chunk inside a finished file
            raise BagError(f"{plan.path}: corrupt data ({type(exc).__name__}: {exc})") from exc


def _qos(d: dict):
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=int(d["depth"]),
        reliability=(ReliabilityPolicy.RELIABLE if d["reliability"] == "reliable"
                     else ReliabilityPolicy.BEST_EFFORT),
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if d["durability"] == "transient_local"
                    else DurabilityPolicy.VOLATILE))


def run(args: argparse.Namespace, ros_args: list[str] | None = None) -> int:
    from bike_bag.bagfile import BagError
    from bike_bag.schedule import play

    try:
        plan = prepare(args)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2

    import rclpy
    from rclpy.qos import QoSProfile
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock

    from bike_common import topics as names

    stop = threading.Event()

    def on_signal(signum, frame):
        stop.set()

    old = {s: signal.signal(s, on_signal) for s in (signal.SIGINT, signal.SIGTERM)}
    rclpy.init(args=["replayer", *(ros_args or [])],
               signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("replayer")
    code = 0
    try:
        pubs = {t: node.create_publisher(cls, t, _qos(q))
                for t, (_name, cls, q) in plan.topics.items()}
        clock_pub = node.create_publisher(Clock, names.CLOCK, QoSProfile(depth=10)) \
            if args.clock else None
        deadline = time.monotonic() + max(0.0, args.wait_subscribers)
        while args.wait_subscribers > 0 and time.monotonic() < deadline and not stop.is_set():
            if all(p.get_subscription_count() > 0 for p in pubs.values()):
                break
            time.sleep(0.02)
        stop.wait(max(0.0, args.delay))

        def publish(topic: str, data: bytes) -> None:
            pubs[topic].publish(data)

        def publish_clock(log_ns: int) -> None:
            msg = Clock()
            msg.clock.sec, msg.clock.nanosec = divmod(int(log_ns), 1_000_000_000)
            clock_pub.publish(msg)

        total = passes = 0
        wall = 0.0
        while not stop.is_set():
            st = play(_messages(plan), plan.schedule, publish,
                      publish_clock if clock_pub is not None else None,
                      clock_hz=args.clock_hz, should_stop=stop.is_set)
            total += st.published
            wall += st.wall_s
            passes += 1
            if not args.loop:
                break
        stop.wait(0.3)  # let reliable samples reach the subscribers before leaving
        if not args.quiet:
            print(f"replayer: published {total} messages on {len(pubs)} topics in "
                  f"{wall:.3f} s ({passes} pass{'es' if passes != 1 else ''}, rate "
                  f"{args.rate:g}, recorded span {plan.schedule.window.span_s:.3f} s)",
                  file=sys.stderr, flush=True)
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        code = 2
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
        for s, h in old.items():
            signal.signal(s, h)
    return code


def main(argv: list[str] | None = None) -> None:
    from rclpy.utilities import remove_ros_args

    argv = list(sys.argv[1:] if argv is None else argv)
    ros_args = []
    if "--ros-args" in argv:
        i = argv.index("--ros-args")
        ros_args = argv[i:]
        argv = remove_ros_args(["replayer", *argv])[1:]
    parser = argparse.ArgumentParser(prog="replayer", description=__doc__.splitlines()[0])
    add_arguments(parser)
    sys.exit(run(parser.parse_args(argv), ros_args))
