"""``bike faults run``: the whole graph with one fault injected at a ride time (docs/safety.md).

A fault is ``KIND[:ARG]`` (docs/safety.md has the expected outcome of each):

* ``kill:NODE``: SIGKILL of one process of the graph at ride time T, by the orchestrator (by
  pid): ``mpc_node``, ``estimator_node``, ``balance_node``, ``supervisor``, ``recorder``, and
  on the CAN path ``can_bridge_node``;
* ``freeze:NODE:SECONDS``: SIGSTOP of that process at T, SIGCONT SECONDS later (a hung node,
  a host stall of one process; wall clock only: a lockstep plant waits for a frozen node);
* ``gnss-loss:SECONDS`` (0 = for good), ``imu-dropout:SECONDS``: the plant stops publishing
  that sensor (the sim plant node; on the CAN path the virtual ECU stops sending its frames);
  sim path only: ``steer-encoder-loss[:SECONDS]``, ``wheel-encoder-loss[:SECONDS]`` (default
  for good): that encoder reads NaN; ``clock-jump:SECONDS`` (either sign): the plant clock,
  every stamp it publishes, steps once (``plant_node`` parameters ``fault_*``; the physics and
  the ground truth go on);
* ``can-bus-off:SECONDS`` and ``ecu-silent`` (CAN path): the virtual ECU neither sends nor
  takes a frame for that long / sends nothing from T on (its ``--fault``; the physics goes on
  inside it);
* ``nan:NODE[:SECONDS]`` (default 0.5 s): that node (``estimator_node``, ``mpc_node``,
  ``balance_node``) publishes NaN in its outputs for SECONDS of its clock from T, as a
  numerical bug would (its ``fault_nan_s`` parameter, which the orchestrator sets at T; the
  node runs with ``fault_injection`` true, which only this sets: bike_common.node.NanFault);
* ``disk-full``: the recorder's file system fills up at T (the orchestrator sets the recorder's
  file size limit, RLIMIT_FSIZE, to the file's size then: every later write fails as on a
  full disk);
* value faults (sim path; bike_sim.value_faults: the samples keep coming, their values are
  wrong): ``imu-stuck:SECONDS`` (the IMU repeats its last values), ``gyro-bias:RAD_S`` (a
  gyro bias step on every axis, for good), ``gnss-jump:M[:SECONDS]`` (the fixes lie M metres
  east: one fix, or for SECONDS), ``gnss-drift:M_S`` (the fixes drift east at M_S, for
  good), ``wheel-encoder-stuck:SECONDS`` (0: for good), ``steer-encoder-offset:RAD`` (for
  good).

``lockstep`` (``bike faults run --lockstep``): on a lockstep graph (docs/graph.md), so the
ride is the same on any host: the faults the sim plant injects itself into its samples
(:data:`LOCKSTEP_FAULTS`), and the kills of :data:`LOCKSTEP_KILLS`, ``disk-full`` and
``nan:NODE``, which the orchestrator injects while the plant holds between two answered ticks
(``lockstep_hold_at_s``); the plant then goes on without the killed node (``lockstep_drop``,
bike_common.lockstep). On the CAN path (``--plant can --lockstep``: the bridge steps the
lockstep virtual ECU) the ECU's own faults of :data:`CAN_LOCKSTEP_FAULTS`. A kill of balance
(every tick waits for its command), a frozen process, a clock step, a kill on the CAN path
and a silent ECU need the wall clock (a clock step would move the lockstep graph's own
clock) and are refused with that reason.

Ride time is plant time since the launcher released the bike. The plant keeps running (a
fault never stops the physics) until the bike has stopped or fallen, the goal, or 20 s after
the fault. :func:`fault_report` then reads the MCAP and the ground truth into the issue's
JSON (from the salvaged complete records, ``salvaged``, when the file is unfinished; then
``recording_ok`` is false): ``fault``, ``completed``, ``fell``, ``fell_at_speed_mps``,
``fell_after_stop`` (the stop came first), ``stop_distance_m``, ``max_lean_deg`` (after the
fault, while riding forward at 1 m/s or more), ``modes`` ([t since the fault, mode, first
reason] at every change of the supervisor's mode) and ``recording_ok``.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from bike_common import topics

#: Fault kinds, and the plant (``--plant``) each needs (None: either).
KINDS = {"kill": None, "freeze": None, "gnss-loss": None, "imu-dropout": None,
         "steer-encoder-loss": "sim", "wheel-encoder-loss": "sim", "clock-jump": "sim",
         "can-bus-off": "can", "ecu-silent": "can", "disk-full": None,
         "imu-stuck": "sim", "gyro-bias": "sim", "gnss-jump": "sim", "gnss-drift": "sim",
         "wheel-encoder-stuck": "sim", "steer-encoder-offset": "sim", "nan": None}
#: the value faults: kind -> (plant_node parameter prefix, what the number is, its bound)
VALUE_FAULTS = {"imu-stuck": ("fault_imu_stuck", "SECONDS", 1e6),
                "gyro-bias": ("fault_gyro_step", "RAD_S", 1.0),
                "gnss-jump": ("fault_gnss_jump", "M", 1e4),
                "gnss-drift": ("fault_gnss_drift", "M_S", 100.0),
                "wheel-encoder-stuck": ("fault_wheel_stuck", "SECONDS", 1e6),
                "steer-encoder-offset": ("fault_steer_offset", "RAD", 1.0)}
#: gnss-jump without SECONDS: one fix (a window just shorter than the 10 Hz GNSS period)
ONE_FIX_S = 0.099
#: The process names a ``kill`` may name, and the plant a kill needs.
KILLABLE = {"mpc_node": None, "estimator_node": None, "balance_node": None,
            "supervisor": None, "recorder": None, "can_bridge_node": "can"}
#: Faults of the recording itself: the ride's outcome comes from the orchestrator's own
#: subscriptions (the recording ends at the fault), the recording is checked up to the fault.
RECORDING_FAULTS = ("kill:recorder", "disk-full")
#: The faults a lockstep ride can take: those the sim plant injects into its own samples.
#: (A clock step is not one: it would step the lockstep graph's own clock, /clock.)
LOCKSTEP_FAULTS = ("gnss-loss", "imu-dropout", "steer-encoder-loss", "wheel-encoder-loss",
                   *VALUE_FAULTS)
#: The faults a lockstep ride on the CAN path can take: the virtual ECU's sensor faults, on
#: plant time. Not a kill (the bridge holds no process back), nor a silent ECU or a bus-off:
#: with every frame gone the graph's nodes, which answer samples in lockstep, fall silent too,
#: so the supervisor's wall-clock timer that stops the ride in real time has nothing to run on
#: (measured, ``bike faults run --fault can-bus-off:0.2 --at 2 --plant can --lockstep``: no
#: mode change at all, only the bridge's own STOPPING; docs/can.md).
CAN_LOCKSTEP_FAULTS = ("gnss-loss", "imu-dropout")
#: The kills a lockstep ride can take: of the nodes no tick needs (bike_common.lockstep.DROPPABLE).
LOCKSTEP_KILLS = ("mpc_node", "supervisor", "recorder", "estimator_node")
#: The nodes ``nan:NODE`` takes (bike_common.node.NanFault), and its default window [s]
NAN_NODES = ("estimator_node", "mpc_node", "balance_node")
NAN_DEFAULT_S = 0.5
#: The longest freeze:NODE:SECONDS [s] (a ride's fault window is 20 s)
MAX_FREEZE_S = 60.0
#: Below this speed [m/s] the bike counts as stopped.
STOPPED_SPEED = 0.1
#: ``max_lean_deg`` is taken while the bike is at least this fast [m/s] (issue 16: "does not
#: fall while faster than 1.0 m/s"; slower, a riderless bike falls when it stops).
RIDING_SPEED = 1.0
#: A recording cut by a fault of its own is complete enough when its last sample is at most
#: this much [s] before the fault: one chunk period (1 s) plus the chunk timer's slack.
RECORDED_UNTIL_S = 1.5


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
    """``kill:mpc_node``, ``gnss-loss:10``, ``clock-jump:-5``, ``disk-full`` -> :class:`Fault`."""
    kind, _, arg = str(text).strip().partition(":")
    if kind not in KINDS:
        raise FaultError(f"fault {text!r}: kind must be one of {', '.join(KINDS)}")
    if kind == "kill":
        if arg not in KILLABLE:
            raise FaultError(f"fault {text!r}: kill:NODE with NODE one of "
                             f"{', '.join(KILLABLE)}")
        return Fault(kind, arg)
    if kind == "freeze":
        node, _, secs = arg.partition(":")
        try:
            v = float(secs)
        except ValueError:
            v = math.nan
        if node not in KILLABLE or not (math.isfinite(v) and 0.0 < v <= MAX_FREEZE_S):
            raise FaultError(f"fault {text!r}: freeze:NODE:SECONDS with NODE one of "
                             f"{', '.join(KILLABLE)} and 0 < SECONDS <= {MAX_FREEZE_S:g}")
        return Fault(kind, arg)
    if kind == "nan":
        node, _, secs = arg.partition(":")
        try:
            v = float(secs) if secs else NAN_DEFAULT_S
        except ValueError:
            v = math.nan
        from bike_common.node import MAX_NAN_FAULT_S

        if node not in NAN_NODES or not (math.isfinite(v) and 0.0 < v <= MAX_NAN_FAULT_S):
            raise FaultError(f"fault {text!r}: nan:NODE[:SECONDS] with NODE one of "
                             f"{', '.join(NAN_NODES)} and 0 < SECONDS <= "
                             f"{MAX_NAN_FAULT_S:g} (default {NAN_DEFAULT_S:g})")
        return Fault(kind, f"{node}:{v:g}")
    if kind in ("ecu-silent", "disk-full"):
        if arg:
            raise FaultError(f"fault {text!r}: {kind} takes no argument")
        return Fault(kind)
    if kind in ("steer-encoder-loss", "wheel-encoder-loss") and not arg:
        return Fault(kind, "0")
    if kind in VALUE_FAULTS:
        return _parse_value_fault(text, kind, arg)
    try:
        secs = float(arg)
    except ValueError:
        raise FaultError(f"fault {text!r}: {kind}:SECONDS with a number") from None
    if kind == "clock-jump":
        if not (math.isfinite(secs) and secs != 0.0 and abs(secs) <= 1e5):
            raise FaultError(f"fault {text!r}: clock-jump:SECONDS, non-zero (either sign, "
                             "|SECONDS| <= 1e5)")
        return Fault(kind, arg)
    if not (math.isfinite(secs) and secs >= 0.0):
        raise FaultError(f"fault {text!r}: SECONDS must be >= 0 (0: for good)")
    if kind in ("imu-dropout", "can-bus-off") and secs == 0.0:
        raise FaultError(f"fault {text!r}: {kind} needs a duration > 0")
    return Fault(kind, arg)


def _parse_value_fault(text: str, kind: str, arg: str) -> Fault:
    _prefix, what, bound = VALUE_FAULTS[kind]
    parts = arg.split(":") if arg else []
    extra = kind == "gnss-jump"   # M[:SECONDS]
    try:
        if not parts or len(parts) > (2 if extra else 1):
            raise ValueError
        nums = [float(x) for x in parts]
    except ValueError:
        form = f"{kind}:{what}" + ("[:SECONDS]" if extra else "")
        raise FaultError(f"fault {text!r}: {form} with a number") from None
    v = nums[0]
    if what == "SECONDS":
        ok = math.isfinite(v) and 0.0 <= v <= bound and (v > 0 or kind != "imu-stuck")
        rule = f"SECONDS in {'(0' if kind == 'imu-stuck' else '[0'}, {bound:g}]"
    else:
        ok = math.isfinite(v) and v != 0.0 and abs(v) <= bound
        rule = f"{what} non-zero, |{what}| <= {bound:g}"
    if extra and len(nums) == 2 and not (math.isfinite(nums[1]) and nums[1] >= 0.0):
        ok, rule = False, "SECONDS >= 0"
    if not ok:
        raise FaultError(f"fault {text!r}: {rule}")
    return Fault(kind, arg)


def _value_params(fault: Fault, at: float) -> dict:
    """The plant_node parameters of a value fault."""
    prefix, what, _bound = VALUE_FAULTS[fault.kind]
    nums = [float(x) for x in fault.arg.split(":")]
    out = {f"{prefix}_at_s": float(at)}
    if what == "SECONDS":
        out[f"{prefix}_s"] = nums[0]
    else:
        unit = {"RAD_S": "rad_s", "M": "m", "M_S": "m_s", "RAD": "rad"}[what]
        out[f"{prefix}_{unit}"] = nums[0]
    if fault.kind == "gnss-jump":
        out[f"{prefix}_s"] = nums[1] if len(nums) == 2 and nums[1] > 0 else ONE_FIX_S
    return out


def lockstep_takes(fault: Fault, plant: str = "sim") -> bool:
    """True when a lockstep ride can take ``fault`` (see the module docstring)."""
    if plant == "can":
        return fault.kind in CAN_LOCKSTEP_FAULTS
    return (fault.kind in LOCKSTEP_FAULTS or fault.kind in ("disk-full", "nan")
            or (fault.kind == "kill" and fault.arg in LOCKSTEP_KILLS))


def needed_plant(fault: Fault) -> str | None:
    """``sim`` or ``can`` where the fault is injected by that plant only (None: either)."""
    if fault.kind in ("kill", "freeze"):
        return KILLABLE[fault.arg.partition(":")[0]]
    return KINDS[fault.kind]


def nan_target(fault: Fault) -> tuple[str | None, float]:
    """``nan:NODE:SECONDS`` -> (NODE, SECONDS); (None, 0) for the other faults."""
    if fault.kind != "nan":
        return None, 0.0
    node, _, secs = fault.arg.partition(":")
    return node, float(secs)


#: plant_node parameter prefix of each sensor fault
_PLANT_FAULT = {"gnss-loss": "fault_gnss_loss", "imu-dropout": "fault_imu_dropout",
                "steer-encoder-loss": "fault_steer_loss",
                "wheel-encoder-loss": "fault_wheel_loss", "clock-jump": "fault_clock_jump"}


def plant_params(fault: Fault, at: float) -> dict:
    """The ``plant_node`` parameters that inject a sensor fault (empty for the others)."""
    if fault.kind in VALUE_FAULTS:
        return _value_params(fault, at)
    prefix = _PLANT_FAULT.get(fault.kind)
    if prefix is None:
        return {}
    return {f"{prefix}_at_s": float(at), f"{prefix}_s": fault.seconds}


def ecu_faults(fault: Fault, at: float) -> list[str]:
    """The virtual ECU's ``--fault NAME:AT[:SECONDS]`` values (empty for the others)."""
    if fault.kind == "can-bus-off":
        return [f"bus-off:{at:g}:{fault.seconds:g}"]
    if fault.kind == "ecu-silent":
        return [f"silent:{at:g}"]
    if fault.kind in ("imu-dropout", "gnss-loss"):   # SECONDS 0: for good, as on plant_node
        return [f"{fault.kind}:{at:g}" + (f":{fault.seconds:g}" if fault.seconds else "")]
    return []


