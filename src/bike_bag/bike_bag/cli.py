"""``bike record``, ``bike replay``, ``bike bag info`` and ``bike bag salvage``.

Heavy imports (rclpy, mcap) happen in the handlers so that ``bike --help`` stays fast.
``bike record`` runs the recorder node in this process (same parameters as
``ros2 run bike_bag recorder``); ``bike replay`` runs the replayer in this process.
"""

from __future__ import annotations

import argparse
import sys


def _yaml_str(value: str) -> str:
    """A ROS parameter override value that YAML reads back as exactly this string."""
    return "'" + value.replace("'", "''") + "'"


def record_ros_args(args: argparse.Namespace) -> list[str]:
    """The ``--ros-args`` of the recorder for the ``bike record`` options."""
    params = []
    if args.output:
        params.append(f"output:={_yaml_str(str(args.output))}")
    if args.topics:
        params.append(f"topics_regex:={_yaml_str(args.topics)}")
    if args.exclude:
        params.append(f"exclude_regex:={_yaml_str(args.exclude)}")
    if args.chunk_seconds is not None:
        params.append(f"chunk_seconds:={float(args.chunk_seconds)!r}")
    if args.fsync_seconds is not None:
        params.append(f"fsync_seconds:={float(args.fsync_seconds)!r}")
    if args.poll_period is not None:
        params.append(f"poll_period:={float(args.poll_period)!r}")
    if args.compression:
        params.append(f"compression:={_yaml_str(args.compression)}")
    if args.overwrite:
        params.append("overwrite:=true")
    out = ["--ros-args"]
    for p in params:
        out += ["-p", p]
    return out


def _cmd_record(args: argparse.Namespace) -> int:
    from bike_bag.recorder_node import Recorder
    from bike_common.node import run_node

    return run_node(Recorder, args=["bike-record", *record_ros_args(args)])


def _cmd_replay(args: argparse.Namespace) -> int:
    from bike_bag.replayer_node import run

    return run(args)


def _cmd_info(args: argparse.Namespace) -> int:
    from bike_bag.bagfile import BagError
    from bike_bag.salvage import info

    try:
        print(info(args.file).text())
    except BagError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0


def _cmd_salvage(args: argparse.Namespace) -> int:
    from bike_bag.bagfile import BagError
    from bike_bag.salvage import salvage

    try:
        report = salvage(args.input, args.output, overwrite=args.overwrite)
    except (BagError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(report.summary())
    return 0 if report.messages > 0 else 1


def register(subparsers) -> None:
    rec = subparsers.add_parser(
        "record", help="record every topic of the graph to MCAP (the recorder node)",
        description="Record the graph's topics (found at run time, late joiners too) to one "
        "MCAP file; Ctrl-C or SIGTERM finishes the file.")
    rec.add_argument("--output", "-o", metavar="FILE",
                     help="MCAP file (default runs/<timestamp>/run.mcap)")
    rec.add_argument("--topics", metavar="REGEX", help="record only topics matching REGEX")
    rec.add_argument("--exclude", metavar="REGEX", help="skip topics matching REGEX")
    rec.add_argument("--chunk-seconds", type=float, metavar="S",
                     help="close a chunk at least every S seconds (default 1)")
    rec.add_argument("--fsync-seconds", type=float, metavar="S",
                     help="fsync a closed chunk to the disk within S seconds; 0: only at the "
                     "end (default 1)")
    rec.add_argument("--poll-period", type=float, metavar="S",
                     help="graph polling period (default 0.2)")
    rec.add_argument("--compression", choices=("zstd", "lz4", "none"))
    rec.add_argument("--overwrite", action="store_true", help="replace an existing FILE")
    rec.set_defaults(func=_cmd_record)

    from bike_bag.replayer_node import add_arguments

    rep = subparsers.add_parser(
        "replay", help="publish a recording with its original timing (the replayer)",
        description="Publish an MCAP recording's messages with their recorded timing and QoS.")
    add_arguments(rep)
    rep.set_defaults(func=_cmd_replay)

    bag = subparsers.add_parser("bag", help="inspect and repair MCAP recordings")
    bag_sub = bag.add_subparsers(dest="bag_command", metavar="BAGCOMMAND")
    inf = bag_sub.add_parser("info", help="topics, types, counts, rates and duration")
    inf.add_argument("file")
    inf.set_defaults(func=_cmd_info)
    sal = bag_sub.add_parser(
        "salvage", help="recover the complete chunks of a killed writer's or damaged file",
        description="Read IN record by record, go on past a damaged stretch (a cut or "
        "corrupt chunk) at the next whole chunk, and rewrite every schema, channel and "
        "message read into a finished MCAP file OUT.")
    sal.add_argument("input", metavar="IN")
    sal.add_argument("output", metavar="OUT")
    sal.add_argument("--overwrite", action="store_true", help="replace an existing OUT")
    sal.set_defaults(func=_cmd_salvage)
    bag.set_defaults(func=lambda a: (bag.print_help(), 2)[1])
