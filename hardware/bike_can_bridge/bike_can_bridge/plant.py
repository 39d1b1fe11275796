"""The CAN plant side as processes: a python-can-remote server on 127.0.0.1, the virtual ECU and
the bridge node, all connected through the server's in-process virtual bus (no rclpy import).

Only loopback: the server is started with ``-H 127.0.0.1`` (its default would be 0.0.0.0) and
every client connects to ``ws://127.0.0.1:PORT/``. Never udp_multicast.
"""

from __future__ import annotations

import os
import socket
import sys
import time
from dataclasses import dataclass

__all__ = ["CanPlant", "free_port", "server_argv", "wait_for_port", "start_server",
           "start_can_plant", "ecu_options", "ecu_argv", "bridge_argv", "remote_url"]


#: SCHED_FIFO priorities (``$BIKE_RT_PRIORITY``, bike_common.realtime) of the CAN side when
#: ``start_can_plant(realtime=True)``: the processes that emulate hardware (the python-can-remote
#: server = the wire, the virtual ECU = the bike's microcontrollers) above the bridge, as the
#: sim plant is above the graph's nodes (bike_bringup.graph.RT_PRIORITIES). On the bike they do not
#: share the computer's CPU; here a waiting ECU or server adds scheduling delay to every frame in
#: both directions (measured p99 of the IMU frame age at the bridge 18 ms at nice 0, 9.5 ms at
#: nice -10, which this replaces). Refused without the privilege: normal scheduling, said on
#: stderr.
EMULATION_RT_PRIORITY = 30
BRIDGE_RT_PRIORITY = 25


def _rt_env(env: dict | None, prio: int | None, procs=None) -> dict:
    """``env`` (None: the ProcessGroup's env, else this process's) with ``prio`` as
    ``$BIKE_RT_PRIORITY`` (None: normal scheduling)."""
    from bike_common.realtime import env_with_priority

    return env_with_priority(env if env is not None else getattr(procs, "env", None), prio)


#: Where start_can_plant runs the virtual ECU by default: True = as a thread of the
#: python-can-remote server process (one websocket hop and process wake-up less each way),
#: False = its own ``virtual_ecu`` process. In the server it measured better in the tails
#: (graph rides, short track 14 km/h, seed 1, shared 2-core machine, 8 rides vs 3: ECU
#: ``imu_send_lag`` p50 0.56-0.70 vs 0.73-0.95 ms, median p99 5.8 vs 9.4 ms,
#: ``steer_cmd_transport`` median p99 6.8 vs 10.6 ms; p50 of the transport and of the
#: bridge's ``imu_frame_age_at_rx`` unchanged at ~1 ms / ~2.5-3.3 ms; hardware/README.md).
ECU_IN_SERVER_DEFAULT = True


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that was free on ``host`` a moment ago."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def remote_url(port: int, host: str = "127.0.0.1") -> str:
    """python-can-remote channel of the server (``can.Bus(interface="remote", channel=...)``)."""
    return f"ws://{host}:{port}/"


#: ``python -m can_remote`` that exits at once (code 0) on SIGINT / SIGTERM. The server's own
#: KeyboardInterrupt handling does not always get out of ``serve_forever`` (seen at the end of
#: graph rides: no "Closing server", SIGKILLed 10 s later, exit -9); the bus it serves is a
#: loopback test bus with nothing to flush.
_SERVER_BOOT = (
    "import os, runpy, signal\n"
    "from bike_common.realtime import apply_realtime\n"
    "apply_realtime()\n"
    "def _bye(signum, frame):\n"
    "    os._exit(0)\n"
    "signal.signal(signal.SIGINT, _bye)\n"
    "signal.signal(signal.SIGTERM, _bye)\n"
    "runpy.run_module('can_remote', run_name='__main__', alter_sys=True)\n"
)


def server_argv(port: int, channel: str = "bike", host: str = "127.0.0.1",
                ecu: list[str] | None = None) -> list[str]:
    """The python-can-remote server (prompt exit on SIGINT/SIGTERM) serving python-can's
    ``virtual`` bus ``channel`` on ``host:port`` (every client gets its own virtual Bus on that
    channel in the server).

    ``ecu=None``: plain ``python -m can_remote``. ``ecu=[options]``:
    ``python -m bike_can_bridge.can_server ... --ecu options`` runs the virtual ECU as a thread
    of the server on its in-process virtual bus (``options`` as :func:`ecu_options`)."""
    if ecu is None:
        return [sys.executable, "-c", _SERVER_BOOT, "-i", "virtual", "-c", channel, "-H",
                host, "-p", str(port)]
    return [sys.executable, "-m", "bike_can_bridge.can_server", "-c", channel, "-H", host,
            "-p", str(port), "--ecu", *ecu]