def run_fault(fault: Fault, at: float, track: str = "short", speed_kmh: float = 14.0,
              seed: int = 0, out_dir=None, plant: str = "sim", window_s: float = 20.0,
              progress=None, plant_model: str = "whipple", whipple_params: str = "paper",
              mu: float | None = None, tyre: str = "adams", steer: str = "motor",
              truth_perturb: float = 0.0, lockstep: bool = False,
              viz: bool = True) -> dict:
    """Run the graph with ``fault`` at ride time ``at`` and return :func:`fault_report`."""
    from bike_bringup.graph import RunConfig, run_graph

    need = needed_plant(fault)
    if need is not None and plant != need:
        raise FaultError(f"{fault.name} is injected on the {need} path: use --plant {need}")
    if lockstep and not lockstep_takes(fault, plant):
        raise FaultError(f"{fault.name} on --plant {plant} needs the wall clock: --lockstep "
                         "takes the sim plant's own sensor faults "
                         f"({', '.join(LOCKSTEP_FAULTS)}), disk-full and kill:NODE of "
                         f"{', '.join(LOCKSTEP_KILLS)}")
    params = plant_params(fault, at)
    nan_node, nan_s = nan_target(fault)
    if lockstep and fault.kind in ("kill", "disk-full", "nan"):   # injected while it holds
        params["lockstep_hold_at_s"] = float(at)
        if fault.kind == "kill":
            params["lockstep_drop"] = fault.arg
    cfg = RunConfig(track=track, speed_kmh=speed_kmh, seed=seed, out_dir=out_dir, plant=plant,
                    plant_model=plant_model, whipple_params=whipple_params, mu=mu,
                    tyre=tyre, steer=steer, truth_perturb=truth_perturb,
                    progress=progress, fault_at_s=float(at),
                    fault_kill=fault.arg if fault.kind == "kill" else None,
                    fault_freeze=fault.arg.partition(":")[0] if fault.kind == "freeze" else None,
                    fault_freeze_s=(float(fault.arg.partition(":")[2])
                                    if fault.kind == "freeze" else 1.0),
                    fault_disk_full=fault.kind == "disk-full",
                    fault_nan=nan_node, fault_nan_s=nan_s,
                    fault_window_s=window_s, ecu_faults=ecu_faults(fault, at),
                    lockstep=lockstep, realtime=not lockstep, viz=viz,
                    node_params={**({"plant": params} if plant == "sim" else {}),
                                 **({nan_node: {"fault_injection": True}} if nan_node
                                    else {})})
    result = run_graph(cfg)
    rep = fault_report(result.mcap, fault, at, live=result.live)
    rep["reason"] = result.reason
    rep["exit_codes"] = result.exit_codes
    rep["out_dir"] = str(result.out_dir)
    if plant == "can":   # the bike is inside the virtual ECU: its own account of the ride
        rep["ecu"] = ecu_summary(Path(result.out_dir) / "logs")
        if rep["ecu"] and rep["ecu"].get("fallen"):
            rep["fell"] = True
        can_log = Path(result.out_dir) / "can.log"
        rep["bridge_stop_ms"] = bridge_stop_ms(can_log) if can_log.exists() else None
    return rep


