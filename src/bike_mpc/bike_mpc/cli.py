"""``bike`` subcommands of bike_mpc (see ``bike_common/cli.py``).

``register_bench(bench_subparsers)`` adds ``bike bench mpc [--json]``; ``bike_common``'s
``bench`` group collects it. bike_mpc has no top-level command, so ``register`` adds
nothing. Heavy imports happen in the handler.
"""

from __future__ import annotations

import argparse


def _cmd_bench_mpc(args: argparse.Namespace) -> int:
    from .bench import run_from_args

    return run_from_args(args)


def register_bench(bench_subparsers) -> None:
    """Add ``mpc`` to the ``bike bench`` subparsers."""
    from .bench import add_arguments

    p = bench_subparsers.add_parser(
        "mpc", help="MPC step vs bare OSQP solve vs cvxpy (DPP), Hp = 10 and 50")
    add_arguments(p)
    p.set_defaults(func=_cmd_bench_mpc)


def register(subparsers) -> None:  # noqa: ARG001 - the convention's hook, nothing to add
    """bike_mpc has no top-level subcommand (its benchmark is under ``bike bench``)."""
