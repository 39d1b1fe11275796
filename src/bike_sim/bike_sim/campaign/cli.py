"""``bike campaign run SPEC.yaml --out DIR [--local-workers N | --cluster ADDRESS] [--json]``."""

from __future__ import annotations

import argparse
import json
import sys
import time

__all__ = ["register", "main"]


def _cmd_run(args: argparse.Namespace) -> int:
    from .backends import BackendError, make_backend
    from .run import run_campaign
    from .spec import SpecError, load_spec
    from .store import StoreError

    try:
        spec = load_spec(args.spec)
        backend = make_backend(args.local_workers, args.cluster)
    except (SpecError, ValueError) as exc:
        print(f"error: {' '.join(str(exc).split())}", file=sys.stderr)
        return 2
    out = args.out or f"runs/campaign_{spec.name}_{time.strftime('%Y%m%d-%H%M%S')}"
    try:
        summary = run_campaign(spec, out, backend, resume=args.resume,
                               progress=not args.no_progress)
    except StoreError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except BackendError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print(f"interrupted: the finished cases are in {out}/cases; the same command with "
              "--resume runs the rest", file=sys.stderr)
        return 130
    if args.json:
        print(json.dumps({k: summary[k] for k in ("cases", "completed", "failed_cases",
                                                   "wall_time_s", "results")}))
    else:
        print(f"{spec.name}: {summary['cases']} cases ({summary['ran']} run now), "
              f"{summary['completed']} completed, {summary['failed_cases']} not completed, "
              f"{summary['wall_time_s']:.1f} s; wrote {out}/results.parquet, results.csv, "
              "summary.json, report.md")
    return 0


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "campaign", help="robustness campaigns: sweeps and Monte Carlo of the in-process loop",
        description="Run a campaign spec (configs, plants, tracks, speeds, seeds and "
        "perturbation factors) on a local process pool or a Dask cluster; one result row per "
        "case (Parquet, CSV), summary.json and report.md (docs/campaigns.md).")
    sub = p.add_subparsers(dest="campaign_cmd", required=True)
    q = sub.add_parser("run", help="run (or --resume) a campaign")
    q.add_argument("spec", help="campaign spec YAML")
    q.add_argument("--out", default=None, help="output directory (default runs/campaign_*)")
    ex = q.add_mutually_exclusive_group()
    ex.add_argument("--local-workers", type=int, default=None, metavar="N",
                    help="local worker processes (default: cpu count)")
    ex.add_argument("--cluster", default=None, metavar="ADDRESS",
                    help="Dask scheduler tcp://HOST:PORT, or local:N for a LocalCluster of N "
                    "workers on 127.0.0.1")
    q.add_argument("--resume", action="store_true",
                   help="finish the campaign in --out: run only the cases without a result")
    q.add_argument("--json", action="store_true",
                   help='print {"cases", "completed", "failed_cases", "wall_time_s", '
                   '"results"}')
    q.add_argument("--no-progress", action="store_true", help="no progress bar")
    q.set_defaults(func=_cmd_run)


def main(argv=None) -> int:
    """``python -m bike_sim.campaign.cli run ...`` (the same as ``bike campaign``)."""
    parser = argparse.ArgumentParser(prog="bike")
    register(parser.add_subparsers(dest="command", required=True))
    args = parser.parse_args(["campaign", *(sys.argv[1:] if argv is None else argv)])
    return args.func(args)


if __name__ == "__main__":
    sys.exit(main())