def bridge_stop_ms(can_log: str | Path) -> dict | None:
    """From the bridge's CAN log (candump, every frame with its bus time stamp): the last
    ENABLED ``STEER_CMD`` the bridge sent before its first drive ``STOP``, and how long after
    it [ms] came the first DISABLED ``STEER_CMD`` (``steer_ms``) and the first ``DRIVE_CMD``
    STOP (``drive_ms``): the issue's "steer and drive stop within 60 ms at the bridge" when
    balance dies. None when the log holds no drive STOP after an enabled steer frame."""
    from bike_can_bridge.canlog import read_log
    from bike_can_bridge.protocol import Codec

    codec = Codec()
    last_enabled = steer_off = None
    for msg in read_log(can_log):
        frame = codec.by_id.get(msg.arbitration_id)
        if frame is None or frame.name not in ("STEER_CMD", "DRIVE_CMD"):
            continue
        try:
            v = codec.decode(msg)
        except Exception:  # noqa: BLE001 - a malformed frame is not a command
            continue
        if frame.name == "STEER_CMD":
            if v["SteerEnable"] == "ENABLED":
                last_enabled, steer_off = msg.timestamp, None
            elif last_enabled is not None and steer_off is None:
                steer_off = msg.timestamp
        elif v["DriveMode"] != "RUN" and last_enabled is not None:
            return {"steer_ms": None if steer_off is None
                    else round((steer_off - last_enabled) * 1e3, 1),
                    "drive_ms": round((msg.timestamp - last_enabled) * 1e3, 1)}
    return None


