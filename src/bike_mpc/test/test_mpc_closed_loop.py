"""Closed loop in process: bike_model plant (1 kHz RK4), bike_balance PID (100 Hz), MPC (10 Hz).

Paper noise (Sec. V-A, seeded): steer-rate input disturbance and lean measurement noise. The
MPC's state is the plant's (ground truth) plus the PID's terms mapped to Eq. 17 states.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from bike_balance.pid import BalancePid
from bike_model.linear import TABLE2_GAINS
from bike_model.metrics import mse_eq24
from bike_model.noise import PaperNoise
from bike_model.params import BikeParams
from bike_model.plant import Plant, upright_state
from bike_model.track import load_track
from bike_mpc.config import MpcConfig
from bike_mpc.state import state_from_plant
from bike_mpc.tracker import MpcTracker


def simulate(track, kmh, seed, config=None, t_max=400.0):
    """Run until the goal, a fall or ``t_max``; return (plant, results, bike_xy)."""
    v = kmh / 3.6
    cfg = (config or MpcConfig()).with_speed(v)
    traj = load_track(track)
    trk = MpcTracker(BikeParams(), TABLE2_GAINS, cfg)
    trk.set_path(traj)
    noise = PaperNoise(seed)
    plant = Plant(BikeParams(), dt=1e-3, disturbance=noise.disturbance)
    plant.reset(upright_state(v, x=traj.xy[0, 0], y=traj.xy[0, 1], psi=traj.psi[0]))
    pid = BalancePid(TABLE2_GAINS)
    results, bike_xy = [], []
    phi_ref, v_cmd = 0.0, v
    for i in range(int(round(t_max / 0.01))):
        s = plant.state
        if i % 10 == 0:  # MPC at 10 Hz
            diag = pid.diagnostics if i else None
            res = trk.step(state_from_plant(s, diag, TABLE2_GAINS), plant.t)
            results.append(res)
            bike_xy.append(s[:2])
            phi_ref, v_cmd = res.phi_ref, res.v_cmd
            if res.goal_reached:
                break
        u = pid.update(phi_ref, s[4] + noise.lean_noise(), s[6], 0.01)  # PID at 100 Hz
        plant.advance(u, v_cmd, 0.01)  # plant at 1 kHz
        if plant.fallen:
            break
    return plant, results, np.array(bike_xy)


@pytest.mark.parametrize("track,seed", [("short", 1), ("gokart", 2)])
def test_track_completed_at_14_kmh_without_fall(track, seed):
    plant, results, bike_xy = simulate(track, 14.0, seed)
    assert not plant.fallen
    assert results[-1].goal_reached and results[-1].status == "goal"
    solved = [r for r in results if r.status != "goal"]
    assert all(r.status == "solved" for r in solved)
    cross = np.array([r.cross_track_m for r in solved])
    assert np.abs(cross).max() < 0.3
    # every applied input and move within the hard bounds
    cfg = MpcConfig()
    u = np.array([[r.v_cmd, r.phi_ref] for r in solved])
    assert np.all(u >= cfg.u_min) and np.all(u <= cfg.u_max)
    du = np.diff(np.vstack([cfg.u_ref, u]), axis=0)
    assert np.all(du >= np.array(cfg.du_min) - 1e-12) and np.all(du <= np.array(cfg.du_max) + 1e-12)
    # the time-indexed schedule is kept: Eq. 24 with the reference handed to the MPC
    ref_xy = np.array([r.reference_xy[0] for r in solved])
    t_run = len(solved) * 0.1
    assert mse_eq24(bike_xy[:len(solved)], ref_xy, 0.1, t_run) < 0.01  # m^2
    assert math.isfinite(sum(r.cost for r in solved))


def test_bounds_on_the_outputs_as_printed_make_the_bike_slow_down():
    """Eq. 23 literally (x <= 0.1 m on the bike-frame output): with the exact penalty the
    MPC brakes to v_min at the move bound; that is why the default bounds the error."""
    cfg = MpcConfig(output_bounds_on="output")
    plant, results, _ = simulate("short", 14.0, 1, cfg, t_max=2.0)
    v = np.array([r.v_cmd for r in results])
    v_nom = 14.0 / 3.6
    np.testing.assert_allclose(np.diff(v[:9]), -0.2, atol=1e-3)
    assert v[-1] == pytest.approx(0.5 * v_nom, abs=0.05)
    assert all(r.slack_max > 0.1 for r in results)
