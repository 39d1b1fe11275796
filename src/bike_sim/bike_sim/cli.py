"""``bike run``: the node graph as separate processes (see :mod:`bike_sim.graph`);
``bike sim`` and ``bike experiment``: the in-process closed loop (:mod:`bike_sim.batch`,
:mod:`bike_sim.experiment`)."""

from __future__ import annotations

import argparse
import json
import sys
import time


def _cmd_run(args: argparse.Namespace) -> int:
    from bike_model.track import TrackError, load_track
    from bike_sim.graph import RunConfig, evaluate, run_graph

    try:
        load_track(args.track)
    except TrackError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    cfg = RunConfig(track=args.track, speed_kmh=args.speed_kmh, seed=args.seed,
                    out_dir=args.out, plant=args.plant, params_file=args.params or "",
                    mpc_config=args.mpc_config, timeout_s=args.timeout,
                    realtime=not args.no_realtime)
    t0 = time.monotonic()
    try:
        result = run_graph(cfg)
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
    print(json.dumps(metrics, indent=2))
    print(f"wrote {result.out_dir}/run.mcap, metrics.json, trajectory.png")
    ok = (result.reason == "goal" and metrics["completed"]
          and all(c == 0 for c in result.exit_codes.values()))
    return 0 if ok else 1


def _load_sim_inputs(args):
    """(trajectory, params, setup) or raise ValueError with a one-line message."""
    from bike_model.params import ParamsError, load_params
    from bike_model.track import TrackError, load_track
    from bike_sim.batch import SimSetupError, load_setup

    try:
        traj = load_track(args.track)
    except (TrackError, OSError) as exc:
        raise ValueError(f"track {args.track}: {exc}") from None
    params = None
    if args.params:
        try:
            params = load_params(args.params)
        except (ParamsError, OSError) as exc:
            raise ValueError(f"params {args.params}: {exc}") from None
    try:
        setup = load_setup(args.config)
    except SimSetupError as exc:
        raise ValueError(f"config {exc}") from None
    return traj, params, setup


def _one_line(msg) -> str:
    return " ".join(str(msg).split())


def _cmd_sim(args: argparse.Namespace) -> int:
    import math

    try:
        if not (math.isfinite(args.speed_kmh) and args.speed_kmh > 0):
            raise ValueError(f"--speed-kmh must be > 0, got {args.speed_kmh}")
        traj, params, setup = _load_sim_inputs(args)
    except ValueError as exc:
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    from bike_sim.batch import plot_run, simulate

    try:
        res = simulate(traj, args.speed_kmh, args.seed, setup, params,
                       estimator=args.estimator == "on")
    except ValueError as exc:  # e.g. parameters the linear model cannot use
        print(f"error: {_one_line(exc)}", file=sys.stderr)
        return 2
    out = res.summary()
    if args.plot:
        plot_run(res, traj, args.plot)
    if args.json:
        print(json.dumps(out))
    else:
        m = res.metrics
        print(f"{args.track} {args.speed_kmh:g} km/h seed {args.seed} config {setup.name} "
              f"estimator {args.estimator}: {'completed' if m.completed else 'NOT completed'}"
              f"{' (fell)' if m.fell else ''}, MSE {m.mse:.5f} m^2, Hausdorff "
              f"{m.hausdorff_m:.3f} m, cross-track rms {m.cross_track_rms_m:.3f} m, "
              f"{m.sim_time_s:.1f} s simulated in {m.wall_time_s:.2f} s")
        if args.plot:
            print(f"wrote {args.plot}")
    return 0