def ecu_summary(log_dir: Path) -> dict | None:
    """The virtual ECU's exit summary (``virtual_ecu summary {...}``, in the CAN server's log
    when the ECU runs in the server, else in its own): plant time, ``fallen``, its counters."""
    for name in ("can_server.log", "virtual_ecu.log"):
        path = Path(log_dir) / name
        if not path.exists():
            continue
        for line in path.read_text(errors="replace").splitlines():
            if line.startswith("virtual_ecu summary "):
                # the JSON object, whatever another thread wrote after it on the same line
                return json.JSONDecoder().raw_decode(line.split(" ", 2)[2])[0]
    return None


def fault_report(mcap_path: str | Path, fault: Fault, at: float,
                 live: dict | None = None) -> dict:
    """The issue's figures from the MCAP (see the module docstring).

    For a fault of the recording itself (:data:`RECORDING_FAULTS`) the ride's outcome comes
    from ``live`` (the orchestrator's own subscriptions, :class:`bike_bringup.graph.RunResult`)
    and ``recording_ok`` says that what was written is readable (directly or salvaged) and
    reaches to within :data:`RECORDED_UNTIL_S` of the fault (``recorded_until_s``: its last
    ground-truth sample, ride time relative to the fault)."""
    out = {"fault": fault.name, "at_s": at, "completed": False, "fell": False,
           "fell_at_speed_mps": None, "fell_after_stop": None, "stop_distance_m": None,
           "max_lean_deg": None,
           "modes": [], "recording_ok": False}
    data = _recording(mcap_path, out)
    if fault.name in RECORDING_FAULTS:
        rec = data
        data = ride_trace(dict(live)) if live else None
        out["outcome_from"] = "orchestrator"
        out["recording_ok"] = False
        if rec is not None and rec["release"] is not None and rec["truth"]:
            until = rec["truth"][-1][0] - (rec["release"][1] + at)
            out["recorded_until_s"] = round(until, 2)
            out["recording_ok"] = until >= -RECORDED_UNTIL_S
    if data is None:
        return out
    out["completed"] = data["goal"]
    out["truth_from"] = data.get("truth_from", topics.GROUND_TRUTH)
    if data.get("undecodable"):   # counted and left out (bike_bag.reading)
        out["undecodable"] = data["undecodable"]
    # plant time -> stamp offset, and the release: from /bike/plant/status
    if data["release"] is None:
        return out
    stamp_of_fault = data["release"][1] + at
    truth = data["truth"]
    if fault.kind == "clock-jump":   # the plant's stamps stepped: back onto one time line
        truth = unjump(truth, fault.seconds)
    truth = [r for r in truth if r[0] >= stamp_of_fault]
    dist, prev, max_lean = 0.0, None, None
    for _t, x, y, v, phi, fallen in truth:
        if prev is not None:
            dist += math.hypot(x - prev[0], y - prev[1])
        prev = (x, y)
        if fallen:
            out["fell"] = True
            out["fell_at_speed_mps"] = round(v, 3)
            # a stopped riderless bike falls; it may roll as it does (the Whipple plant's
            # rolled back at 1.1 m/s): what counts is whether it had stopped first
            out["fell_after_stop"] = out["stop_distance_m"] is not None
            out["stop_distance_m"] = out["stop_distance_m"] or round(dist, 2)
            break
        # the lean of a bike too slow to balance is its fall; so is the lean of a stopped bike
        # that rolls backwards as it falls (the Whipple plant's, -1.1 m/s)
        if v >= RIDING_SPEED:
            max_lean = abs(phi) if max_lean is None else max(max_lean, abs(phi))
        if abs(v) < STOPPED_SPEED and out["stop_distance_m"] is None:
            out["stop_distance_m"] = round(dist, 2)
    out["max_lean_deg"] = round(math.degrees(max_lean), 2) if max_lean is not None else None
    out["modes"] = [[round(t - stamp_of_fault, 2), mode, reason]
                    for t, mode, reason in data["modes"]]
    # every reason's onset in the statuses, advisory ones too (they change no mode)
    out["reasons"] = [[round(t - stamp_of_fault, 2), r]
                      for t, r in sorted(data.get("reasons", ()))]
    # how well the path was still followed after the fault (MPC status; its stamps are the
    # node clock, as the supervisor's, which the plant clock follows in wall-time mode)
    xt = [abs(e) for t, e in data.get("cross_track", ()) if t >= stamp_of_fault]
    out["cross_track_max_m"] = round(max(xt), 3) if xt else None
    return out


