"""``bike faults run``: the whole graph with one fault injected at a ride time (docs/safety.md).

A fault is ``KIND[:ARG]``; this module implements

* ``kill:NODE``: SIGKILL of one process of the graph (``mpc_node``, ``estimator_node``,
  ``balance_node``, ``supervisor``) at ride time T, by the orchestrator (by pid);
* ``gnss-loss:SECONDS`` (0 = for good) and ``imu-dropout:SECONDS``: the sim plant stops
  publishing that sensor for that long from ride time T (``plant_node`` parameters
  ``fault_*``; the physics and the ground truth go on).

Ride time is plant time since the launcher released the bike. The plant keeps running (a
fault never stops the physics) until the bike has stopped or fallen, the goal, or 20 s after
the fault. :func:`fault_report` then reads the MCAP and the ground truth into the issue's
JSON (from the salvaged complete records, ``salvaged``, when the file is unfinished; then
``recording_ok`` is false): ``fault``, ``completed``, ``fell``, ``fell_at_speed_mps``,
``stop_distance_m``, ``max_lean_deg`` (after the fault, while faster than 1 m/s), ``modes``
([t since the fault, mode, first reason] at every change of the supervisor's mode) and
``recording_ok``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from bike_common import topics

#: Faults implemented here, and the process names a ``kill`` may name.
KINDS = ("kill", "gnss-loss", "imu-dropout")
KILLABLE = ("mpc_node", "estimator_node", "balance_node", "supervisor")
#: Below this speed [m/s] the bike counts as stopped.
STOPPED_SPEED = 0.1
#: ``max_lean_deg`` is taken while the bike is at least this fast [m/s] (issue 16: "does not
#: fall while faster than 1.0 m/s"; slower, a riderless bike falls when it stops).
RIDING_SPEED = 1.0


class FaultError(ValueError):
    """A fault spec that is not one of :data:`KINDS` with a valid argument."""


@dataclass(frozen=True)
class Fault:
    kind: str
    arg: str = ""

    @property
    def name(self) -> str:
        return f"{self.kind}:{self.arg}" if self.arg else self.kind

    @property
    def seconds(self) -> float:
        return float(self.arg)


def parse_fault(text: str) -> Fault:
    """``kill:mpc_node``, ``gnss-loss:10``, ``imu-dropout:0.1`` -> :class:`Fault`."""
    kind, _, arg = str(text).strip().partition(":")
    if kind not in KINDS:
        raise FaultError(f"fault {text!r}: kind must be one of {KINDS} (others of issue 16 "
                         "are not implemented)")
    if kind == "kill":
        if arg not in KILLABLE:
            raise FaultError(f"fault {text!r}: kill:NODE with NODE one of {KILLABLE}")
        return Fault(kind, arg)
    try:
        secs = float(arg)
    except ValueError:
        raise FaultError(f"fault {text!r}: {kind}:SECONDS with a number") from None
    if not (math.isfinite(secs) and secs >= 0.0):
        raise FaultError(f"fault {text!r}: SECONDS must be >= 0 (0: for good)")
    if kind == "imu-dropout" and secs == 0.0:
        raise FaultError(f"fault {text!r}: an IMU dropout needs a duration > 0")
    return Fault(kind, arg)


def plant_params(fault: Fault, at: float) -> dict:
    """The ``plant_node`` parameters that inject a sensor fault (empty for a kill)."""
    if fault.kind == "gnss-loss":
        return {"fault_gnss_loss_at_s": float(at), "fault_gnss_loss_s": fault.seconds}
    if fault.kind == "imu-dropout":
        return {"fault_imu_dropout_at_s": float(at), "fault_imu_dropout_s": fault.seconds}
    return {}


def run_fault(fault: Fault, at: float, track: str = "short", speed_kmh: float = 14.0,
              seed: int = 0, out_dir=None, plant: str = "sim", window_s: float = 20.0,
              progress=None) -> dict:
    """Run the graph with ``fault`` at ride time ``at`` and return :func:`fault_report`."""
    from bike_bringup.graph import RunConfig, run_graph

    if plant != "sim" and fault.kind != "kill":
        raise FaultError(f"{fault.name} is injected by the sim plant: use --plant sim")
    cfg = RunConfig(track=track, speed_kmh=speed_kmh, seed=seed, out_dir=out_dir, plant=plant,
                    progress=progress, fault_at_s=float(at),
                    fault_kill=fault.arg if fault.kind == "kill" else None,
                    fault_window_s=window_s,
                    node_params={"plant": plant_params(fault, at)} if plant == "sim" else {})
    result = run_graph(cfg)
    rep = fault_report(result.mcap, fault, at)
    rep["reason"] = result.reason
    rep["exit_codes"] = result.exit_codes
    rep["out_dir"] = str(result.out_dir)
    return rep


def fault_report(mcap_path: str | Path, fault: Fault, at: float) -> dict:
    """The issue's figures from the MCAP alone (see the module docstring)."""
    out = {"fault": fault.name, "at_s": at, "completed": False, "fell": False,
           "fell_at_speed_mps": None, "stop_distance_m": None, "max_lean_deg": None,
           "modes": [], "recording_ok": False}
    try:
        data = _read(mcap_path)
        out["recording_ok"] = True
    except Exception as exc:  # noqa: BLE001 - an unreadable recording is a result here
        out["recording_error"] = repr(exc)
        # what was written is still readable: the complete records (bike_bag.salvage)
        try:
            from bike_bag.salvage import salvage

            fixed = Path(mcap_path).with_suffix(".salvaged.mcap")
            salvage(mcap_path, fixed, overwrite=True)
            data = _read(fixed)
            out["salvaged"] = str(fixed)
        except Exception as exc2:  # noqa: BLE001
            out["salvage_error"] = repr(exc2)
            return out
    out["completed"] = data["goal"]
    out["truth_from"] = data.get("truth_from", topics.GROUND_TRUTH)
    # plant time -> stamp offset, and the release: from /bike/plant/status
    if data["release"] is None:
        return out
    stamp_of_fault = data["release"][1] + at
    truth = [r for r in data["truth"] if r[0] >= stamp_of_fault]
    dist, prev, max_lean = 0.0, None, None
    for _t, x, y, v, phi, fallen in truth:
        if prev is not None:
            dist += math.hypot(x - prev[0], y - prev[1])
        prev = (x, y)
        if fallen:
            out["fell"] = True
            out["fell_at_speed_mps"] = round(v, 3)
            out["stop_distance_m"] = out["stop_distance_m"] or round(dist, 2)
            break
        if abs(v) >= RIDING_SPEED:   # the lean of a bike too slow to balance is its fall
            max_lean = abs(phi) if max_lean is None else max(max_lean, abs(phi))
        if abs(v) < STOPPED_SPEED and out["stop_distance_m"] is None:
            out["stop_distance_m"] = round(dist, 2)
    out["max_lean_deg"] = round(math.degrees(max_lean), 2) if max_lean is not None else None
    out["modes"] = [[round(t - stamp_of_fault, 2), mode, reason]
                    for t, mode, reason in data["modes"]]
    return out


