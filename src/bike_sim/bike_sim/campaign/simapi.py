"""The simulation API the campaign uses: the one place that imports it.

When the simulation moves (e.g. to another package), re-point these imports; nothing else in
:mod:`bike_sim.campaign` imports ``bike_sim.batch`` or the track and parameter modules.
"""

from __future__ import annotations

from bike_model.params import BikeParams, ParamsError
from bike_model.track import TrackError, load_track
from bike_model.track_builder import TrackBuilder
from bike_model.trajectory import Trajectory
from bike_model.whipple_params import resolve as whipple_set
from bike_sim.batch import simulate
from bike_sim.sim_setup import NAMED_SETUPS, SimSetupError, load_setup

__all__ = ["BikeParams", "ParamsError", "TrackBuilder", "TrackError", "Trajectory", "load_track",
           "NAMED_SETUPS", "SimSetupError", "load_setup", "simulate", "simulate_imports",
           "whipple_set"]


def simulate_imports() -> None:
    """Import the modules :func:`simulate` imports on its first call (controllers, plant,
    estimator, metrics) and load the Whipple bicycle's compiled code."""
    import bike_balance.pid  # noqa: F401
    import bike_estimation.ekf  # noqa: F401
    import bike_model.metrics  # noqa: F401
    import bike_model.sim_plant  # noqa: F401
    import bike_mpc.tracker  # noqa: F401
    from bike_model.whipple_codegen import ensure_built

    ensure_built()