def _recording(mcap_path, out: dict) -> dict | None:
    """:func:`_read` of the file, or of its salvaged complete records (``salvaged``) when the
    file is unfinished; ``recording_ok`` true when the file itself reads."""
    from bike_bag.salvage import readable

    try:   # what was written is readable even unfinished: its complete records
        path, why = readable(mcap_path)
        data = _read(path)
    except Exception as exc:  # noqa: BLE001 - an unreadable recording is a result here
        out["recording_error"] = out["salvage_error"] = str(exc)   # (it says both reasons)
        return None
    if why is None:
        out["recording_ok"] = True
    else:
        out["recording_error"] = why
        out["salvaged"] = str(path)
    return data


def ride_trace(d: dict) -> dict:
    """Sort a ride trace (``truth``, ``estimate``, ``modes`` lists, ``goal``, ``release`` =
    (plant time, stamp of plant time 0)) and make ``release`` (plant time, stamp of the
    release); on the CAN path, with no ground truth, the valid estimate stands in for it."""
    if not d["truth"]:   # the CAN path: the ground truth is inside the ECU
        d["truth"], d["truth_from"] = list(d["estimate"]), topics.STATE
    # (the samples stay in arrival order: their stamps may step, see unjump)
    d["modes"] = sorted(d["modes"])
    d["reasons"] = sorted(d.get("reasons", ()))
    if d["release"] is not None:
        t_rel, offset = d["release"]
        d["release"] = (t_rel, offset + t_rel)
    return d


