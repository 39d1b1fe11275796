"""Choosing the plant: the point-mass model (Eq. 5-7, :mod:`bike_model.plant`) or the
Carvallo-Whipple multibody bicycle (:mod:`bike_model.whipple`), behind one interface.

Both take the steer-rate command (through the Eq. 11 motor) and the speed command (through the
drive model) and expose ``state`` as ``[x, y, psi, v, phi, phi_dot, delta, delta_dot]`` in the
point-mass conventions, ``t``, ``fallen`` and ``fall_reason``, ``v_dot``, ``distance``,
``last_input``, ``step()``, ``advance()`` and ``reset()``. The Whipple plant adds the contact
forces and friction use (``contact``, ``friction_use``) and the rear frame's heading rates for
the IMU (``psi_rates``).
"""

from __future__ import annotations

import math

from .params import BikeParams
from .plant import Plant

__all__ = ["PLANT_MODELS", "make_plant", "check_plant_model"]

PLANT_MODELS = ("pointmass", "whipple")


def check_plant_model(name: str) -> str:
    """``name`` if it is a plant model, else ``ValueError`` with the choices (one line)."""
    if name not in PLANT_MODELS:
        raise ValueError(f"unknown plant model '{name}' (choices: {', '.join(PLANT_MODELS)})")
    return name


def make_plant(model: str = "pointmass", params: BikeParams | None = None, dt: float = 1e-3,
               disturbance=None, whipple="paper", mu: float = 0.7):
    """A plant of the chosen ``model``.

    ``whipple`` (parameter set name, YAML file or mapping) and ``mu`` (tyre-road friction)
    apply to the Whipple plant; the point-mass plant has no tyres (``mu`` is checked only).
    """
    check_plant_model(model)
    if not (isinstance(mu, (int, float)) and math.isfinite(mu) and mu > 0):
        raise ValueError(f"mu must be a number > 0, got {mu!r}")
    if model == "pointmass":
        return Plant(params, dt=dt, disturbance=disturbance)
    from .whipple import WhipplePlant

    return WhipplePlant(params, dt=dt, disturbance=disturbance, whipple=whipple, mu=float(mu))
