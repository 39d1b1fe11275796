"""``bike run``: the node graph as separate processes (:mod:`bike_bringup.graph`);
``bike faults run``: the graph with one fault injected (:mod:`bike_bringup.faults`);
``bike bench graph``: the graph benchmark (:mod:`bike_bringup.bench`); ``bike identify``: the
bike from its own recordings (:mod:`bike_bringup.identify`)."""

from __future__ import annotations

import argparse
import json
import math
import sys
import time

from bike_common.cli import number_at_least
from bike_sim.plant_args import add_plant_arguments, check_plant_args, plant_options


def _cmd_run(args: argparse.Namespace) -> int:
    from bike_bringup.graph import NotEnoughDisk, RunConfig, evaluate, run_graph
    from bike_model.track import TrackError, load_track

    try:
        load_track(args.track)
    except TrackError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        check_plant_args(args, dest="plant_model")
    except ValueError as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    from bike_sim.sim_setup import SimSetupError, load_setup

    try:
        load_setup(args.config)
        for f in args.params_file:
            _check_ros_params_file(f)
    except (SimSetupError, ValueError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    cfg = RunConfig(track=args.track, speed_kmh=args.speed_kmh, seed=args.seed,
                    out_dir=args.out, plant=args.plant, params_file=args.params or "",
                    config=args.config, ros_params_files=list(args.params_file),
                    lockstep=args.lockstep,
                    timeout_s=args.timeout,
                    realtime=not args.no_realtime, plant_model=args.plant_model,
                    whipple_params=args.whipple_params, mu=args.mu, viz=not args.no_viz,
                    arm=not args.no_arm,
                    progress=(lambda line: print(line, file=sys.stderr)) if args.json else print,
                    view=args.view, view_host=args.view_host, view_port=args.view_port,
                    **plant_options(args, dest="plant_model"))
    t0 = time.monotonic()
    try:
        result = run_graph(cfg)
    except NotEnoughDisk as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    wall = time.monotonic() - t0
    if not result.mcap.exists():
        print(f"error: no recording at {result.mcap}", file=sys.stderr)
        return 1
    try:
        metrics = evaluate(result, args.track, wall)
    except ValueError as exc:
        print(f"error: cannot evaluate the run: {exc}", file=sys.stderr)
        return 1
    from bike_bringup.report import write_report

    extra = ""
    try:
        write_report(result.mcap)
        extra = ", report.html"
    except (ValueError, OSError) as exc:   # the ride's figures stand without the page
        print(f"warning: no report.html: {exc}", file=sys.stderr)
    wrote = f"wrote {result.out_dir}/run.mcap, metrics.json, trajectory.png{extra}"
    if args.json:
        print(json.dumps(metrics))
        print(wrote, file=sys.stderr)
    else:
        print(json.dumps(metrics, indent=2))
        print(wrote)
    ok = (result.reason == "goal" and metrics["completed"]
          and all(c == 0 for c in result.exit_codes.values()))
    return 0 if ok else 1


def _check_ros_params_file(path: str) -> None:
    """A ROS 2 parameter file: a mapping of node names (or ``/**``) to ``ros__parameters``
    mappings; ValueError naming the file otherwise (before any process starts)."""
    from bike_model.yaml_file import read_yaml

    data = read_yaml(path, ValueError)
    if not isinstance(data, dict) or not data:
        raise ValueError(f"{path}: not a ROS 2 parameter file (a mapping of node names)")
    for node, section in data.items():
        if not (isinstance(section, dict) and isinstance(section.get("ros__parameters"), dict)):
            raise ValueError(f"{path}: {node}: expected a 'ros__parameters' mapping")


def _cmd_faults_run(args: argparse.Namespace) -> int:
    from bike_bringup.faults import FaultError, parse_fault, run_fault
    from bike_model.track import TrackError, load_track

    try:
        fault = parse_fault(args.fault)
        load_track(args.track)
        check_plant_args(args, dest="plant_model")
        if not (math.isfinite(args.at) and args.at >= 0.0):
            raise FaultError(f"--at {args.at}: a ride time >= 0 [s]")
        if not (math.isfinite(args.window) and args.window > 0.0):
            raise FaultError(f"--window {args.window}: > 0 [s]")
    except (FaultError, TrackError, ValueError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    progress = None if args.json else (lambda line: print(line, file=sys.stderr))
    try:
        rep = run_fault(fault, args.at, track=args.track, speed_kmh=args.speed_kmh,
                        seed=args.seed, out_dir=args.out, plant=args.plant,
                        window_s=args.window, progress=progress,
                        plant_model=args.plant_model, whipple_params=args.whipple_params,
                        mu=args.mu, lockstep=args.lockstep, viz=not args.no_viz,
                        **plant_options(args, dest="plant_model"))
    except FaultError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    print(json.dumps(rep, indent=None if args.json else 2))
    # 0: the outcome could be read (from the recording, or what was salvaged of it)
    return 0 if rep["recording_ok"] or rep.get("salvaged") else 1


def _register_faults(subparsers) -> None:
    p = subparsers.add_parser("faults", help="fault injection over the running graph",
                              description="Fault injection over the whole graph "
                              "(docs/safety.md).")
    sub = p.add_subparsers(dest="faults", metavar="ACTION")
    r = sub.add_parser(
        "run", help="ride with one fault injected at a ride time and report the outcome",
        description="Run the whole graph, inject FAULT at ride time T (plant time since the "
        "launcher released the bike), keep the plant running until the bike has stopped or "
        "fallen (or 20 s after the fault) and print, from the MCAP and the ground truth: "
        "fault, completed, fell, fell_at_speed_mps, stop_distance_m, max_lean_deg, modes, "
        "recording_ok. Faults: see --fault and docs/safety.md.")
    r.add_argument("--fault", required=True,
                   help="kill:NODE (mpc_node, estimator_node, balance_node, supervisor, "
                   "recorder, can_bridge_node), freeze:NODE:S (SIGSTOP, SIGCONT after S), "
                   "nan:NODE[:S] (estimator_node, mpc_node, balance_node publish NaN for S, "
                   "default 0.5), "
                   "gnss-loss:S (0: for good), imu-dropout:S, "
                   "steer-encoder-loss[:S], wheel-encoder-loss[:S], clock-jump:S, "
                   "can-bus-off:S, ecu-silent, disk-full; value faults (sim): imu-stuck:S, "
                   "gyro-bias:RAD_S, gnss-jump:M[:S], gnss-drift:M_S, wheel-encoder-stuck:S, "
                   "steer-encoder-offset:RAD (docs/safety.md)")
    r.add_argument("--at", type=float, required=True, help="ride time of the fault [s]")
    r.add_argument("--track", default="short", help="built-in track name or a track file")
    r.add_argument("--speed-kmh", type=float, default=14.0, help="nominal speed [km/h]")
    r.add_argument("--plant", choices=("sim", "can"), default="sim",
                   help="sim plant node, or CAN bridge + virtual ECU (the sensor and clock "
                   "faults need sim, can-bus-off, ecu-silent and kill:can_bridge_node can)")
    add_plant_arguments(r, "--plant-model")
    r.add_argument("--seed", type=int, default=0, help="noise seed of the plant")
    r.add_argument("--out", default=None, help="output directory (default runs/<time>)")
    r.add_argument("--window", type=float, default=20.0,
                   help="end the ride this long after the fault at the latest [s]")
    r.add_argument("--lockstep", action="store_true",
                   help="ride a lockstep graph (as bike run --lockstep): the same ride on any "
                   "host; for the faults the sim plant injects into its samples (gnss-loss, "
                   "imu-dropout, steer-encoder-loss, wheel-encoder-loss, the value faults), "
                   "disk-full and "
                   "kill:NODE of mpc_node, estimator_node, supervisor, recorder (the plant "
                   "holds while the fault is injected, then goes on without the node); "
                   "with --plant can the ECU's gnss-loss, imu-dropout and can-bus-off")
    r.add_argument("--no-viz", action="store_true",
                   help="without viz_node (no TF, markers or odometry; as bike run --no-viz)")
    r.add_argument("--json", action="store_true", help="one JSON line, no progress")
    r.set_defaults(func=_cmd_faults_run)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])


