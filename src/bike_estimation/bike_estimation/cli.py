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
    from bike_common.cli import number_at_least

    p.add_argument("--duration", type=number_at_least(0.0, strict=True), default=30.0,
                   help="simulated seconds")
    p.add_argument("--repeats", type=number_at_least(1, int), default=3,
                   help="replays of the recorded run")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=_handler)
