"""The figure of a graph run: paths, lean, steer and speed (trajectory.png)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from bike_bringup.recording import RunData
from bike_model.trajectory import Trajectory


def plot(run: RunData, traj: Trajectory, out_png: str | Path, title: str = "") -> None:
    """Reference and ridden path over the track; lean, steer and speed over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pos_t, pos = (run.truth_t, run.truth) if len(run.truth_t) else (run.state_t, run.state)
    fig = plt.figure(figsize=(12, 7))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(traj.xy[:, 0], traj.xy[:, 1], "r-", lw=1, label="reference")
    ax.plot(pos[:, 0], pos[:, 1], "b-", lw=1, label="bike")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    ax.set_title(title or traj.name)
    t0 = pos_t[0] if len(pos_t) else 0.0
    for i, (col, label) in enumerate(((4, "lean phi [deg]"), (6, "steer delta [deg]"))):
        a = fig.add_subplot(3, 2, 2 * (i + 1))
        a.plot(pos_t - t0, np.degrees(pos[:, col]), lw=0.8)
        if col == 4 and len(run.tracking_t):
            a.plot(run.tracking_t - t0, np.degrees(run.lean_setpoint), "k--", lw=0.8,
                   label="setpoint")
            a.legend(fontsize=7)
        a.set_ylabel(label)
    a = fig.add_subplot(3, 2, 6)
    a.plot(pos_t - t0, pos[:, 3] * 3.6, lw=0.8, label="speed")
    if len(run.tracking_t):
        a.plot(run.tracking_t - t0, run.speed_cmd * 3.6, "k--", lw=0.8, label="command")
    a.set_ylabel("speed [km/h]")
    a.set_xlabel("t [s]")
    a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
