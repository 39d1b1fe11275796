"""The plant choice of the in-process runs (``bike sim``, ``bike experiment``): the
``--plant``, ``--whipple-params`` and ``--mu`` options and their check."""

from __future__ import annotations

import argparse


def check_plant_args(args) -> None:
    """Raise ValueError (one line) for a bad ``--mu`` or ``--whipple-params``."""
    import math

    if args.mu is not None and not (math.isfinite(args.mu) and args.mu > 0):
        raise ValueError(f"--mu must be > 0, got {args.mu}")
    if args.plant == "whipple":
        from bike_model.whipple_params import WhippleParamsError, resolve

        try:
            resolve(args.whipple_params)
        except WhippleParamsError as exc:
            raise ValueError(f"--whipple-params: {exc}") from None


def add_plant_arguments(p: argparse.ArgumentParser) -> None:
    """``--plant pointmass|whipple``, ``--whipple-params``, ``--mu`` (in-process runs)."""
    p.add_argument("--plant", choices=("pointmass", "whipple"), default="pointmass",
                   help="plant model: pointmass (Eq. 5-7, what the controllers were designed "
                   "on) or whipple (Carvallo-Whipple multibody bicycle, docs/whipple.md)")
    p.add_argument("--whipple-params", default="paper", metavar="paper|benchmark|FILE",
                   help="Whipple parameter set (default paper)")
    p.add_argument("--mu", type=float, default=None,
                   help="tyre-road friction coefficient: the Whipple plant's tyres (default 0.7, "
                   "the paper's Adams model) or the point mass's friction check (default none)")
