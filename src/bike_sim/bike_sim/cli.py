"""``bike run``: the node graph as separate processes (see :mod:`bike_sim.graph`)."""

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
                    timeout_s=args.timeout)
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
    p.set_defaults(func=_cmd_run)