def _cmd_arm(args: argparse.Namespace) -> int:
    if not (math.isfinite(args.timeout) and args.timeout > 0):
        print(f"error: --timeout must be > 0, got {args.timeout:g}", file=sys.stderr)
        return 2
    from bike_bringup.graph import call_trigger_once

    ok, message = call_trigger_once("/supervisor/arm", args.timeout)
    print(f"/supervisor/arm: {message}", file=sys.stdout if ok else sys.stderr)
    return 0 if ok else 1


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run the node graph (each node its own process) and record it to MCAP",
        description="Start plant (sim or CAN), path publisher, estimator, balance, MPC, "
        "supervisor, recorder and viz_node (/tf, odometry, robot description, markers) as "
        "separate processes, ride the track, stop cleanly, and write run.mcap, metrics.json "
        "and trajectory.png to the output directory.")
    p.add_argument("--track", default="short", help="built-in track name or a track file")
    p.add_argument("--speed-kmh", type=float, default=14.0, help="nominal speed [km/h]")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the plant")
    p.add_argument("--out", default=None, help="output directory (default runs/<time>)")
    p.add_argument("--plant", choices=("sim", "can"), default="sim",
                   help="sim plant node, or CAN bridge + virtual ECU")
    p.add_argument("--params", default=None, help="bike parameter YAML (default Table I)")
    add_plant_arguments(p, "--plant-model")
    p.add_argument("--timeout", type=number_at_least(0.0, strict=True), default=None,
                   help="give up after this many seconds of riding")
    p.add_argument("--config", default="improved",
                   help="controller setup, the one `bike sim --config` runs: paper, "
                   "paper-literal, improved (docs/improvements.md) or a setup YAML file "
                   "(default: %(default)s)")
    p.add_argument("--lockstep", action="store_true",
                   help="the plant publishes /clock and advances each 10 ms tick only when "
                   "the commands answering it have arrived (every node on sim time; with "
                   "--plant can the bridge steps the virtual ECU): a ride is the same on "
                   "any host and runs as fast as the chain answers")
    p.add_argument("--params-file", action="append", default=[], metavar="FILE",
                   help="a ROS 2 parameter file given to every node (its values win over the "
                   "setup's and the graph's; repeatable)")
    p.add_argument("--no-realtime", action="store_true",
                   help="run the control chain with normal scheduling (default: plant, "
                   "estimator, balance and MPC at SCHED_FIFO where permitted)")
    p.add_argument("--json", action="store_true",
                   help="stdout: only the metrics as one JSON object (progress, warnings and "
                   "the files written on stderr), for `| jq`")
    p.add_argument("--no-arm", action="store_true",
                   help="leave the supervisor's arm to the operator (bike arm): the ride starts "
                   "only then (default: bike run arms once the graph is up)")
    p.add_argument("--no-viz", action="store_true",
                   help="without viz_node (/tf, /tf_static, /bike/odom, "
                   "/sim/ground_truth/odom, /robot_description, /bike/markers)")
    p.add_argument("--view", action="store_true",
                   help="also start the live view: a Foxglove WebSocket server relaying every "
                   "topic (connect Foxglove to ws://HOST:PORT; config/foxglove_layout.json)")
    p.add_argument("--view-host", default="127.0.0.1", metavar="HOST",
                   help="address the live view binds (default 127.0.0.1)")
    p.add_argument("--view-port", type=int, default=8765, metavar="PORT",
                   help="port of the live view (default 8765)")
    p.set_defaults(func=_cmd_run)
    _register_faults(subparsers)
    a = subparsers.add_parser(
        "arm", help="the operator's arm of the running graph's supervisor (/supervisor/arm)",
        description="Call /supervisor/arm (std_srvs/Trigger) on this shell's ROS_DOMAIN_ID: "
        "in STARTUP the ride starts once the estimate has converged; after STOPPED a new ride "
        "starts; a stop latched in balance, the plant and the CAN bridge ends only at an arm "
        "made after it (docs/safety.md, \"Latch and arm\"). Exit 0 when armed, 1 when refused "
        "or no supervisor answers.")
    a.add_argument("--timeout", type=number_at_least(0.0, strict=True), default=10.0,
                   help="wait this long for the supervisor [s] (default: %(default)s)")
    a.set_defaults(func=_cmd_arm)
    from bike_bringup import identify, preflight_node, report, track_cli

    identify.register(subparsers)
    preflight_node.register(subparsers)
    track_cli.register(subparsers)
    report.register(subparsers)


