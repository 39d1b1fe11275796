"""Sampled-data closed loop: :class:`~bike_balance.pid.BalancePid` with the nonlinear plant.

The controller runs every ``Ts = 0.01 s`` on the lean measurement (plus the paper's noise,
Sec. V-A) and the steer angle; its command is zero-order held over the following
``Ts / plant_dt`` plant steps (RK4 at 1 kHz, ``bike_model.plant.Plant``), with the paper's
steer-rate input disturbance added inside the plant. Pure Python, no rclpy: this is the
in-process equivalent of balance node + plant node.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from .pid import BalancePid

__all__ = ["BalanceRun", "run_balance"]


@dataclass
class BalanceRun:
    """Samples at the controller rate (``k Ts``, k = 0..n-1) of one closed-loop run.

    Attributes
    ----------
    t, phi, phi_ref, delta, u : ndarray
        Time (s), true lean (rad), setpoint (rad), steer angle (rad), command (rad/s).
    fallen : bool
        The plant latched a fall.
    fall_time : float
        Time of the first sample with the fall latched (NaN if none).
    saturated_fraction : float
        Fraction of samples whose command was limited.
    """

    t: np.ndarray
    phi: np.ndarray
    phi_ref: np.ndarray
    delta: np.ndarray
    u: np.ndarray
    fallen: bool
    fall_time: float
    saturated_fraction: float


def run_balance(pid: BalancePid, v: float, duration: float = 60.0, phi0: float = 0.0,
                seed: int | None = None, phi_ref: float | Callable[[float], float] = 0.0,
                plant_dt: float = 1e-3, params=None, stop_on_fall: bool = True) -> BalanceRun:
    """Simulate the balance loop at constant speed.

    Parameters
    ----------
    pid : BalancePid
        Controller (reset here); its ``options.Ts`` is the sample time.
    v : float
        Speed, m/s (also the speed command).
    duration : float
        Simulated time, s.
    phi0 : float
        Initial lean, rad.
    seed : int or None
        Seed of ``bike_model.noise.PaperNoise`` (disturbance + lean noise); None: no noise.
    phi_ref : float or callable
        Lean setpoint, rad, constant or ``t -> rad``.
    plant_dt : float
        Plant RK4 step, s.
    params : BikeParams, optional
    stop_on_fall : bool
        Stop simulating once the plant has fallen (arrays are truncated).

    Returns
    -------
    BalanceRun
    """
    from bike_model.noise import PaperNoise
    from bike_model.plant import DELTA, PHI, Plant, upright_state

    noise = PaperNoise(seed) if seed is not None else None
    plant = Plant(params=params, dt=plant_dt, disturbance=None if noise is None else noise)
    plant.reset(upright_state(v, phi=phi0))
    Ts = pid.options.Ts
    n = int(round(duration / Ts))
    pid.reset()
    ref = phi_ref if callable(phi_ref) else (lambda _t, c=float(phi_ref): c)
    lean_noise = noise.lean_noise if noise is not None else (lambda: 0.0)
    out = np.full((5, n), np.nan)
    n_sat = 0
    fall_time = math.nan
    state = plant.state
    done = n
    for k in range(n):
        t = k * Ts
        r = ref(t)
        u = pid.update(r, state[PHI] + lean_noise(), state[DELTA], Ts)
        n_sat += pid.diagnostics.saturated
        out[:, k] = (t, state[PHI], r, state[DELTA], u)
        state = plant.advance(u, v, Ts)
        if plant.fallen and math.isnan(fall_time):
            fall_time = t + Ts
            if stop_on_fall:
                done = k + 1
                break
    t_a, phi_a, ref_a, dl_a, u_a = out[:, :done]
    k = done
    return BalanceRun(t=t_a[:k], phi=phi_a[:k], phi_ref=ref_a[:k], delta=dl_a[:k], u=u_a[:k],
                      fallen=plant.fallen, fall_time=fall_time,
                      saturated_fraction=n_sat / max(k, 1))
