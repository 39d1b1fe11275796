"""The node graph as separate processes: start, wait until matched, ride, stop (the
orchestrator; the graph's specification is :mod:`bike_bringup.graph_spec`, the evaluation
:mod:`bike_bringup.ride_eval`, the fault injection :mod:`bike_bringup.fault_hooks`; their
public names are importable from here).

This is the launch-free orchestration behind ``bike run`` / ``make run`` and the integration
test: every node is started from its installed executable (``install/<pkg>/lib/<pkg>/<exe>``,
where ``ros2 run`` looks), with the project's DDS environment and one domain id for the run.
The orchestrator watches the graph through a small rclpy monitor node of its own, stops every
process with SIGINT (SIGKILL after a timeout) and reaps it also when something fails, then
reads the MCAP back for the metrics.
"""

from __future__ import annotations

import math
import time
from datetime import datetime
from pathlib import Path

from bike_bringup.fault_hooks import FaultHooks
from bike_bringup.graph_spec import (  # noqa: F401 - the graph's public names, one import away
    CAN_BALANCE_PARAMS,
    GRAPH_BALANCE_PARAMS,
    GRAPH_MPC_PARAMS,
    MATCHES,
    NODE_NAMES,
    RT_PRIORITIES,
    WALL_CLOCK_NODES,
    NodeSpec,
    RunConfig,
    RunResult,
    lockstep_bridge_params,
    node_specs,
    parse_node_param,
    parse_node_param_values,
    parse_node_params,
    setup_param,
    spec_env,
    write_params_file,
)
from bike_bringup.ride_eval import evaluate, readable_recording  # noqa: F401
from bike_common import topics
from bike_common.procs import ProcessGroup
from bike_common.rosenv import dds_env, pick_domain_id, repo_root


