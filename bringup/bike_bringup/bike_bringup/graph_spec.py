"""The graph as a specification: which nodes, with which parameters, priorities and matches.

What ``bike run`` and the launch files start (:func:`node_specs`), the run's configuration
(:class:`RunConfig`) and its result (:class:`RunResult`), the parameter file a run writes
(:func:`write_params_file`), and ``PROC.NAME=VALUE`` parsing. No process is started here
(:mod:`bike_bringup.graph` orchestrates; :mod:`bike_bringup.ride_eval` evaluates;
:mod:`bike_bringup.fault_hooks` injects faults)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from bike_common import topics
from bike_common.rosenv import executable


@dataclass
class NodeSpec:
    name: str          # process name (logs/<name>.log)
    package: str
    executable: str
    params: dict = field(default_factory=dict)
    rt_priority: int | None = None   # SCHED_FIFO priority with RunConfig.realtime
    #: ROS 2 parameter files after ``params`` (later sources win), then ``extra`` parameters
    params_files: list = field(default_factory=list)
    extra: dict = field(default_factory=dict)

    def argv(self) -> list[str]:
        args = [str(executable(self.package, self.executable)), "--ros-args"]
        args += _p_args(self.params)
        for f in self.params_files:
            args += ["--params-file", str(f)]
        return args + _p_args(self.extra)

    def effective_params(self) -> dict:
        """``params`` then ``extra`` (the parameter files are read by the node)."""
        return {**self.params, **self.extra}


def _p_args(params: dict) -> list[str]:
    args = []
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, float):
            v = repr(v)  # always with a decimal point, so ROS types it as a double
        args += ["-p", f"{k}:={v}"]
    return args


#: What must be matched before the ride counts as started: topic -> (publisher node names,
#: subscriber node names). The recorder subscribes to everything as well.
MATCHES = {
    topics.IMU: (["plant_node"], ["estimator_node"]),
    topics.JOINT_STATES: (["plant_node"], ["estimator_node"]),
    topics.GNSS: (["plant_node"], ["estimator_node"]),
    topics.STATE: (["estimator_node"], ["balance_node", "mpc_node"]),
    topics.REFERENCE_PATH: (["path_publisher"], ["mpc_node"]),
    topics.TRACKING_CMD: (["mpc_node"], ["balance_node", "plant_node"]),
    topics.STEER_RATE_CMD: (["balance_node"], ["plant_node"]),
    topics.SUPERVISOR_STATUS: (["supervisor"], ["balance_node", "mpc_node", "plant_node"]),
    topics.BALANCE_STATUS: (["balance_node"], ["supervisor"]),
}


@dataclass
class RunConfig:
    track: str = "short"
    speed_kmh: float = 14.0
    seed: int = 0
    out_dir: Path | None = None
    plant: str = "sim"            # sim | can
    plant_model: str = "whipple"    # the simulated bike (plant node, virtual ECU): or pointmass
    whipple_params: str = "paper"   # the plant's Whipple parameter set (name or YAML file)
    mu: float | None = None         # Whipple tyre-road friction (None: the plant's 0.7)
    tyre: str = "adams"             # the Whipple plant's tyres (adams, magic, rigid)
    steer: str = "motor"            # its steer actuator (motor, ideal)
    truth_perturb: float = 0.0      # the plant's truth within +-F of whipple_params (seed)
    params_file: str = ""
    #: the controller setup (bike_model.setup_file: paper, paper-literal, improved or a setup
    #: YAML file): balance_node, mpc_node, estimator_node and path_publisher read it (their
    #: ``setup`` parameter), as ``bike sim --config`` does; it holds the nominal bike
    config: str = "improved"
    #: ROS 2 parameter files given to every node after the graph's own values (a value there
    #: wins; ``node_params`` win over both)
    ros_params_files: list = field(default_factory=list)
    #: lockstep (sim plant): the plant publishes /clock and waits for the answers of each tick,
    #: every node on use_sim_time (bike_sim.plant_node, docs/graph.md)
    lockstep: bool = False
    timeout_s: float | None = None
    match_timeout_s: float = 30.0
    progress: Callable[[str], None] | None = print
    node_params: dict = field(default_factory=dict)   # name -> extra params
    realtime: bool = True         # control chain at SCHED_FIFO (RT_PRIORITIES) when permitted
    #: bike run arms the supervisor once the graph is up (False: the operator, ``bike arm``)
    arm: bool = True
    executor: str | None = None   # $BIKE_EXECUTOR of every node (None: inherited, default lean)
    viz: bool = True              # viz_node: /tf, odometry, robot description, markers
    view: bool = False            # live_view: Foxglove WebSocket server (bike run --view)
    view_host: str = "127.0.0.1"
    view_port: int = 8765         # 0: a free port picked at start
    view_client: bool = False     # a headless viewer subscribed to every channel (benchmarks)
    # fault injection (bike faults run, bike_bringup.faults): at ride time fault_at_s (plant
    # time since the launcher's release) SIGKILL fault_kill (a process name) if given; from
    # then on the ride ends when the bike has stopped or fallen, at the goal, or
    # fault_window_s later, and the killed process's exit does not end it
    fault_at_s: float | None = None
    fault_kill: str | None = None
    fault_disk_full: bool = False   # at fault_at_s the recorder's file cannot grow (RLIMIT_FSIZE)
    #: at fault_at_s SIGSTOP this process (a frozen node, a host stall) for fault_freeze_s of
    #: wall time, then SIGCONT
    fault_freeze: str | None = None
    fault_freeze_s: float = 1.0
    #: at fault_at_s this node publishes NaN for fault_nan_s of its clock (its fault_nan_s
    #: parameter, set by the orchestrator; bike_common.node.NanFault)
    fault_nan: str | None = None
    fault_nan_s: float = 0.5
    fault_window_s: float = 20.0
    ecu_faults: list = field(default_factory=list)   # virtual ECU --fault values (CAN path)


@dataclass
class RunResult:
    out_dir: Path
    mcap: Path
    exit_codes: dict
    reason: str                   # goal | fall | timeout | process-exit | interrupted
    matched_after_s: float
    metrics: dict = field(default_factory=dict)
    timing: dict = field(default_factory=dict)
    figures: dict = field(default_factory=dict)   # bench_figures.bench_figures (evaluate)
    rates: dict = field(default_factory=dict)
    counts: dict = field(default_factory=dict)
    fault_at_plant_s: float | None = None   # plant time the fault was injected at
    #: the ride as the orchestrator saw it (bike_bringup.faults.ride_trace layout): truth,
    #: modes, goal, release; the outcome of a fault of the recording itself
    live: dict = field(default_factory=dict)
    #: ``ok``, or ``salvaged (why)`` when evaluate() had to read the complete records
    recording: str = "ok"


#: balance_node on the CAN path. The sensor leg (ECU -> server -> bridge) is inside the state
#: age the loop compensates for (the frames carry their sample time), but the command leg after
#: the bridge (bridge -> python-can-remote server -> ECU, measured p50 ~1 ms: the ECU's
#: ``steer_cmd_transport``) comes on top of the sim's balance -> plant hop that the default
#: 3 ms stands for.
#: On the CAN path the state timeout stays 100 ms: its state stream has gaps of 150-290 ms
#: in a ride's first seconds, and with 30 ms the repeated fallbacks (each ramps the lean
#: setpoint towards 0) took the CAN ride's MSE from ~0.004 to 0.5 m^2 (CI rehearsal).
#: Tried again (2026-12-20) once the virtual ECU started its plant with the bridge: 30 ms gave
#: 0.0026-0.0040 in 4 rides, then 0.043 in a pytest pair at load 3.3; left at 100 ms. With
#: 100 ms a 50-100 ms state gap trips the bridge's 50 ms steer watchdog before the fallback
#: acts (docs/can.md).
CAN_BALANCE_PARAMS = {"actuation_delay_s": 0.004, "state_timeout_s": 0.1}
#: balance_node in ``bike run``: state timeout 30 ms instead of the node's 50 ms default. A
#: late state now switches to the IMU fallback (which balances; the zero command needs the IMU
#: lost too, ``imu_timeout_s``), so a short timeout costs nothing when the state stream stalls
#: on a loaded host, and it shortens the time without commands when the estimator dies: on the
#: Whipple plant at 14 km/h, kill:estimator_node gave a controlled stop in 3/3 rides at 30 ms,
#: 2/3 at 50 ms, 1/3 at 100 ms (the plant holds the last steer rate meanwhile; docs/safety.md).
#: Its IMU timeout (the fallback gives up: zero steer) 100 ms instead of 50 ms, so that a
#: short IMU dropout, which also stops the states, is bridged on the fallback's lean filter
#: (held over the gap) instead of a zero command (imu-dropout:0.1 row of docs/safety.md).
GRAPH_BALANCE_PARAMS = {"state_timeout_s": 0.03, "imu_timeout_s": 0.1}
#: the real-time plant keeps its clock at 0 until bike run calls its ~/start (the graph is
#: matched), at most this long [s]
PLANT_WAIT_FOR_START_S = 60.0

#: mpc_node in ``bike run``: it acts only once the supervisor says TRACKING (the estimate has
#: converged), so the ride starts without a command jump (docs/safety.md).
GRAPH_MPC_PARAMS = {"require_supervisor": True}
#: the supervisor in ``bike run``: the ride starts (TRACKING) only after the operator's arm,
#: which bike run gives once the graph is up (``--no-arm``: the operator, ``bike arm``)
GRAPH_SUPERVISOR_PARAMS = {"require_arm": True}


#: SCHED_FIFO priorities of the control chain with ``RunConfig.realtime`` (``bike run`` default;
#: ``--no-realtime`` turns it off). The plant stands in for physics and firmware, so it comes
#: first; the sensor -> estimator -> balance -> motor chain next; the MPC (10 Hz, 100 ms budget)
#: below them. Recorder and path publisher keep normal scheduling. On 2 shared cores the chain
#: otherwise waits behind every other runnable process (docs/graph.md, "Real-time
#: scheduling"; docs/decisions.md).
RT_PRIORITIES = {"plant": 30, "estimator_node": 25, "balance_node": 25, "supervisor": 22,
                 "mpc_node": 20}
# (the CAN side: bike_can_bridge.plant.EMULATION_RT_PRIORITY 30 for server and ECU,
# BRIDGE_RT_PRIORITY 25 for can_bridge_node)


#: lockstep: nodes that stay on the wall clock (their timers are I/O: the recorder's topic poll
#: and chunk flush, the live view's server), the rest run on the plant's /clock
WALL_CLOCK_NODES = ("recorder", "live_view")


def _plant_model_params(cfg: RunConfig) -> dict:
    out = {"plant_model": cfg.plant_model}
    if cfg.truth_perturb:
        out["truth_perturb"] = float(cfg.truth_perturb)
    if cfg.plant_model == "pointmass":
        return out
    out.update(whipple_params=cfg.whipple_params, tyre_model=cfg.tyre, steer_model=cfg.steer)
    if cfg.mu is not None:
        out["mu"] = float(cfg.mu)
    return out


def setup_param(cfg: RunConfig) -> str:
    """The ``setup`` parameter of the controller nodes: a named setup, or the file's absolute
    path (the nodes run in other directories). ValueError (one line naming the file and the
    key) when the setup is refused: checked before any process starts."""
    from bike_model.setup_file import NAMED_SETUPS
    from bike_sim.sim_setup import load_setup

    load_setup(cfg.config)   # the whole setup, every section, validated
    return cfg.config if cfg.config in NAMED_SETUPS else str(Path(cfg.config).resolve())


def node_specs(cfg: RunConfig, mcap_path: Path) -> list[NodeSpec]:
    """The graph, in start order (recorder first so it sees the latched path, the supervisor
    before the nodes that follow its status, plant last; viz_node, outside the control chain,
    at normal scheduling)."""
    common = {"params_file": cfg.params_file} if cfg.params_file else {}
    setup = {"setup": setup_param(cfg)}
    specs = [
        NodeSpec("recorder", "bike_bag", "recorder", {"output": str(mcap_path)}),
        # the friction-use marker's mu is the run's (bike_viz.markers; else its default 0.7)
        *([NodeSpec("viz_node", "bike_viz", "viz_node",
                    {**common, **({"mu": float(cfg.mu)} if cfg.mu is not None else {})})]
          if cfg.viz else []),
        *([NodeSpec("live_view", "bike_bag", "live_view",
                    {"host": cfg.view_host, "port": cfg.view_port})] if cfg.view else []),
        NodeSpec("path_publisher", "bike_sim", "path_publisher",
                 {"track": cfg.track, "speed_kmh": cfg.speed_kmh, **setup}),
        NodeSpec("supervisor", "bike_supervisor", "supervisor", dict(GRAPH_SUPERVISOR_PARAMS)),
        NodeSpec("mpc_node", "bike_mpc", "mpc_node",
                 {**setup, "speed_kmh": cfg.speed_kmh, **common, **GRAPH_MPC_PARAMS}),
        NodeSpec("estimator_node", "bike_estimation", "estimator_node",
                 {**setup, **common}),
        NodeSpec("balance_node", "bike_balance", "balance_node",
                 {**setup, **GRAPH_BALANCE_PARAMS,
                  **(CAN_BALANCE_PARAMS if cfg.plant == "can" else {})}),
    ]
    if cfg.plant == "sim":
        specs.append(NodeSpec("plant", "bike_sim", "plant_node",
                              {"track": cfg.track, "speed_kmh": cfg.speed_kmh,
                               "seed": cfg.seed, **_plant_model_params(cfg), **common,
                               # released where a quiet host releases it: not after the
                               # slowest node's start-up (docs/graph.md)
                               "wait_for_start_s": PLANT_WAIT_FOR_START_S}))
    if cfg.lockstep:
        # the CAN path: the bridge steps the lockstep ECU (lockstep_bridge_params)
        for s in specs:
            if s.name == "plant":
                s.params.update(lockstep=True, lockstep_autostart=False,
                                lockstep_supervisor=any(x.name == "supervisor" for x in specs))
            elif s.name not in WALL_CLOCK_NODES:
                s.params["use_sim_time"] = True
            if s.name in ("balance_node", "mpc_node", "supervisor", "estimator_node"):
                s.params["lockstep"] = True
            if s.name == "balance_node":
                # the command acts over the tick of its state, as in the batch loop (zero
                # latency): nothing to predict over
                s.params["latency_compensation"] = False
    for s in specs:
        s.params_files = [str(Path(f).resolve()) for f in cfg.ros_params_files]
        s.extra = dict(cfg.node_params.get(s.name, {}))
        if cfg.realtime:
            s.rt_priority = RT_PRIORITIES.get(s.name)
    return specs


def lockstep_bridge_params(cfg: RunConfig) -> dict:
    """The CAN bridge's lockstep parameters (``bike run --plant can --lockstep``): it steps
    the lockstep virtual ECU, started once the recorder listens (``~/lockstep_start``), and
    waits for the supervisor from tick 0 (the graph always runs one)."""
    return ({"lockstep": True, "lockstep_autostart": False, "lockstep_supervisor": True}
            if cfg.lockstep else {})


#: ROS node name of a graph process whose name differs (the rest are named as their process)
NODE_NAMES = {"plant": "plant_node"}


def write_params_file(specs: list[NodeSpec], path: Path) -> None:
    """The parameters the graph passes its nodes (``-p``), as a ROS 2 parameters file (one
    section per node): a replay starts a node the way the run did with ``--ros-args
    --params-file params.yaml`` (each node reads only its own section)."""
    import yaml

    doc = {NODE_NAMES.get(s.name, s.name): {"ros__parameters": s.effective_params()}
           for s in specs}
    header = ("# the parameters `bike run` passed each node of this run (over the nodes' own "
              "defaults)\n")
    Path(path).write_text(header + yaml.safe_dump(doc, sort_keys=True))


def _split_node_param(item: str) -> tuple[str, str, str]:
    key, sep, value = item.partition("=")
    proc, dot, name = key.partition(".")
    if not (sep and dot and proc and name):
        raise ValueError(f"{item!r}: want PROC.NAME=VALUE")
    return proc, name, value


def parse_node_param(item: str) -> tuple[str, str, object]:
    """``PROC.NAME=VALUE`` (VALUE parsed as YAML) -> ``(proc, name, value)``; ValueError with
    the expected form otherwise."""
    import yaml

    proc, name, value = _split_node_param(item)
    return proc, name, yaml.safe_load(value)


def parse_node_params(items) -> dict:
    """``PROC.NAME=VALUE`` items -> ``{proc: {name: value}}`` (RunConfig.node_params)."""
    out: dict = {}
    for item in items:
        proc, name, value = parse_node_param(item)
        out.setdefault(proc, {})[name] = value
    return out


def parse_node_param_values(item: str) -> tuple[str, str, list]:
    """``PROC.NAME=V1,V2,...`` (each value parsed as YAML) -> ``(proc, name, [values])``."""
    import yaml

    proc, name, values = _split_node_param(item)
    return proc, name, [yaml.safe_load(v) for v in values.split(",")]


def spec_env(spec: NodeSpec, env: dict, executor: str | None = None) -> dict:
    """The environment of one node process: the graph's, plus its SCHED_FIFO priority and,
    when given, the executor kind (``$BIKE_EXECUTOR``, bike_common.executor)."""
    from bike_common.executor import EXECUTOR_ENV, executor_kind
    from bike_common.realtime import env_with_priority

    out = env_with_priority(env, spec.rt_priority)
    if executor is not None:
        out[EXECUTOR_ENV] = executor_kind(executor)
    return out
