"""Command-line options shared by ``bike can`` (:mod:`bike_can_bridge.cli`), the virtual ECU's
console script (:mod:`bike_can_bridge.ecu`) and the CAN server's ``--ecu`` (argparse only)."""

from __future__ import annotations

import argparse


def bus_arguments(p: argparse.ArgumentParser, default_interface: str = "socketcan",
                  default_channel: str = "can0") -> None:
    p.add_argument("--interface", default=default_interface,
                   help="python-can interface: socketcan, remote, virtual")
    p.add_argument("--channel", default=default_channel,
                   help="can0, ws://127.0.0.1:PORT/ (remote) or a virtual channel name")
    p.add_argument("--bitrate", type=int, default=500000)


def ecu_arguments(p: argparse.ArgumentParser) -> None:
    """Options of the virtual ECU (``virtual_ecu`` and ``bike can ecu``)."""
    bus_arguments(p, "virtual", "bike")
    p.add_argument("--track", default="short", help="start pose from this track ('' = origin)")
    p.add_argument("--speed-kmh", type=float, default=14.0, help="launch speed [km/h]")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-disturbance", action="store_true", help="no Sec. V-A disturbance")
    p.add_argument("--min-hold", type=float, default=1.0, help="launch rig hold [s]")
    p.add_argument("--duration", type=float, default=None, help="stop after this many s")
    p.add_argument("--plant-model", choices=("pointmass", "whipple"), default="whipple",
                   help="the simulated bike: whipple (the Carvallo-Whipple multibody bicycle, "
                   "docs/whipple.md; default) or pointmass (Eq. 5-7)")
    p.add_argument("--whipple-params", default="paper", metavar="paper|benchmark|FILE",
                   help="Whipple parameter set (default paper)")
    p.add_argument("--mu", type=float, default=0.7,
                   help="tyre-road friction coefficient of the Whipple plant (default 0.7)")
    p.add_argument("--tyre", default="adams", help="the Whipple plant's tyres: adams, magic "
                   "or rigid (bike_model.whipple)")
    p.add_argument("--steer", default="motor", help="the Whipple plant's steer actuator: "
                   "motor or ideal")
    p.add_argument("--truth-perturb", type=float, default=0.0, metavar="F",
                   help="the simulated bike drawn within +-F of --whipple-params with --seed")
    p.add_argument("--fault", type=ecu_fault, action="append", default=[],
                   metavar="NAME:AT[:SECONDS]",
                   help="inject a fault at ride time AT [s] (since the launch rig's "
                   f"release) for SECONDS (default: for good); NAME one of {ECU_FAULTS}; "
                   "repeatable (bike faults run)")
    p.add_argument("--lockstep", action="store_true",
                   help="stepped by the bridge's SIM_STEP frames instead of the wall clock "
                   "(bike run --plant can --lockstep)")


#: fault names of the virtual ECU (VirtualEcu, docs/safety.md)
ECU_FAULTS = ("bus-off", "silent", "imu-dropout", "gnss-loss")


def ecu_fault(text: str):
    """``NAME:AT[:SECONDS]`` -> (name, FaultWindow); argparse.ArgumentTypeError otherwise."""
    from bike_common.fault_windows import FaultWindow

    name, _, rest = text.partition(":")
    at, _, dur = rest.partition(":")
    try:
        if name not in ECU_FAULTS:
            raise ValueError(f"NAME one of {ECU_FAULTS}")
        w = FaultWindow(float(at), float(dur) if dur else 0.0)
        if w.at < 0.0:
            raise ValueError("AT >= 0")
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"--fault {text!r}: NAME:AT[:SECONDS], {exc}") \
            from None
    return name, w


def sim_options(a: argparse.Namespace) -> dict:
    """The plant-model keywords of ``VirtualEcu.make_sim`` from parsed ECU options."""
    return {"plant_model": a.plant_model, "whipple_params": a.whipple_params, "mu": a.mu,
            "tyre": a.tyre, "steer": a.steer, "truth_perturb": a.truth_perturb}
