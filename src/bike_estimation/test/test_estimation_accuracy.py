"""Accuracy and consistency with the bike_model plant, sensor models and paper noise."""

import numpy as np
import pytest
from scipy.stats import chi2

from bike_estimation import BikeEstimator, EstimatorConfig, load_config
from bike_estimation.scenario import run_filter, simulate, wrap

SIG0 = np.array([0.05, 0.05, 0.02, 0.05, 0.01, 0.02, 0.005, 0.1, 0.002, 0.002])


def _rms_deg(e):
    return float(np.degrees(np.sqrt(np.mean(e**2))))


@pytest.mark.parametrize("use_commands", [True, False])
def test_lean_and_heading_rms_on_short_track_at_14kmh(use_commands):
    """Recorded truth run: plant + PaperNoise disturbance (seed 0), SensorSuite defaults
    (RTK GNSS 2 cm, gyro 0.002 rad/s, accel 0.02 m/s^2, 4096-count steer encoder, 2048-count
    wheel encoder), driven by this package's lean PID + pure-pursuit controller on the truth.
    The filter starts from a perturbed state and uses the shipped config/estimator.yaml."""
    import os

    run = simulate("short", 14.0, seed=0, sensors="suite")
    assert run.completed and run.t[-1] > 30.0
    cfg = load_config(os.path.join(os.path.dirname(__file__), "..", "config", "estimator.yaml"))
    rng = np.random.default_rng(42)
    x0 = run.truth[0] + rng.normal(0.0, SIG0)
    est = BikeEstimator(None, cfg, x0=x0, P0=np.diag(SIG0**2), t0=0.0)
    tr = run_filter(run, est, use_commands=use_commands)
    e = tr.x - run.truth
    e[:, 2] = wrap(e[:, 2])
    settled = slice(100, None)         # after the first second
    lean, heading = _rms_deg(e[settled, 4]), _rms_deg(e[settled, 2])
    pos = float(np.sqrt(np.mean(e[settled, 0] ** 2 + e[settled, 1] ** 2)))
    print(f"short@14 commands={use_commands}: lean RMS {lean:.4f} deg, heading RMS "
          f"{heading:.4f} deg, pos RMS {pos:.4f} m")
    assert lean < 0.5
    assert heading < 2.0
    assert np.degrees(np.abs(run.truth[:, 4])).max() > 10.0   # the run really leans
    for s in est.stats.values():
        assert s.rejected_gate <= 0.001 * s.accepted + 1


def test_average_nees_over_20_seeds_is_inside_chi2_95_bounds():
    """Matched scenario: the plant with the Sec. V-A disturbance (0.701 rad/s, 10 ms hold)
    and the filter's own measurement models with white noise of exactly the configured sigmas
    (``sensors="model"``), constant gyro biases, initial errors drawn from P0.  The filter's
    only process noise is the steer-rate disturbance (PSD 0.701^2 * 0.01); the other Q terms
    are set to ~0 because the simulation has no other process noise.  The time-averaged
    ensemble NEES (10 states, 20 runs) must lie in chi2.ppf([0.025, 0.975], 200) / 20 and at
    least 85 % of the per-step ensemble averages as well."""
    mn = {"gyro": 0.003, "accel": 0.03, "steer": 0.0006, "wheel": 0.035, "gnss": 0.05}
    cfg = EstimatorConfig(q_pos=1e-10, q_psi=1e-10, q_v=1e-10, q_phi_ddot=1e-10, q_bias=1e-12,
                          gnss_min_sigma_m=1e-6, gyro_sigma=mn["gyro"],
                          accel_sigma=mn["accel"], steer_sigma=mn["steer"],
                          wheel_sigma=mn["wheel"])
    n_runs, n_x = 20, 10
    nees = []
    for seed in range(n_runs):
        run = simulate("short", 14.0, seed=seed, duration=6.0, sensors="model",
                       model_noise=mn, gnss_enu=True, gyro_bias=(0.001, -0.001))
        rng = np.random.default_rng(seed + 500)
        x0 = run.truth[0] + rng.normal(0.0, SIG0)
        est = BikeEstimator(None, cfg, x0=x0, P0=np.diag(SIG0**2), t0=0.0)
        tr = run_filter(run, est)
        e = tr.x - run.truth
        e[:, 2] = wrap(e[:, 2])
        nees.append(np.einsum("ni,nij,nj->n", e, np.linalg.inv(tr.P), e))
    avg = np.mean(nees, axis=0)
    lo, hi = chi2.ppf([0.025, 0.975], n_runs * n_x) / n_runs
    frac = float(np.mean((avg > lo) & (avg < hi)))
    print(f"ANEES {avg.mean():.2f} in [{lo:.2f}, {hi:.2f}], {100 * frac:.1f} % of steps inside")
    assert lo < avg.mean() < hi
    assert frac > 0.85
