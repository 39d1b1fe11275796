"""Plant registry: a plant name of the spec -> how one case is simulated.

Each entry is called as ``run(track, speed_kmh, seed, setup, params, plant_params, **options)``
with the nominal ``params`` (controllers, estimator), the perturbed ``plant_params`` (the
simulated bike) and the options ``estimator``, ``delay_ms``, ``noise_scale``, ``mu``,
``t_max``; it returns a :class:`bike_sim.batch.SimResult`. Adding a plant is one entry here.
"""

from __future__ import annotations

from . import simapi


def _pointmass(track, speed_kmh, seed, setup, params, plant_params, **options):
    return simapi.simulate(track, speed_kmh, seed, setup, params, plant_params=plant_params,
                           **options)


#: available plants
PLANTS = {"pointmass": _pointmass}
#: plants the spec knows but that do not exist yet (a one-line error, exit 2)
PLANNED = ("whipple",)


def check_plant(name) -> str:
    """``name`` if it is an available plant, else ValueError with a one-line message."""
    if name in PLANTS:
        return name
    if name in PLANNED:
        raise ValueError(f"plant {name!r} is not available yet")
    raise ValueError(f"unknown plant {name!r} (available: {', '.join(sorted(PLANTS))})")


def get_plant(name):
    return PLANTS[check_plant(name)]
