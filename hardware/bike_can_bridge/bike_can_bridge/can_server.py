"""The python-can-remote server of the CAN plant, optionally with the virtual ECU inside it
(``python -m bike_can_bridge.can_server -p PORT [--ecu VIRTUAL_ECU_OPTIONS...]``, no rclpy).

The server serves python-can's ``virtual`` bus ``channel`` on ``host:port`` (default
127.0.0.1 only); every websocket client gets its own virtual Bus on that channel in this
process. With ``--ecu`` the virtual ECU (:class:`bike_can_bridge.ecu.VirtualEcu`, the same
firmware as the ``virtual_ecu`` process, the options after ``--ecu`` are ``virtual_ecu``'s
minus the bus ones) runs as a thread of this process directly on that in-process virtual bus:
a frame between the ECU and the bridge then takes one websocket hop and one process wake-up
instead of two of each (ECU process -> server -> bridge), which is what the emulated wire on
the shared machine added over the sim plant node's DDS hop.

SIGINT / SIGTERM exit at once with code 0 (the server's own KeyboardInterrupt handling does
not always get out of ``serve_forever``; the bus is a loopback test bus with nothing to
flush); with the ECU inside, its loop is stopped first and ``virtual_ecu summary {json}`` is
printed, as the ``virtual_ecu`` process does.
"""

from __future__ import annotations

import argparse
import json
import logging
import os
import signal
import sys
import threading

__all__ = ["main", "GIL_SWITCH_INTERVAL_S"]

#: ``sys.setswitchinterval`` of the server process. CPython's default (5 ms) lets a thread that
#: computes (the ECU integrating its plant, the websocket encoders) hold the GIL that long
#: while a server thread with a frame to forward waits; the hops here take ~0.1 ms each.
GIL_SWITCH_INTERVAL_S = 0.0005


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m bike_can_bridge.can_server",
                                description=__doc__.splitlines()[0])
    p.add_argument("-H", "--host", default="127.0.0.1", help="listen address (loopback)")
    p.add_argument("-p", "--port", type=int, required=True)
    p.add_argument("-c", "--channel", default="bike", help="python-can virtual channel")
    p.add_argument("--switch-interval", type=float, default=GIL_SWITCH_INTERVAL_S,
                   help="sys.setswitchinterval of this process [s]")
    p.add_argument("--ecu", nargs=argparse.REMAINDER, default=None,
                   help="run the virtual ECU in this process; the rest of the command line "
                        "are its options (--track, --speed-kmh, --seed, --no-disturbance, "
                        "--min-hold)")
    return p


def make_ecu(channel: str, ecu_options: list[str]):
    """The VirtualEcu on the in-process virtual bus ``channel`` (sender timestamps kept)."""
    from bike_model.units import kmh_to_ms

    from .args import ecu_arguments, sim_options
    from .ecu import VirtualEcu
    from .protocol import open_bus

    ep = argparse.ArgumentParser(prog="--ecu")
    ecu_arguments(ep)
    a = ep.parse_args(ecu_options)
    bus = open_bus("virtual", channel, a.bitrate)
    sim = VirtualEcu.make_sim(track=a.track or None, speed=kmh_to_ms(a.speed_kmh),
                              seed=a.seed, disturbance=not a.no_disturbance,
                              min_hold_s=a.min_hold, **sim_options(a))
    print(f"virtual_ecu: in the server on virtual {channel}, track '{a.track}', "
          f"{a.speed_kmh:.1f} km/h, seed {a.seed}, plant {a.plant_model}", flush=True)
    return VirtualEcu(bus, sim, verbose=True, faults=dict(a.fault), wait_for_bridge=True,
                      lockstep=a.lockstep), a


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    from bike_common.realtime import RealtimeError, apply_realtime

    try:
        sched = apply_realtime()
    except RealtimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"can_server: {sched}", flush=True)
    sys.setswitchinterval(args.switch_interval)
    logging.basicConfig(format="%(asctime)-15s %(message)s", level=logging.INFO)
    from can_remote.server import RemoteServer

    ecu = None
    ecu_thread = None
    if args.ecu is not None:
        ecu, ecu_args = make_ecu(args.channel, list(args.ecu))
    lock = threading.Lock()

    def _bye(signum, frame):  # noqa: ARG001
        if not lock.acquire(blocking=False):
            return
        if ecu is not None:
            ecu._stop.set()
            if ecu_thread is not None:
                ecu_thread.join(timeout=2.0)
            # one write, newline included: print writes the text and its end separately, and
            # a server thread logging in between split the line (seen in a CI run)
            sys.stdout.write("virtual_ecu summary " + json.dumps(ecu.summary()) + "\n")
            sys.stdout.flush()
        sys.stdout.flush()
        os._exit(0)

    signal.signal(signal.SIGINT, _bye)
    signal.signal(signal.SIGTERM, _bye)
    server = RemoteServer(args.host, args.port, bustype="virtual", channel=args.channel)
    if ecu is not None:
        duration = ecu_args.duration
        ecu_thread = threading.Thread(target=ecu.run, kwargs={"duration": duration},
                                      name="virtual-ecu", daemon=True)
        ecu_thread.start()
    server.serve_forever()
    return 0


if __name__ == "__main__":
    sys.exit(main())