class _Monitor:
    """rclpy node of the orchestrator: graph matching and progress (imported lazily)."""

    def __init__(self, with_state: bool = False):
        import rclpy
        from rclpy.node import Node

        from bike_common.executor import make_executor
        from bike_common.node import DEFAULT_QOS
        from bike_msgs.msg import BikeState, MpcStatus, PlantStatus, SupervisorStatus

        self.rclpy = rclpy
        self.context = rclpy.context.Context()
        rclpy.init(context=self.context)
        self.node = Node("bike_run_monitor", context=self.context)
        # the nodes' executor: the ground truth arrives at 100 Hz, and rclpy's own executor
        # spent about a sixth of a core on it in a lockstep ride (docs/graph.md)
        self.executor = make_executor(context=self.context)
        self.executor.add_node(self.node)
        self.mpc: MpcStatus | None = None
        self.plant: PlantStatus | None = None
        self.truth: BikeState | None = None
        self.goal = False
        self.fallen = False
        self.release_t: float | None = None   # plant time of the launcher's release
        self.node.create_subscription(MpcStatus, topics.MPC_STATUS, self._on_mpc, DEFAULT_QOS)
        self.node.create_subscription(PlantStatus, topics.PLANT_STATUS, self._on_plant,
                                      DEFAULT_QOS)
        self.node.create_subscription(BikeState, topics.GROUND_TRUTH, self._on_truth,
                                      DEFAULT_QOS)
        self.supervisor: SupervisorStatus | None = None
        self.node.create_subscription(SupervisorStatus, topics.SUPERVISOR_STATUS,
                                      self._on_supervisor, DEFAULT_QOS)
        #: the ride as this node sees it, independent of the recorder (faults.ride_trace)
        self.trace = {"truth": [], "estimate": [], "modes": [], "goal": False,
                      "release": None}
        if with_state:   # the CAN path: the ground truth is inside the ECU
            self.node.create_subscription(BikeState, topics.STATE, self._on_state,
                                          DEFAULT_QOS)

    def _on_mpc(self, m):
        self.mpc = m
        if m.status == 3:  # STATUS_GOAL
            self.goal = True
            self.trace["goal"] = True

    def _on_plant(self, m):
        self.plant = m
        self.fallen = self.fallen or m.fallen
        if self.release_t is None and not m.held and m.commands_received > 0:
            self.release_t = m.sim_time
            self.trace["release"] = (m.sim_time, _sec(m.header.stamp) - m.sim_time)

    def ride_time(self) -> float | None:
        """Plant time since the launcher released the bike (None before)."""
        if self.release_t is None or self.plant is None:
            return None
        return self.plant.sim_time - self.release_t

    def _on_supervisor(self, m):
        if self.supervisor is None or m.mode_name != self.supervisor.mode_name:
            self.trace["modes"].append((_sec(m.header.stamp), m.mode_name,
                                        m.reasons[0] if m.reasons else ""))
        self.supervisor = m

    def _on_truth(self, m):
        self.truth = m
        self.fallen = self.fallen or m.fallen
        self.trace["truth"].append((_sec(m.header.stamp), m.x, m.y, m.v, m.phi, m.fallen))

    def _on_state(self, m):
        if m.valid:
            self.trace["estimate"].append((_sec(m.header.stamp), m.x, m.y, m.v, m.phi,
                                           m.fallen))

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while True:
            left = end - time.monotonic()
            if left <= 0:
                break
            self.executor.spin_once(timeout_sec=min(left, 0.05))

    def spin_plant(self, seconds: float, wall_max: float | None = None) -> None:
        """Spin until the plant's clock has moved ``seconds`` (at most ``wall_max``, default
        ``seconds``, of wall time: a stopped plant does not hold the orchestrator)."""
        start = self.plant.sim_time if self.plant is not None else None
        end = time.monotonic() + (seconds if wall_max is None else wall_max)
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.02)
            if start is not None and self.plant.sim_time - start >= seconds:
                break

    def call_trigger(self, service: str, deadline: float) -> str:
        """Call a std_srvs/Trigger service until it succeeds (a refusal is asked again: the
        plant's ``~/lockstep_start`` refuses until the graph is up); "" or the last reason."""
        ok, why = trigger(self.node, self.executor, service, deadline, retry_refused=True)
        return "" if ok else why

    def set_parameter(self, node_name: str, name: str, value, deadline: float) -> str:
        """Set one parameter of ``node_name`` (its ``set_parameters`` service); "" or why
        not. Asked again as :func:`call_service` does (the same value set twice is the same
        set)."""
        from rcl_interfaces.srv import SetParameters
        from rclpy.parameter import Parameter

        req = SetParameters.Request()
        req.parameters = [Parameter(name, value=value).to_parameter_msg()]
        res, why = call_service(self.node, self.executor, SetParameters,
                                f"/{node_name}/set_parameters", req, deadline)
        if res is None:
            return why
        result = res.results[0]
        return "" if result.successful else (result.reason or "refused")

    def missing_matches(self, expect: dict) -> list[str]:
        missing = []
        for topic, (pubs, subs) in expect.items():
            have_p = {i.node_name for i in self.node.get_publishers_info_by_topic(topic)}
            have_s = {i.node_name for i in self.node.get_subscriptions_info_by_topic(topic)}
            missing += [f"{topic}: publisher {n}" for n in pubs if n not in have_p]
            missing += [f"{topic}: subscriber {n}" for n in subs if n not in have_s]
        return missing

    def close(self) -> None:
        self.executor.shutdown()
        self.node.destroy_node()
        self.rclpy.try_shutdown(context=self.context)


