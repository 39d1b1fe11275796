"""``bike tune-pid``: PSO tuning of the balance PID (Eq. 15-16); ``bike bench balance``: the
balance-node latency and jitter benchmark (:mod:`bike_balance.bench`).

Registered into the single ``bike`` command by ``bike_common/cli.py`` through
:func:`register` and :func:`register_bench`; also runnable as
``python -m bike_balance.cli tune-pid ...``. Heavy imports happen inside the handlers.
"""

from __future__ import annotations

import argparse
import json
import sys

__all__ = ["register", "register_bench", "main"]


def _int_at_least(minimum: int):
    def parse(text: str) -> int:
        n = int(text)
        if n < minimum:
            raise argparse.ArgumentTypeError(f"must be >= {minimum}, got {n}")
        return n

    return parse


_positive_int = _int_at_least(1)


def _cmd_tune_pid(args: argparse.Namespace) -> int:
    from bike_common.progress import progress_bar

    from .tuning import tune_pid

    with progress_bar(total=args.iterations, unit="it", desc="PSO") as bar:
        def on_iteration(it, best):
            bar.update(1)
            bar.set_postfix_str(f"cost {best:.4e}", refresh=False)

        res = tune_pid(seed=args.seed, iterations=args.iterations, swarm=args.swarm,
                       v_kmh=args.speed_kmh, stall_iterations=args.stall,
                       on_iteration=on_iteration)
    if args.json:
        print(json.dumps(res.summary()))
        return 0
    print(f"PSO (Eq. 15-16) at {args.speed_kmh:g} km/h, seed {res.seed}, swarm {res.swarm}, "
          f"chi {res.chi:.4f}: {res.iterations} iterations ({res.stop_reason}), "
          f"{res.evaluations} evaluations, {res.wall_time_s:.2f} s")
    print(f"{'':10s}{'tuned':>14s}{'Table II':>14s}")
    t2 = (-82.6193, -69.4433, -22.4138, 234.4655)
    for name, val, ref in zip(("Kp", "Ki", "Kd", "N"), (res.Kp, res.Ki, res.Kd, res.N), t2,
                              strict=True):
        print(f"{name:10s}{val:14.4f}{ref:14.4f}")
    print(f"{'w_c rad/s':10s}{res.crossover_rad_s:14.4f}{res.table2_crossover_rad_s:14.4f}")
    print(f"{'itae_q':10s}{res.itae_q:14.4e}{res.table2_itae_q:14.4e}")
    print(f"{'itae_l':10s}{res.itae_l:14.4e}{res.table2_itae_l:14.4e}")
    print(f"{'cost':10s}{res.cost:14.4e}{res.table2_cost:14.4e}")
    return 0


def register(subparsers) -> None:
    """Add ``tune-pid`` to a ``bike`` subparsers object."""
    p = subparsers.add_parser(
        "tune-pid", help="tune the balance PID by PSO (Eq. 15-16) and compare with Table II",
        description="Particle swarm optimisation of Eq. 15 (constriction Eq. 16) at the design "
        "speed; prints the gains, the crossover, the cost and the Table II cost.")
    p.add_argument("--seed", type=int, required=True, help="seed of the PSO random generator")
    p.add_argument("--iterations", type=_positive_int, default=1000,
                   help="maximum iterations (default 1000, as in the paper)")
    p.add_argument("--swarm", type=_int_at_least(2), default=40, help="swarm size (default 40)")
    p.add_argument("--speed-kmh", type=float, default=14.0,
                   help="design speed in km/h (default 14)")
    p.add_argument("--stall", type=_positive_int, default=60,
                   help="stop after this many iterations without improvement (default 60)")
    p.add_argument("--json", action="store_true",
                   help='print {"Kp","Ki","Kd","N","crossover_rad_s","cost","table2_cost"}')
    p.set_defaults(func=_cmd_tune_pid)


def _cmd_bench_balance(args: argparse.Namespace) -> int:
    from .bench import handle

    return handle(args)


def register_bench(bench_subparsers) -> None:
    """Add ``balance`` to ``bike bench``."""
    p = bench_subparsers.add_parser(
        "balance", help="balance_node state -> command latency (p50/p99 ms) vs a minimal relay, "
        "and command period jitter",
        description="Starts balance_node, a minimal relay and a 100 Hz driver on a fresh "
        "ROS_DOMAIN_ID and measures the round trips side by side (bike_balance.bench).")
    from .bench import add_arguments  # light: the bench's heavy imports are in run_bench

    add_arguments(p)
    p.set_defaults(func=_cmd_bench_balance)


def main(argv: list[str] | None = None) -> int:
    """``python -m bike_balance.cli tune-pid ...``."""
    parser = argparse.ArgumentParser(prog="bike_balance", description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    register(sub)
    args = parser.parse_args(argv)
    if getattr(args, "func", None) is None:
        parser.print_help()
        return 2
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
