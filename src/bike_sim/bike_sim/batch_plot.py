"""The figure of one in-process run (``bike sim --plot``): paths, lean, steer and speed."""

from __future__ import annotations

import numpy as np

from bike_sim.batch import SimResult


def plot_run(result: SimResult, traj, out_png, title: str = "") -> None:
    """Reference and ridden path over the track; lean, steer and speed over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(12, 7))
    ax = fig.add_subplot(1, 2, 1)
    ax.plot(traj.xy[:, 0], traj.xy[:, 1], color="0.7", lw=6, label="track", zorder=1)
    if len(result.ref_xy):
        ax.plot(result.ref_xy[:, 0], result.ref_xy[:, 1], "r--", lw=1, label="reference")
    ax.plot(result.truth[:, 0], result.truth[:, 1], "b-", lw=1, label="bike")
    if result.fell:
        ax.plot(*result.truth[-1, :2], "kx", ms=12, mew=3, label="fall")
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend(loc="best", fontsize=8)
    m = result.metrics
    ax.set_title(title or f"{result.track} {result.speed_kmh:g} km/h seed {result.seed} "
                 f"({result.setup})\nMSE {m.mse:.4f} m^2, Hausdorff {m.hausdorff_m:.2f} m, "
                 f"{'completed' if m.completed else 'NOT completed'}", fontsize=9)
    t = result.t
    ax1 = fig.add_subplot(3, 2, 2)
    ax1.plot(t, np.degrees(result.truth[:, 4]), label="lean")
    ax1.plot(t, np.degrees(result.phi_ref), "--", label="lean setpoint")
    ax1.set_ylabel("deg")
    ax1.legend(fontsize=8)
    ax2 = fig.add_subplot(3, 2, 4, sharex=ax1)
    ax2.plot(t, np.degrees(result.truth[:, 6]), label="steer")
    ax2.set_ylabel("steer [deg]")
    ax3 = fig.add_subplot(3, 2, 6, sharex=ax1)
    ax3.plot(t, result.truth[:, 3] * 3.6, label="speed")
    ax3.plot(t, result.v_cmd * 3.6, "--", label="command")
    ax3.set_ylabel("km/h")
    ax3.set_xlabel("t [s]")
    ax3.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out_png, dpi=110)
    plt.close(fig)
