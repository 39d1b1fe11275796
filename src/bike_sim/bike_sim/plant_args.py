"""The plant choice: the ``--plant`` (in-process runs: ``bike sim``, ``bike experiment``) or
``--plant-model`` (graph runs: ``bike run``, ``bike faults run``, where ``--plant`` picks sim
or CAN) option, ``--whipple-params`` and ``--mu``, and their check."""

from __future__ import annotations

import argparse

#: the friction coefficients a plant accepts (plant_node's ``mu`` parameter range)
MU_RANGE = (0.05, 2.0)


def check_plant_args(args, dest: str = "plant") -> None:
    """Raise ValueError (one line) for a bad ``--mu`` or ``--whipple-params``; ``dest`` is the
    attribute of the plant-model option (``plant`` or ``plant_model``)."""
    import math

    lo, hi = MU_RANGE
    if args.mu is not None and not (math.isfinite(args.mu) and lo <= args.mu <= hi):
        raise ValueError(f"--mu must be in [{lo:g}, {hi:g}], got {args.mu}")
    if getattr(args, dest) == "whipple":
        from bike_model.whipple_params import WhippleParamsError, resolve

        try:
            resolve(args.whipple_params)
        except WhippleParamsError as exc:
            raise ValueError(f"--whipple-params: {exc}") from None


def add_plant_arguments(p: argparse.ArgumentParser, option: str = "--plant") -> None:
    """``--plant pointmass|whipple`` (or ``option``), ``--whipple-params``, ``--mu``."""
    p.add_argument(option, choices=("pointmass", "whipple"), default="pointmass",
                   help="plant model: pointmass (Eq. 5-7, what the controllers were designed "
                   "on) or whipple (Carvallo-Whipple multibody bicycle, docs/whipple.md)")
    p.add_argument("--whipple-params", default="paper", metavar="paper|benchmark|FILE",
                   help="Whipple parameter set (default paper)")
    p.add_argument("--mu", type=float, default=None,
                   help="tyre-road friction coefficient: the Whipple plant's tyres (default 0.7, "
                   "the paper's Adams model) or the point mass's friction check (default none)")