def wait_for_port(port: int, host: str = "127.0.0.1", timeout: float = 10.0,
                  proc=None) -> bool:
    """True once ``host:port`` accepts TCP connections (False on timeout or if ``proc``
    died)."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc is not None and not proc.alive():
            return False
        try:
            with socket.create_connection((host, port), timeout=0.2):
                return True
        except OSError:
            time.sleep(0.05)
    return False


def start_server(procs, env: dict | None = None, port: int | None = None,
                 channel: str = "bike", name: str = "can_server", attempts: int = 3,
                 ecu: list[str] | None = None, rt_priority: int | None = None):
    """Start the server in ``procs`` (a ProcessGroup) and wait until it listens (``ecu``: the
    in-server virtual ECU's options, see :func:`server_argv`; ``rt_priority``: its SCHED_FIFO
    priority, None for normal scheduling).

    Returns ``(NodeProcess, port)``; retries on another port if the chosen one was taken.
    """
    last = None
    for _ in range(attempts):
        p = port or free_port()
        proc = procs.start(name, server_argv(p, channel, ecu=ecu),
                           env=_rt_env(env, rt_priority, procs))
        if wait_for_port(p, proc=proc):
            return proc, p
        proc.stop(timeout=2.0)
        last = p
        port = None
    raise RuntimeError(f"python-can-remote server did not start (last port {last})")


def ecu_options(track: str = "short", speed_kmh: float = 14.0, seed: int = 0,
                disturbance: bool = True, min_hold_s: float = 1.0,
                extra: list[str] | None = None) -> list[str]:
    """The virtual ECU's plant options (no bus options)."""
    argv = ["--track", track, "--speed-kmh", f"{speed_kmh:g}", "--seed", str(seed),
            "--min-hold", f"{min_hold_s:g}"]
    if not disturbance:
        argv.append("--no-disturbance")
    return argv + list(extra or [])


def ecu_argv(url: str, track: str = "short", speed_kmh: float = 14.0, seed: int = 0,
             disturbance: bool = True, min_hold_s: float = 1.0,
             extra: list[str] | None = None) -> list[str]:
    """The ``virtual_ecu`` process on the server ``url``."""
    from bike_common.rosenv import executable

    return [str(executable("bike_can_bridge", "virtual_ecu")), "--interface", "remote",
            "--channel", url, *ecu_options(track, speed_kmh, seed, disturbance, min_hold_s,
                                           extra)]


def bridge_argv(url: str, params: dict | None = None) -> list[str]:
    from bike_common.rosenv import executable

    p = {"autostart": True, "interface": "remote", "channel": url}
    p.update(params or {})
    argv = [str(executable("bike_can_bridge", "can_bridge_node")), "--ros-args"]
    for k, v in p.items():
        v = str(v).lower() if isinstance(v, bool) else v
        argv += ["-p", f"{k}:={v}"]
    return argv


@dataclass
class CanPlant:
    """The processes of the CAN plant side and the bus address."""

    server: object
    ecu: object     #: the ECU process; the server itself when the ECU runs inside it
    bridge: object
    port: int
    url: str
    ecu_in_server: bool = False

    def alive(self) -> bool:
        return self.server.alive() and self.ecu.alive() and self.bridge.alive()


def plant_model_options(plant_model: str = "whipple", whipple_params: str = "paper",
                        mu: float | None = None, tyre: str = "adams", steer: str = "motor",
                        truth_perturb: float = 0.0) -> list[str]:
    """The virtual ECU's plant-model options (the model always: the ECU's own default is the
    Whipple plant)."""
    argv = ["--plant-model", plant_model]
    if truth_perturb:
        argv += ["--truth-perturb", f"{truth_perturb:g}"]
    if plant_model == "pointmass":
        return argv
    argv += ["--whipple-params", str(whipple_params), "--tyre", tyre, "--steer", steer]
    return argv + ([] if mu is None else ["--mu", f"{mu:g}"])


