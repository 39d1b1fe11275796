"""A ride's evaluation from its recording alone: metrics, timing, rates, the figure."""

from __future__ import annotations

import json
import math
from pathlib import Path

from bike_bringup.graph_spec import RunResult


def readable_recording(result: RunResult) -> Path:
    """The run's MCAP, or, when it is unfinished (the recorder did not get to write its
    summary: killed, or stopped by the 10 s stop timeout), its complete records salvaged to
    ``run.salvaged.mcap`` (bike_bag.salvage); ``result.recording`` then says so.
    Raises ValueError when neither reads."""
    from bike_bag.bagfile import BagError
    from bike_bag.salvage import readable

    try:
        path, why = readable(result.mcap)
    except BagError as exc:
        raise ValueError(str(exc)) from None
    if why is not None:
        result.recording = f"salvaged ({why})"
    return path


def evaluate(result: RunResult, track: str, wall_time_s: float = math.nan,
             plot: bool = True) -> dict:
    """Metrics, timing and rates from the run's MCAP; writes metrics.json (+ trajectory.png)."""
    from bike_bringup import run_plot
    from bike_bringup.bench_figures import bench_figures
    from bike_bringup.recording import read_run
    from bike_bringup.run_metrics import metrics, rates, timing, tyre_figures, write_metrics
    from bike_bringup.start_metrics import start_figures
    from bike_model.track import load_track

    traj = load_track(track)
    mcap = readable_recording(result)
    run = read_run(mcap)
    m = metrics(run, traj, wall_time_s)
    result.figures = bench_figures(mcap, Path(result.out_dir) / "logs")
    result.timing = timing(run, result.figures)
    result.rates = rates(run)
    result.counts = dict(run.counts)
    result.metrics = write_metrics(
        result.out_dir / "metrics.json", m,
        {**tyre_figures(mcap), "reason": result.reason, "exit_codes": result.exit_codes,
         "recording": result.recording,
         "cross_track_max_m": m.cross_track_max_m, "timing": result.timing,
         "start": start_figures(mcap)})   # the readable file, as every reader here
    if plot:
        run_plot.plot(run, traj, result.out_dir / "trajectory.png",
                      f"{traj.name} at {json.dumps(round(m.sim_time_s, 1))} s")
    return result.metrics
