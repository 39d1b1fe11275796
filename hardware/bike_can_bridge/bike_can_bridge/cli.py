"""``bike can ...``: the virtual ECU, a DBC-decoding dump, log replay, the CAN plant side.

Heavy imports (python-can, cantools, the plant) happen inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

from bike_can_bridge.args import bus_arguments, ecu_arguments


def _one_line(handler):
    """The handler with bad input (an unknown interface or channel, a missing or malformed
    log, an unknown track) answered by one ``error:`` line and exit 2, not a traceback."""
    import functools

    @functools.wraps(handler)
    def run(args) -> int:
        import can

        try:
            return handler(args)
        except (can.CanError, OSError, ValueError) as exc:   # CanInterfaceNotImplemented...
            what = " ".join(str(exc).split())
            if isinstance(exc, can.CanError) and getattr(args, "interface", None):
                what = f"CAN interface {args.interface!r} channel {args.channel!r}: {what}"
            print(f"error: {what}", file=sys.stderr)
            return 2
    return run


def _check_track(args) -> None:
    """An unknown track is refused before a bus or a process is opened (TrackError)."""
    if getattr(args, "track", None):
        from bike_model.track import load_track

        load_track(args.track)


def _cmd_ecu(args) -> int:
    from bike_can_bridge.ecu import run_from_args

    _check_track(args)
    return run_from_args(args)


def _format(codec, msg) -> str:
    from bike_can_bridge.protocol import interpret_error_frame

    ts = f"({msg.timestamp:.6f})"
    if msg.is_error_frame:
        return f"{ts} ERROR FRAME {interpret_error_frame(msg).describe()}"
    m = None if msg.is_extended_id else codec.by_id.get(msg.arbitration_id)
    raw = f"{msg.arbitration_id:03X}#{bytes(msg.data).hex().upper()}"
    if m is None:
        return f"{ts} {raw} unknown"
    try:
        values = codec.decode(msg)
    except ValueError as exc:
        return f"{ts} {raw} {m.name} INVALID: {exc}"
    body = " ".join(f"{k}={v}" if not isinstance(v, float) else f"{k}={v:.6g}"
                    for k, v in values.items())
    return f"{ts} {m.name:16s} {body}"


def _cmd_dump(args) -> int:
    import can

    from bike_can_bridge.protocol import Codec, load_dbc

    codec = Codec(load_dbc(args.dbc or None))
    n = 0
    with can.Bus(interface=args.interface, channel=args.channel, bitrate=args.bitrate) as bus:
        end = None if args.duration is None else time.monotonic() + args.duration
        try:
            while (args.count is None or n < args.count) and (end is None
                                                              or time.monotonic() < end):
                msg = bus.recv(timeout=0.2)
                if msg is None:
                    continue
                n += 1
                if args.only and (msg.is_error_frame or msg.arbitration_id not in {
                        codec.by_name[x].frame_id for x in args.only if x in codec.by_name}):
                    continue
                print(_format(codec, msg), flush=True)
        except KeyboardInterrupt:
            pass
    return 0


def _cmd_replay(args) -> int:
    from bike_can_bridge.canlog import read_log

    if args.decode:
        from bike_can_bridge.bridge_core import BridgeCore

        core = BridgeCore(record=True)
        for msg in read_log(args.log):
            if msg.is_rx:   # the frames the bridge received (its own sent ones are logged too)
                core.on_message_received(msg)
        out = {k: v for k, v in core.counters.items() if v}
        out["samples"] = len(core.samples)
        print(json.dumps(out, indent=1))
        return 0
    import can

    with can.Bus(interface=args.interface, channel=args.channel, bitrate=args.bitrate) as bus:
        msgs = (m for m in read_log(args.log) if m.is_rx)   # the bike's side of the log
        source = msgs if args.no_timing else can.MessageSync(msgs, timestamps=True)
        n = 0
        for msg in source:
            msg.timestamp = 0.0
            bus.send(msg)
            n += 1
    print(f"replayed {n} frames from {args.log}")
    return 0


def _cmd_plant(args) -> int:
    import os

    from bike_can_bridge.plant import start_can_plant
    from bike_common.procs import ProcessGroup
    from bike_common.rosenv import dds_env, pick_domain_id

    _check_track(args)
    domain = int(os.environ.get("ROS_DOMAIN_ID") or pick_domain_id())
    env = dds_env(domain)
    with ProcessGroup(log_dir=args.log_dir) as procs:
        plant = start_can_plant(procs, env, args.track, args.speed_kmh, args.seed)
        print(f"CAN plant on {plant.url}, ROS_DOMAIN_ID={domain}; logs in {args.log_dir}; "
              "Ctrl-C stops", flush=True)
        try:
            while plant.alive():
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    return 0


def _cmd_bench(args) -> int:
    from bike_can_bridge.bench import run_bench

    res = run_bench(frames=args.frames, trials=args.trials)
    print(json.dumps(res, indent=None if args.json else 1))
    return 0


def register(subparsers) -> None:
    can_p = subparsers.add_parser("can", help="CAN bus: virtual ECU, dump, replay, plant side")
    sub = can_p.add_subparsers(dest="can_command", metavar="CMD")
    can_p.set_defaults(func=lambda a: (can_p.print_help(), 2)[1])

    ecu = sub.add_parser("ecu", help="run the virtual bike ECU (plant + driver firmware)")
    ecu_arguments(ecu)
    ecu.set_defaults(func=_one_line(_cmd_ecu))

    dump = sub.add_parser("dump", help="print frames decoded with the DBC")
    bus_arguments(dump)
    dump.add_argument("--count", type=int, default=None, help="stop after N frames")
    dump.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    dump.add_argument("--only", nargs="*", help="only these frame names")
    dump.add_argument("--dbc", default="", help="DBC file (default: the package's)")
    dump.set_defaults(func=_one_line(_cmd_dump))

    rep = sub.add_parser("replay", help="replay a log (.log candump, .asc, .blf) onto a bus, "
                         "or --decode it through the bridge's receive path")
    rep.add_argument("log")
    bus_arguments(rep, "virtual", "bike")
    rep.add_argument("--no-timing", action="store_true", help="as fast as possible")
    rep.add_argument("--decode", action="store_true", help="decode and count, no bus")
    rep.set_defaults(func=_one_line(_cmd_replay))

    plant = sub.add_parser("plant", help="start server + virtual ECU + bridge node (CAN "
                           "plant side of bike run --plant can) until Ctrl-C")
    plant.add_argument("--track", default="short")
    plant.add_argument("--speed-kmh", type=float, default=14.0)
    plant.add_argument("--seed", type=int, default=0)
    plant.add_argument("--log-dir", default="runs/can_plant")
    plant.set_defaults(func=_one_line(_cmd_plant))


def register_bench(bench_subparsers) -> None:
    b = bench_subparsers.add_parser("can", help="CAN receive-path throughput and watchdog "
                                    "latency")
    from bike_common.cli import number_at_least

    b.add_argument("--frames", type=number_at_least(1, int), default=20000,
                   help="frames per throughput trial")
    b.add_argument("--trials", type=number_at_least(1, int), default=20,
                   help="watchdog latency trials")
    b.add_argument("--json", action="store_true")
    b.set_defaults(func=_cmd_bench)


if __name__ == "__main__":  # pragma: no cover
    p = argparse.ArgumentParser(prog="bike")
    register(p.add_subparsers())
    a = p.parse_args()
    sys.exit(a.func(a))