def _cmd_experiment(args: argparse.Namespace) -> int:
    from bike_sim import experiment

    return experiment.main_cli(args)


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "run", help="run the node graph (each node its own process) and record it to MCAP",
        description="Start plant (sim or CAN), path publisher, estimator, balance, MPC and "
        "recorder as separate processes, ride the track, stop cleanly, and write "
        "run.mcap, metrics.json and trajectory.png to the output directory.")
    p.add_argument("--track", default="short", help="built-in track name or a track file")
    p.add_argument("--speed-kmh", type=float, default=14.0, help="nominal speed [km/h]")
    p.add_argument("--seed", type=int, default=0, help="noise seed of the plant")
    p.add_argument("--out", default=None, help="output directory (default runs/<time>)")
    p.add_argument("--plant", choices=("sim", "can"), default="sim",
                   help="sim plant node, or CAN bridge + virtual ECU")
    p.add_argument("--params", default=None, help="bike parameter YAML (default Table I)")
    p.add_argument("--timeout", type=float, default=None,
                   help="give up after this many seconds of riding")
    p.add_argument("--mpc-config", default="improved",
                   help="MPC configuration: paper (Table III, Eq. 17 model), improved "
                   "(docs/improvements.md; default) or a bike_mpc YAML file")
    p.add_argument("--no-realtime", action="store_true",
                   help="run the control chain with normal scheduling (default: plant, "
                   "estimator, balance and MPC at SCHED_FIFO where permitted)")
    p.set_defaults(func=_cmd_run)

    p = subparsers.add_parser(
        "sim", help="one closed-loop run in process (plant 1 kHz, PID 100 Hz, MPC 10 Hz)",
        description="Ride a track with the controller cores composed in one process with "
        "exact timing (deterministic for a seed, far faster than real time).")
    p.add_argument("--track", default="short", help="built-in track name or a track file")
    p.add_argument("--speed-kmh", type=float, default=14.0, help="nominal speed [km/h]")
    p.add_argument("--seed", type=int, default=0, help="noise seed")
    p.add_argument("--params", default=None, help="bike parameter YAML (default Table I)")
    p.add_argument("--config", default="paper",
                   help="controller setup: paper, improved, or a setup YAML file")
    p.add_argument("--estimator", choices=("on", "off"), default="off",
                   help="on: controllers see the EKF fed by the sensors; off: the true state "
                   "with the paper's lean noise")
    p.add_argument("--json", action="store_true", help="print the metrics as one JSON object")
    p.add_argument("--plot", default=None, metavar="OUT.png",
                   help="draw paths, lean, steer and speed to this PNG")
    p.set_defaults(func=_cmd_sim)

    p = subparsers.add_parser(
        "experiment", help="the paper's Sec. V experiments (sweeps of speed and seed)",
        description="Sweep speeds 10-20 km/h and seeds on both built-in tracks in process, "
        "in parallel; write results.csv, summary.json, figures and report.md.")
    esub = p.add_subparsers(dest="experiment_cmd", required=True)
    for name, helptext in (("paper", "the paper's protocol with one configuration"),
                           ("compare", "the same sweep for several configurations")):
        q = esub.add_parser(name, help=helptext)
        if name == "paper":
            q.add_argument("--config", default="paper",
                           help="setup: paper, improved or a YAML file")
        else:
            q.add_argument("--configs", default="paper,improved",
                           help="comma-separated setups (names or files)")
        q.add_argument("--out", default=None, help="output directory (default runs/exp_<time>)")
        q.add_argument("--jobs", type=int, default=None, help="worker processes (cpu count)")
        q.add_argument("--speeds", default="10,12,14,16,18,20", help="km/h, comma-separated")
        q.add_argument("--seeds", type=int, default=10, help="seeds per speed on short")
        q.add_argument("--gokart-seeds", type=int, default=1, help="seeds per speed on gokart")
        q.add_argument("--tracks", default="gokart,short", help="tracks (names or files)")
        q.add_argument("--params", default=None, help="bike parameter YAML")
        q.add_argument("--estimator", choices=("on", "off"), default="off")
        q.add_argument("--no-progress", action="store_true", help="no progress bar")
        q.set_defaults(func=_cmd_experiment)

    from bike_sim.campaign import cli as campaign_cli

    campaign_cli.register(subparsers)


def add_bench_arguments(p: argparse.ArgumentParser) -> None:
    """Options of ``bike bench graph`` and ``bench/bench_graph.py``."""
    p.add_argument("--runs", type=int, default=3, help="graph runs (medians over them)")
    p.add_argument("--track", default="short", help="built-in track name or a track file")
    p.add_argument("--speed-kmh", type=float, default=14.0, help="nominal speed [km/h]")
    p.add_argument("--seed", type=int, default=0, help="plant seed of the first run (+1 each)")
    p.add_argument("--out", default=None, help="output directory (default runs/bench-graph-*)")
    p.add_argument("--timeout", type=float, default=None, help="ride at most this long [s]")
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
    p.add_argument("--ab", default=None, metavar="PROC.NAME=V1,V2[,...]",
                   help="side by side over the values of one parameter, e.g. "
                   "plant.imu_first=true,false (each seed once per value, interleaved)")


def _cmd_bench_graph(args: argparse.Namespace) -> int:
    from bike_sim.graph import parse_node_param_values, parse_node_params
    from bike_sim.run_analysis import bench_graph

    progress = None if args.json else (lambda line: print(line, file=sys.stderr))
    try:
        node_params = parse_node_params(getattr(args, "node_param", []))
        ab = parse_node_param_values(args.ab) if getattr(args, "ab", None) else None
        rep = bench_graph(args.runs, args.track, args.speed_kmh, args.seed, args.out,
                          args.timeout, progress, scheduling=args.scheduling,
                          executor=args.executor, node_params=node_params, ab=ab)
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