def _read(mcap_path) -> dict:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    def st(stamp):
        return stamp.sec + stamp.nanosec * 1e-9

    d = {"truth": [], "estimate": [], "modes": [], "goal": False, "release": None}
    last_mode = None
    with open(mcap_path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _s, channel, _m, m in reader.iter_decoded_messages():
            topic = channel.topic
            if topic == topics.GROUND_TRUTH:
                d["truth"].append((st(m.header.stamp), m.x, m.y, m.v, m.phi, m.fallen))
            elif topic == topics.STATE and m.valid:
                d["estimate"].append((st(m.header.stamp), m.x, m.y, m.v, m.phi, m.fallen))
            elif topic == topics.SUPERVISOR_STATUS and m.mode_name != last_mode:
                last_mode = m.mode_name
                d["modes"].append((st(m.header.stamp), m.mode_name,
                                   m.reasons[0] if m.reasons else ""))
            elif topic == topics.MPC_STATUS and m.status == 3:   # STATUS_GOAL
                d["goal"] = True
            elif (topic == topics.PLANT_STATUS and d["release"] is None and not m.held
                  and m.commands_received > 0):
                # (plant time, stamp) of the release; the stamp is the plant clock
                d["release"] = (m.sim_time, st(m.header.stamp) - m.sim_time)
    if not d["truth"]:   # the CAN path: the ground truth is inside the ECU
        d["truth"], d["truth_from"] = d["estimate"], topics.STATE
    d["truth"].sort()
    d["modes"].sort()
    if d["release"] is not None:
        # release in stamp time: stamp of plant time 0 + plant time of the release
        t_rel, offset = d["release"]
        d["release"] = (t_rel, offset + t_rel)
    return d