def unjump(samples: list, step: float) -> list:
    """Samples (stamp first, in arrival order) whose stamps stepped once by ``step`` [s] (a
    clock jump): from the first interval that differs from the one before by more than
    ``|step| / 2`` on, ``step`` is taken off again. Without such an interval, unchanged."""
    out = list(samples)
    for i in range(1, len(out)):
        dt = out[i][0] - out[i - 1][0]
        if abs(dt - step) < abs(step) / 2.0:
            return out[:i] + [(r[0] - step, *r[1:]) for r in out[i:]]
    return out


def _read(mcap_path) -> dict:
    from mcap.reader import make_reader

    from bike_bag.reading import iter_decoded

    def st(stamp):
        return stamp.sec + stamp.nanosec * 1e-9

    d = {"truth": [], "estimate": [], "modes": [], "goal": False, "release": None,
         "cross_track": [], "reasons": []}
    last_mode = None
    last_reasons: set = set()
    skipped: dict[str, int] = {}
    with open(mcap_path, "rb") as f:
        reader = make_reader(f)
        for _s, channel, _m, m in iter_decoded(reader, skipped=skipped):
            topic = channel.topic
            if topic == topics.GROUND_TRUTH:
                d["truth"].append((st(m.header.stamp), m.x, m.y, m.v, m.phi, m.fallen))
            elif topic == topics.STATE and m.valid:
                d["estimate"].append((st(m.header.stamp), m.x, m.y, m.v, m.phi, m.fallen))
            elif topic == topics.SUPERVISOR_STATUS:
                if m.mode_name != last_mode:
                    last_mode = m.mode_name
                    d["modes"].append((st(m.header.stamp), m.mode_name,
                                       m.reasons[0] if m.reasons else ""))
                now_reasons = set(m.reasons)
                for r in sorted(now_reasons - last_reasons):   # each reason's onset
                    d["reasons"].append((st(m.header.stamp), r))
                last_reasons = now_reasons
            elif topic == topics.MPC_STATUS:
                d["goal"] = d["goal"] or m.status == 3   # STATUS_GOAL
                d["cross_track"].append((st(m.header.stamp), m.cross_track_error))
            elif (topic == topics.PLANT_STATUS and d["release"] is None and not m.held
                  and m.commands_received > 0):
                # (plant time, stamp) of the release; the stamp is the plant clock
                d["release"] = (m.sim_time, st(m.header.stamp) - m.sim_time)
    d["undecodable"] = skipped
    return ride_trace(d)
