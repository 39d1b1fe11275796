"""Plant registry: a plant name of the spec -> how one case is simulated.

Each entry is called as ``run(track, speed_kmh, seed, setup, scales, **options)`` with the
case's bike scales (``mass_scale``, ``com_height_scale``, ``trail_scale``) and the options
``estimator``, ``delay_ms``, ``noise_scale``, ``mu``, ``t_max``; it builds the perturbed bike
of its plant (the controllers and the estimator keep the nominal Table I parameters) and
returns a :class:`bike_sim.batch.SimResult`. Adding a plant is one entry here.
"""

from __future__ import annotations

from dataclasses import replace

from . import simapi


def pointmass_params(scales: dict):
    """The point-mass bike (Table I) with ``m``, ``h`` and ``c`` scaled."""
    p = simapi.BikeParams()
    return replace(p, m=p.m * scales["mass_scale"], h=p.h * scales["com_height_scale"],
                   c=p.c * scales["trail_scale"])


#: benchmark names of the masses and inertias (scaled together: the same shapes, denser)
_MASS_KEYS = ("mR", "mB", "mH", "mF", "IRxx", "IRyy", "IBxx", "IByy", "IBzz", "IBxz",
              "IHxx", "IHyy", "IHzz", "IHxz", "IFxx", "IFyy")


def whipple_params(scales: dict) -> dict:
    """The ``paper`` Whipple set with every mass and inertia scaled by ``mass_scale``, the rear
    frame's and the front assembly's centre-of-mass heights (``zB``, ``zH``; the wheels stay)
    by ``com_height_scale`` and the trail ``c`` by ``trail_scale``."""
    base = dict(simapi.whipple_set("paper"))
    for k in _MASS_KEYS:
        base[k] *= scales["mass_scale"]
    base["zB"] *= scales["com_height_scale"]
    base["zH"] *= scales["com_height_scale"]
    base["c"] *= scales["trail_scale"]
    return base


def _pointmass(track, speed_kmh, seed, setup, scales, **options):
    return simapi.simulate(track, speed_kmh, seed, setup, None, plant="pointmass",
                           plant_params=pointmass_params(scales), **options)


def _whipple(track, speed_kmh, seed, setup, scales, **options):
    return simapi.simulate(track, speed_kmh, seed, setup, None, plant="whipple",
                           whipple_params=whipple_params(scales), **options)


#: available plants
PLANTS = {"pointmass": _pointmass, "whipple": _whipple}


def check_plant(name) -> str:
    """``name`` if it is an available plant, else ValueError with a one-line message."""
    if name in PLANTS:
        return name
    raise ValueError(f"unknown plant {name!r} (available: {', '.join(sorted(PLANTS))})")


def get_plant(name):
    return PLANTS[check_plant(name)]