def call_trigger_once(service: str, timeout: float) -> tuple[bool, str]:
    """One std_srvs/Trigger call on this shell's ROS domain: (success, message); (False, why)
    when no server answers within ``timeout`` [s]. A refusal is final; a response that does
    not come within 2 s is asked for again (Fast DDS drops a response whose reader the server
    has not matched yet: the arm is idempotent, a second arm says "armed already")."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.node import Node

    context = rclpy.context.Context()
    rclpy.init(context=context)
    node = Node("bike_cli_trigger", context=context)
    executor = SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        ok, why = trigger(node, executor, service, time.monotonic() + timeout)
        if not ok and why.startswith("no service"):
            why += f" within {timeout:g} s"
        return ok, why
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.shutdown(context=context)


#: a Trigger response that has not come after this long is asked for again [s]
TRIGGER_ASK_AGAIN_S = 2.0


def call_service(node, executor, srv_type, service: str, request, deadline: float,
                 accept=None):
    """Call ``service`` from ``node`` (spun by ``executor``) until a response that
    ``accept(response)`` takes (default: any) or ``deadline`` (monotonic): (response, "") or
    (None, why). A response that has not come within :data:`TRIGGER_ASK_AGAIN_S` is asked
    for again: Fast DDS drops a response whose reader the server had not matched yet, so
    every service called this way answers a repeated call as it did the first
    (idempotent). A refused response is asked again 0.1 s later."""
    client = node.create_client(srv_type, service)
    why = f"no service {service}"
    try:
        while time.monotonic() < deadline:
            if not client.service_is_ready():
                executor.spin_once(timeout_sec=0.1)
                continue
            future = client.call_async(request)
            ask_again = time.monotonic() + TRIGGER_ASK_AGAIN_S
            while not future.done() and time.monotonic() < min(deadline, ask_again):
                executor.spin_once(timeout_sec=0.05)
            if not future.done():
                why = f"{service} did not answer"
                continue
            res = future.result()
            if accept is None or accept(res):
                return res, ""
            why = getattr(res, "message", "") or "refused"
            end = time.monotonic() + 0.1
            while time.monotonic() < end:
                executor.spin_once(timeout_sec=0.05)
        return None, why
    finally:
        node.destroy_client(client)


def trigger(node, executor, service: str, deadline: float,
            retry_refused: bool = False) -> tuple[bool, str]:
    """Call the std_srvs/Trigger ``service`` (:func:`call_service`) until an answer (with
    ``retry_refused``, until a success) or ``deadline``: (success, message)."""
    from std_srvs.srv import Trigger

    res, why = call_service(node, executor, Trigger, service, Trigger.Request(), deadline,
                            accept=lambda r: r.success or not retry_refused)
    return (bool(res.success), res.message) if res is not None else (False, why)


def _sec(stamp) -> float:
    return stamp.sec + stamp.nanosec * 1e-9


def _say(cfg: RunConfig, text: str) -> None:
    if cfg.progress is not None:
        cfg.progress(text)


class NotEnoughDisk(ValueError):
    """The output directory has less free space than the ride's recording needs."""