def add_bench_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``bike bench graph`` and ``bench/bench_graph.py``."""
    p.add_argument("--runs", type=number_at_least(1, int), default=3,
                   help="graph runs (medians over them)")
    p.add_argument("--track", default="short", help="built-in track name or a track file")
    p.add_argument("--speed-kmh", type=float, default=14.0, help="nominal speed [km/h]")
    p.add_argument("--seed", type=int, default=0, help="plant seed of the first run (+1 each)")
    p.add_argument("--out", default=None, help="output directory (default runs/bench-graph-*)")
    p.add_argument("--timeout", type=number_at_least(0.0, strict=True), default=None,
                   help="ride at most this long [s]")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--scheduling", choices=("realtime", "normal", "both"), default="realtime",
                   help="control chain at SCHED_FIFO (default, as bike run), normal, or both "
                   "interleaved seed by seed (side by side)")
    p.add_argument("--executor", choices=("lean", "standard", "both"), default="lean",
                   help="the nodes' executor: lean (bike_common.executor, the default), "
                   "standard (rclpy's SingleThreadedExecutor), or both side by side")
    p.add_argument("--node-param", action="append", default=[], metavar="PROC.NAME=VALUE",
                   help="extra parameter of one process in every run, e.g. "
                   "estimator_node.watchdog_rate_hz=50.0 (value parsed as YAML; repeatable)")
    p.add_argument("--view", choices=("off", "on", "both"), default="off",
                   help="the live view with a headless viewer subscribed to every channel: "
                   "off, on, or both side by side (each seed once per variant, interleaved)")
    p.add_argument("--ab", default=None, metavar="PROC.NAME=V1,V2[,...]",
                   help="side by side over the values of one parameter, e.g. "
                   "plant.imu_first=true,false (each seed once per value, interleaved)")


def _cmd_bench_graph(args: argparse.Namespace) -> int:
    from bike_bringup.bench import bench_graph
    from bike_bringup.graph import parse_node_param_values, parse_node_params

    progress = None if args.json else (lambda line: print(line, file=sys.stderr))
    try:
        node_params = parse_node_params(getattr(args, "node_param", []))
        ab = parse_node_param_values(args.ab) if getattr(args, "ab", None) else None
        rep = bench_graph(args.runs, args.track, args.speed_kmh, args.seed, args.out,
                          args.timeout, progress, scheduling=args.scheduling,
                          executor=args.executor, node_params=node_params, ab=ab,
                          view=getattr(args, "view", "off"))
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except RuntimeError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    if args.json:
        print(json.dumps(rep, default=str))
    else:
        sections = ({m: rep[m] for m in rep["variants"]} if "variants" in rep
                    else {"": rep})
        for mode, sec in sections.items():
            med = sec["median"]
            label = mode or f"{rep['scheduling']}-{rep['executor']}"
            print(f"graph {rep['track']} {rep['speed_kmh']:g} km/h {label}, "
                  f"{len(sec['runs'])} runs (medians): balance period p50 "
                  f"{med.get('balance_period_p50_ms', 0):.2f} ms, p99 "
                  f"{med.get('balance_period_p99_ms', 0):.2f} ms, jitter p99 "
                  f"{med.get('balance_jitter_p99_ms', 0):.2f} ms; plant latency p50 "
                  f"{med.get('plant_latency_p50_ms', 0):.2f} ms, p99 "
                  f"{med.get('plant_latency_p99_ms', 0):.2f} ms; command arrival jitter p99 "
                  f"{med.get('plant_arrival_jitter_p99_ms', 0):.2f} ms; MPC missed cycles (max) "
                  f"{med.get('mpc_missed_cycles_max')}; goals met {sec['goals_met']}")
    return 0


def register_bench(bench_subparsers) -> None:
    """Add ``graph`` to ``bike bench``."""
    p = bench_subparsers.add_parser(
        "graph", help="the node graph (sim plant): balance period jitter, sensor-to-actuator "
        "latency at the plant, MPC missed cycles, metrics",
        description="Runs the whole graph (bike run) --runs times and reports, from each "
        "MCAP and the plant's exit summary, the balance command period p50/p99 and jitter "
        "p99, the actuation latency at the plant p50/p99, MPC missed cycles (gaps > 150 ms) "
        "and the metrics, with medians and the goals (jitter p99 < 2 ms, latency p99 < 5 ms, "
        "no MPC cycle missed).")
    add_bench_arguments(p)
    p.set_defaults(func=_cmd_bench_graph)


def bench_main(argv: list[str] | None = None) -> int:
    """``bench/bench_graph.py``: the same as ``bike bench graph``."""
    ap = argparse.ArgumentParser(prog="bench_graph.py", description="node graph benchmark")
    add_bench_arguments(ap)
    return _cmd_bench_graph(ap.parse_args(argv))
