"""The simulation API the campaign uses: the one place that imports it.

When the simulation moves (e.g. to another package), re-point these imports; nothing else in
:mod:`bike_sim.campaign` imports ``bike_sim.batch`` or the track and parameter modules.
"""

from __future__ import annotations

from bike_model.params import BikeParams, ParamsError
from bike_model.track import TrackBuilder, TrackError, Trajectory, load_track
from bike_sim.batch import NAMED_SETUPS, SimSetupError, load_setup, simulate

__all__ = ["BikeParams", "ParamsError", "TrackBuilder", "TrackError", "Trajectory", "load_track",
           "NAMED_SETUPS", "SimSetupError", "load_setup", "simulate", "simulate_imports"]


def simulate_imports() -> None:
    """Import the modules :func:`simulate` imports on its first call (controllers, plant,
    estimator, metrics)."""
    import bike_balance.pid  # noqa: F401
    import bike_estimation.ekf  # noqa: F401
    import bike_model.metrics  # noqa: F401
    import bike_mpc.tracker  # noqa: F401
    import bike_sim.sim_plant  # noqa: F401