def run_graph(cfg: RunConfig) -> RunResult:
    """Run the whole graph once; always stops and reaps every process it started.
    NotEnoughDisk, before any process starts, when the output directory has less room than
    the longest ride would record (bike_bringup.preflight.check_disk: 0.25 MB/s x 2)."""
    from bike_bringup.preflight import FAIL, check_disk
    from bike_common.latency import TRACE_ENV
    from bike_model.track import load_track

    traj = load_track(cfg.track)
    out = Path(cfg.out_dir) if cfg.out_dir else (
        repo_root() / "runs" / datetime.now().strftime("%Y%m%d-%H%M%S"))
    out.mkdir(parents=True, exist_ok=True)
    mcap_path = out / "run.mcap"
    timeout = cfg.timeout_s or (traj.length / (cfg.speed_kmh / 3.6) * 2.0 + 30.0)
    disk = check_disk(out, timeout)
    if disk.result == FAIL:
        raise NotEnoughDisk(f"not enough room for the recording: {disk.why}")
    env = dds_env(pick_domain_id())
    # every chain node writes its per-sample stage ages here at exit (bike_common.latency)
    env[TRACE_ENV] = str(out / "trace")
    expect = dict(MATCHES)
    if cfg.plant == "can":
        expect = {k: ([("can_bridge_node" if n == "plant_node" else n) for n in p],
                      [("can_bridge_node" if n == "plant_node" else n) for n in s])
                  for k, (p, s) in MATCHES.items()}
    if cfg.view and cfg.view_port == 0:
        cfg.view_port = _free_port(cfg.view_host)
    wall0 = time.monotonic()
    group = ProcessGroup(log_dir=out / "logs", env=env)
    monitor = None
    reason = "interrupted"
    matched_after = math.nan
    result_fault_t = None
    hooks = FaultHooks(cfg, group, mcap_path)
    try:
        monitor = _start_monitor(env, with_state=cfg.plant == "can")
        specs = node_specs(cfg, mcap_path)
        write_params_file(specs, out / "params.yaml")
        for spec in specs:
            group.start(spec.name, spec.argv(), env=spec_env(spec, env, cfg.executor))
            if spec.name == "recorder":
                monitor.spin(1.0)  # let the recorder come up before the latched path
        if cfg.view and cfg.view_client:
            import sys

            group.start("view_client", [sys.executable, "-m", "bike_bag.view_client",
                                        f"ws://{cfg.view_host}:{cfg.view_port}"], env=env)
        if cfg.plant == "can":
            from bike_can_bridge.plant import start_can_plant

            # the virtual ECU simulates the Table I bike (its firmware has no parameter file)
            start_can_plant(group, env, track=cfg.track, speed_kmh=cfg.speed_kmh,
                            seed=cfg.seed, bridge_params={"log_file": str(out / "can.log"),
                                                          **lockstep_bridge_params(cfg),
                                                          **cfg.node_params.get(
                                                              "can_bridge_node", {})},
                            lockstep=cfg.lockstep,
                            realtime=cfg.realtime, plant_model=cfg.plant_model,
                            whipple_params=cfg.whipple_params, mu=cfg.mu, tyre=cfg.tyre,
                            steer=cfg.steer, truth_perturb=cfg.truth_perturb,
                            ecu_faults=cfg.ecu_faults)
        _say(cfg, f"started {len(group.procs)} processes (ROS_DOMAIN_ID "
                  f"{env['ROS_DOMAIN_ID']}); waiting for every subscription to match")
        t_match = time.monotonic() + cfg.match_timeout_s
        missing = monitor.missing_matches(expect)
        while missing and time.monotonic() < t_match:
            dead = [p.name for p in group.procs if not p.alive()]
            if dead:
                raise RuntimeError(f"process(es) exited during start-up: {dead}; see "
                                   f"{out / 'logs'}")
            monitor.spin(0.2)
            missing = monitor.missing_matches(expect)
        if missing:
            raise RuntimeError("graph not matched after "
                               f"{cfg.match_timeout_s:.0f} s: " + "; ".join(missing))
        if cfg.arm:   # before the plant's first tick: the same ride on any host
            why = monitor.call_trigger("/supervisor/arm", time.monotonic() + cfg.match_timeout_s)
            if why:
                raise RuntimeError(f"the supervisor did not arm: {why}")
        else:
            _say(cfg, "the supervisor waits for the operator's arm: bike arm")
        if cfg.lockstep:
            _start_lockstep(monitor, group, cfg, time.monotonic() + cfg.match_timeout_s)
        elif cfg.plant == "sim":
            # plant time 0 now: the launcher rolls the bike from the start pose only once
            # every node listens (not after the slowest node's start-up)
            why = monitor.call_trigger("/plant_node/start",
                                       time.monotonic() + cfg.match_timeout_s)
            if why:
                raise RuntimeError(f"the plant did not start: {why}")
        matched_after = time.monotonic() - wall0
        _say(cfg, f"graph matched after {matched_after:.1f} s; riding '{traj.name}' "
                  f"({traj.length:.0f} m) at {cfg.speed_kmh:g} km/h")
        t_end = time.monotonic() + timeout
        next_print = 0.0
        reason = "timeout"
        fault_ride_t = None
        while time.monotonic() < t_end:
            monitor.spin(0.1)
            if cfg.fault_at_s is not None and fault_ride_t is None:
                rt = monitor.ride_time()
                held = monitor.plant is not None and monitor.plant.lockstep_held
                if rt is not None and (held if hooks.lockstep_hold else rt >= cfg.fault_at_s):
                    fault_ride_t = rt
                    result_fault_t = monitor.plant.sim_time
                    # the window is plant time; a lockstep plant on a loaded host runs slower
                    # than the wall clock (half speed seen in CI), so its wall bound is wider
                    # (its own answer timeout ends a hung graph)
                    t_end = time.monotonic() + (cfg.fault_window_s + 5.0) * (
                        LOCKSTEP_WALL_SLACK if cfg.lockstep else 1.0)
                    if hooks.lockstep_hold and hooks.of_recording:
                        # the recorder, on the wall clock, lags the lockstep plant: it
                        # writes what it holds (its chunk period) before its fault
                        monitor.spin(LOCKSTEP_RECORDER_CATCH_UP_S)
                    _say(cfg, f"FAULT at ride time {rt:.2f} s{hooks.inject(monitor)}")
                    if hooks.lockstep_hold:   # the plant goes on without the killed node
                        why = monitor.call_trigger(f"/{_stepper(cfg)}/lockstep_resume",
                                                   time.monotonic() + cfg.match_timeout_s)
                        if why:
                            raise RuntimeError(f"lockstep: the plant did not resume: {why}")
            thawed = hooks.poll()
            if thawed:
                _say(cfg, thawed)
            dead = [p.name for p in group.procs if not p.alive() and p.name != cfg.fault_kill]
            if dead:
                reason = "process-exit"
                why = (_lockstep_error(group, cfg) if cfg.lockstep
                       and _stepper_process(cfg) in dead else None)
                if why:
                    reason = "lockstep-timeout"
                    _say(cfg, why)
                else:
                    _say(cfg, f"process(es) exited early: {dead}")
                break
            if monitor.fallen:
                reason = "fall"
                _say(cfg, "the bike fell")
                monitor.spin(0.5 if fault_ride_t is not None else 0.0)
                break
            if monitor.goal:
                reason = "goal"
                monitor.spin_plant(0.5)   # 0.5 s of plant time (lockstep: less wall time)
                if cfg.lockstep:
                    # the recorder, on the wall clock, lags the lockstep plant: one ride's
                    # recording ended 1.7 s of plant time before the plant did (no GOAL, no
                    # completion in its metrics); it gets this long to take the tail in
                    monitor.spin(LOCKSTEP_DRAIN_S)
                break
            if fault_ride_t is not None:
                if monitor.truth is not None and abs(monitor.truth.v) < 0.05:
                    reason = "stopped"
                    _say(cfg, "the bike has stopped")
                    monitor.spin(0.5)
                    break
                if monitor.ride_time() - fault_ride_t > cfg.fault_window_s:
                    reason = "fault-window"
                    break
            if time.monotonic() >= next_print:
                next_print = time.monotonic() + 1.0
                _say(cfg, _progress_line(monitor, traj))
    except KeyboardInterrupt:
        reason = "interrupted"
        _say(cfg, "interrupted: stopping every process")
    finally:
        hooks.close()   # never leave a stopped process behind
        live = {}
        if monitor is not None:
            live = monitor.trace
            monitor.close()
        codes = group.stop_all(timeout=10.0)
    result = RunResult(out, mcap_path, codes, reason, matched_after,
                       fault_at_plant_s=result_fault_t, live=live)
    _say(cfg, f"stopped ({reason}); exit codes {codes}")
    return result


