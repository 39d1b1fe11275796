"""``bike bench estimator``: the estimator cost benchmark (:mod:`bike_estimation.bench`).

Registered into the single ``bike`` command by ``bike_common/cli.py`` through
:func:`register_bench`.  Heavy imports happen inside the handler.
"""

from __future__ import annotations

__all__ = ["register_bench"]


def _handler(args) -> int:
    from .bench import handle

    return handle(args)


def register_bench(bench_subparsers) -> None:
    """Add ``estimator`` to ``bike bench``."""
    p = bench_subparsers.add_parser(
        "estimator", help="EKF cost per IMU message (p50/p99 ms) and share of the 10 ms cycle")
    p.add_argument("--duration", type=float, default=30.0, help="simulated seconds (30)")
    p.add_argument("--repeats", type=int, default=3, help="replays of the recorded run (3)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_handler)