def start_can_plant(procs, env: dict, track: str = "short", speed_kmh: float = 14.0,
                    seed: int = 0, *, disturbance: bool = True, min_hold_s: float = 1.0,
                    plant_model: str = "whipple", whipple_params: str = "paper",
                    mu: float | None = None, tyre: str = "adams", steer: str = "motor",
                    truth_perturb: float = 0.0,
                    bridge_params: dict | None = None, port: int | None = None,
                    channel: str = "bike", prefix: str = "",
                    ecu_in_server: bool | None = None, realtime: bool = True,
                    ecu_faults: list[str] | None = None, lockstep: bool = False) -> CanPlant:
    """Start the CAN plant side in ``procs``: the python-can-remote server (127.0.0.1), the
    virtual ECU (plant + sensors + motor driver, started at ``track``'s start pose rolling at
    ``speed_kmh``, ``seed`` for disturbance and sensor noise) and ``can_bridge_node``
    (autostart, ``interface:=remote``) with ``env`` (the DDS environment).

    The bridge then publishes /bike/imu, /bike/joint_states, /bike/gnss like ``plant_node``
    and takes /bike/cmd/steer_rate and /bike/tracking_cmd. ``bridge_params`` adds ROS
    parameters (e.g. ``{"log_file": "run/can.log", "speed_max": 6.0}``). Every process is
    owned by ``procs`` (stopped and reaped with it). Returns a :class:`CanPlant`.

    ``realtime``: server and ECU at SCHED_FIFO :data:`EMULATION_RT_PRIORITY`, the bridge at
    :data:`BRIDGE_RT_PRIORITY` (where permitted); False: normal scheduling for all three.
    ``plant_model``, ``whipple_params``, ``mu``, ``tyre``, ``steer``, ``truth_perturb``: the
    bike the ECU simulates (:func:`plant_model_options`).

    ``ecu_faults``: the ECU's ``--fault NAME:AT[:SECONDS]`` values (fault injection).

    ``lockstep``: the ECU is stepped by the bridge (``--lockstep``; the bridge needs its
    ``lockstep`` parameter in ``bridge_params``: bike_can_bridge.lockstep_link).

    ``ecu_in_server`` (None: ``$BIKE_CAN_ECU`` = ``server`` / ``process``, default
    :data:`ECU_IN_SERVER_DEFAULT`): the ECU runs as a thread of the server process on the
    server's in-process virtual bus (``bike_can_bridge.can_server --ecu``; its log and
    ``virtual_ecu summary`` are in the server's log, ``CanPlant.ecu`` is the server). Else
    the ECU is its own ``virtual_ecu`` process, a websocket client of the server like the
    bridge: one more websocket hop and process wake-up each way (measured on the shared
    2-core machine, short track at 14 km/h: see hardware/README.md, "timing on the virtual
    bus").
    """
    if ecu_in_server is None:
        mode = os.environ.get("BIKE_CAN_ECU", "").strip().lower()
        if mode not in ("", "server", "process"):
            raise ValueError(f"BIKE_CAN_ECU={mode!r}: want 'server' or 'process'")
        ecu_in_server = ECU_IN_SERVER_DEFAULT if not mode else mode == "server"
    extra = plant_model_options(plant_model, whipple_params, mu, tyre, steer, truth_perturb)
    for f in ecu_faults or ():
        extra += ["--fault", str(f)]
    if lockstep:
        extra.append("--lockstep")
    opts = ecu_options(track, speed_kmh, seed, disturbance, min_hold_s, extra)
    server, port = start_server(procs, env, port=port, channel=channel,
                                name=prefix + "can_server",
                                ecu=opts if ecu_in_server else None,
                                rt_priority=EMULATION_RT_PRIORITY if realtime else None)
    url = remote_url(port)
    if ecu_in_server:
        ecu = server
    else:
        ecu = procs.start(prefix + "virtual_ecu",
                          ecu_argv(url, track, speed_kmh, seed, disturbance, min_hold_s, extra),
                          env=_rt_env(env, EMULATION_RT_PRIORITY if realtime else None, procs))
    bridge = procs.start(prefix + "can_bridge_node", bridge_argv(url, bridge_params),
                         env=_rt_env(env, BRIDGE_RT_PRIORITY if realtime else None, procs))
    return CanPlant(server, ecu, bridge, port, url, ecu_in_server)