#: lockstep: the wall time after a fault is this many times the fault window (plant time)
LOCKSTEP_WALL_SLACK = 6.0
#: lockstep: wall time the recorder gets after the goal before the graph is stopped [s]
LOCKSTEP_DRAIN_S = 2.0
#: lockstep: wall time the plant holds before a fault of the recording (kill:recorder,
#: disk-full) so the recorder has written what it holds: its 1 s chunk period and slack [s]
LOCKSTEP_RECORDER_CATCH_UP_S = 1.5

#: lockstep: what the recorder must have subscribed before the plant's first tick (it polls the
#: graph for topics: a tick published before would be missing from the recording)
LOCKSTEP_RECORDED = (topics.CLOCK, topics.IMU, topics.JOINT_STATES, topics.GNSS, topics.STATE,
                     topics.TRACKING_CMD, topics.STEER_RATE_CMD, topics.SUPERVISOR_STATUS,
                     topics.MPC_STATUS, topics.BALANCE_STATUS, topics.GROUND_TRUTH)


#: lockstep: wall time between the recorder's subscriptions showing up and the first tick
LOCKSTEP_SETTLE_S = 1.0


def _start_lockstep(monitor, group, cfg: RunConfig, deadline: float) -> None:
    """Once the recorder has every topic of the ride, the plant's first tick (its
    ``~/lockstep_start`` service). RuntimeError when that does not happen by ``deadline``."""
    expect = {t: ([], ["recorder"]) for t in LOCKSTEP_RECORDED
              if cfg.plant == "sim" or t != topics.GROUND_TRUTH}   # the CAN path has none
    missing = monitor.missing_matches(expect)
    while missing and time.monotonic() < deadline:
        monitor.spin(0.1)
        missing = monitor.missing_matches(expect)
    if missing:
        raise RuntimeError("lockstep: the recorder has not subscribed " + "; ".join(missing))
    # its subscriptions are discovered here; their matching with each writer completes on
    # the recorder's side moments later (0.1-0.3 s seen): the first ticks must not precede it
    monitor.spin(LOCKSTEP_SETTLE_S)
    why = monitor.call_trigger(f"/{_stepper(cfg)}/lockstep_start", deadline)
    if why:
        raise RuntimeError(f"lockstep: the plant did not start: {why}")
    _say(cfg, "lockstep: the plant's first tick")


def _stepper(cfg: RunConfig) -> str:
    """The node that steps a lockstep ride: the sim plant, or the CAN bridge in front of the
    lockstep virtual ECU."""
    return "can_bridge_node" if cfg.plant == "can" else "plant_node"


def _stepper_process(cfg: RunConfig) -> str:
    return "can_bridge_node" if cfg.plant == "can" else "plant"


def _lockstep_error(group, cfg: RunConfig) -> str | None:
    """The lockstep stepper's one-line reason (it names the silent node), from its log."""
    plant = next((p for p in group.procs if p.name == _stepper_process(cfg)), None)
    if plant is None:
        return None
    for line in plant.log_text().splitlines():
        if "lockstep: no " in line:
            return line[line.index("lockstep: "):].strip()
    return None


def _free_port(host: str) -> int:
    """A TCP port free on ``host`` now (the live view binds it moments later)."""
    import socket

    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return s.getsockname()[1]


def _start_monitor(env: dict, with_state: bool = False) -> _Monitor:
    """The monitor joins the run's domain with the run's DDS settings."""
    import os

    saved = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    try:
        return _Monitor(with_state=with_state)
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _progress_line(monitor: _Monitor, traj) -> str:
    parts = []
    if monitor.plant is not None:
        parts.append(f"t {monitor.plant.sim_time:6.1f} s")
    if monitor.mpc is not None:
        m = monitor.mpc
        parts.append(f"progress {m.progress:6.1f}/{traj.length:.0f} m "
                     f"({100 * m.progress / traj.length:3.0f} %)")
        parts.append(f"cross-track {m.cross_track_error:+.2f} m")
        parts.append(f"mpc {m.solve_time * 1e3:.1f} ms")
    if monitor.truth is not None:
        parts.append(f"v {monitor.truth.v * 3.6:4.1f} km/h lean "
                     f"{math.degrees(monitor.truth.phi):+5.1f} deg")
    if monitor.supervisor is not None:
        s = monitor.supervisor
        parts.append(s.mode_name + (f" ({','.join(s.reasons)})" if s.reasons else ""))
    return "  ".join(parts) or "waiting for the first status"
