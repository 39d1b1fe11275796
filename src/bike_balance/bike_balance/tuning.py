"""PID tuning problem of Persson et al., Eq. 15, vectorised over a PSO swarm.

Eq. 15::

    min_{Kp, Ki, Kd, N}  (w_c_des - w_c)^2 + w1 int_0^inf t q(t)^2 dt + w2 int_0^inf t l(t)^2 dt
    s.t. Kp, Ki, Kd in [-200, 0],  N in [10, 1000],  w_c_des = 60 rad/s,  w1 = w2 = 0.5

at ``v = 14 km/h``, where

* ``w_c`` is the gain crossover frequency of the loop ``L(s) = R(s) P(s)``, ``P = G H``
  (``G`` the steer motor Eq. 11, ``H`` Eq. 14, ``R`` Eq. 13): the highest frequency at which
  ``|L(j w)|`` falls through 1 (``|L|`` is large at low frequency because of the integrators,
  and may cross 1 more than once near the unstable roll poles);
* ``q(t)`` is the response of the lean to a unit step of the load disturbance ``d`` on the
  steer-rate command, ``Q = P / (1 + R P)``;
* ``l(t) = 1 - phi(t)`` is the error of the closed-loop (Eq. 19) response to a unit step of
  the lean setpoint.

The two integrals are evaluated exactly, not by simulation. For a stable closed loop
``x' = A x + B u`` with output ``y = C x``, a unit step response settles at
``x_ss = -A^-1 B`` and the deviation ``z = x - x_ss`` obeys ``z' = A z``, ``z(0) = -x_ss``.
Both ``q = C z`` and ``l = -C z`` (``C x_ss`` is 0 for ``Q`` and 1 for the setpoint step, both
because of the integrators), so::

    int_0^inf t (C z)^2 dt = z0^T W1 z0,   A^T W0 + W0 A + C^T C = 0,   A^T W1 + W1 A + W0 = 0

(the second Lyapunov equation follows from integrating ``d/dt (t e^{A^T t} C^T C e^{A t})``
by parts). The Lyapunov equations of all particles are solved at once as batched 36 x 36
linear systems (Kronecker form); the crossover is found on a log-spaced frequency grid for all
particles at once and refined by batched bisection in ``log w``. A closed loop whose
``A_C`` (Eq. 19) has an eigenvalue with real part ``>= -1e-9`` gets the finite penalty
``1e6 (1 + max(0, max Re eig))``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from .pso import constriction, pso_minimize

__all__ = [
    "CostBreakdown",
    "PidCost",
    "TuneResult",
    "BOUNDS_LOWER",
    "BOUNDS_UPPER",
    "tune_pid",
    "closed_loop_batch",
    "int_t_squared",
]

#: Eq. 15 bounds on ``[Kp, Ki, Kd, N]``.
BOUNDS_LOWER = np.array([-200.0, -200.0, -200.0, 10.0])
BOUNDS_UPPER = np.array([0.0, 0.0, 0.0, 1000.0])

PENALTY = 1e6
STABILITY_MARGIN = 1e-9


def _as_gain_array(X) -> np.ndarray:
    if hasattr(X, "Kp"):
        X = [X.Kp, X.Ki, X.Kd, X.N]
    X = np.atleast_2d(np.asarray(X, dtype=float))
    if X.shape[-1] != 4:
        raise ValueError("gains must have 4 columns [Kp, Ki, Kd, N]")
    return X


def closed_loop_batch(plant, X) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closed loop Eq. 19 for many gain vectors at once.

    Parameters
    ----------
    plant : StateSpace
        Eq. 12 (``bike_model.linear.roll_with_motor_ss``), state ``[delta_dot, phi_dot, phi,
        delta]``, single input, output ``phi``, ``D = 0``.
    X : array_like, shape (M, 4)
        Rows ``[Kp, Ki, Kd, N]``.

    Returns
    -------
    A : ndarray (M, 6, 6)
        ``A_C = A_O - B_O C_O`` with Eq. 17/18; state ``[e1, e2, delta_dot, phi_dot, phi,
        delta]``.
    B_ref : ndarray (M, 6)
        ``B_C`` (input ``phi*``).
    B_dist : ndarray (6,)
        Input vector of the load disturbance ``d`` added to ``delta_dot*`` (``[0, 0, B_p]``).
    C : ndarray (6,)
        Output row (``phi``).
    """
    X = _as_gain_array(X)
    Ap, Bp, Cp = (np.asarray(M, dtype=float) for M in plant[:3])
    bp, cp = Bp[:, 0], Cp[0]
    Kp, Ki, Kd, N = X.T
    M = X.shape[0]
    cr = np.stack([Ki - Kd * N * N, Ki * N], axis=1)  # (M, 2)  C_R
    dr = Kp + Kd * N  # D_R
    A = np.zeros((M, 6, 6))
    A[:, 0, 0] = -N
    A[:, 1, 0] = 1.0
    A[:, 0, 2:] = -cp  # - B_R C_p
    A[:, 2:, :2] = bp[None, :, None] * cr[:, None, :]  # B_p C_R
    A[:, 2:, 2:] = Ap[None] - dr[:, None, None] * np.outer(bp, cp)[None]
    B_ref = np.zeros((M, 6))
    B_ref[:, 0] = 1.0
    B_ref[:, 2:] = dr[:, None] * bp[None]
    B_dist = np.concatenate([[0.0, 0.0], bp])
    C = np.concatenate([[0.0, 0.0], cp])
    return A, B_ref, B_dist, C


def _lyap_batch(At: np.ndarray, Q: np.ndarray) -> np.ndarray:
    """Solve ``A^T W + W A = -Q`` for a batch; ``At`` is ``A^T`` (M, n, n), Q (M, n, n)."""
    M, n, _ = At.shape
    eye = np.eye(n)
    K = (np.einsum("mik,jl->mijkl", At, eye) + np.einsum("ik,mjl->mijkl", eye, At))
    K = K.reshape(M, n * n, n * n)
    W = np.linalg.solve(K, -Q.reshape(M, n * n, 1))
    W = W.reshape(M, n, n)
    return 0.5 * (W + np.swapaxes(W, 1, 2))


def int_t_squared(A: np.ndarray, C: np.ndarray, z0: np.ndarray) -> np.ndarray:
    """``int_0^inf t (C e^{A t} z0)^2 dt`` for a batch of stable systems, exactly.

    ``= z0^T W1 z0`` with ``A^T W0 + W0 A + C^T C = 0`` and ``A^T W1 + W1 A + W0 = 0``.

    Parameters
    ----------
    A : ndarray (M, n, n)
    C : ndarray (n,)
    z0 : ndarray (M, n)

    Returns
    -------
    ndarray (M,)
    """
    At = np.swapaxes(A, 1, 2)
    M = A.shape[0]
    Q0 = np.broadcast_to(np.outer(C, C), (M,) + A.shape[1:])
    W0 = _lyap_batch(At, Q0)
    W1 = _lyap_batch(At, W0)
    return np.einsum("mi,mij,mj->m", z0, W1, z0)


@dataclass
class CostBreakdown:
    """Per-particle terms of Eq. 15 (arrays of shape (M,)).

    Attributes
    ----------
    cost : total (penalised when unstable)
    crossover : gain crossover ``w_c``, rad/s
    itae_q : ``int t q^2 dt`` (load-disturbance step)
    itae_l : ``int t l^2 dt`` (setpoint step error)
    stable : closed loop Eq. 19 asymptotically stable
    max_real : largest real part of ``eig(A_C)``
    """

    cost: np.ndarray
    crossover: np.ndarray
    itae_q: np.ndarray
    itae_l: np.ndarray
    stable: np.ndarray
    max_real: np.ndarray


class PidCost:
    """Eq. 15 cost of PID gains at one speed, vectorised over rows ``[Kp, Ki, Kd, N]``.

    Parameters
    ----------
    params : BikeParams, optional
        Table I parameters (default ``bike_model.params.BikeParams()``).
    v : float
        Speed, m/s (default 14 km/h).
    w_c_des : float
        Desired crossover, rad/s (60).
    w1, w2 : float
        Weights of the load-disturbance and setpoint-step terms (0.5, 0.5).
    w_min, w_max, n_grid : float, float, int
        Log-spaced frequency grid for the crossover search, rad/s.
    """

    def __init__(self, params=None, v: float | None = None, w_c_des: float = 60.0,
                 w1: float = 0.5, w2: float = 0.5, w_min: float = 1e-2, w_max: float = 1e5,
                 n_grid: int = 700) -> None:
        from bike_model.linear import STEER_MOTOR_A, STEER_MOTOR_B, roll_tf, roll_with_motor_ss
        from bike_model.params import BikeParams
        from bike_model.units import kmh_to_ms

        self.params = BikeParams() if params is None else params
        self.v = kmh_to_ms(14.0) if v is None else float(v)
        self.w_c_des, self.w1, self.w2 = float(w_c_des), float(w1), float(w2)
        self.plant = roll_with_motor_ss(self.params, self.v)
        num, den = roll_tf(self.params, self.v)
        self._num, self._den = np.asarray(num), np.asarray(den)
        self._ga, self._gb = -STEER_MOTOR_A, STEER_MOTOR_B  # G(s) = gb / (s + ga)
        self.w_grid = np.logspace(np.log10(w_min), np.log10(w_max), n_grid)
        self._absP_grid = np.abs(self.plant_freq(self.w_grid))

    def plant_freq(self, w: np.ndarray) -> np.ndarray:
        """``P(j w) = G(j w) H(j w)`` (Eq. 11 and Eq. 14)."""
        s = 1j * np.asarray(w, dtype=float)
        return self._gb / (s + self._ga) * np.polyval(self._num, s) / np.polyval(self._den, s)

    @staticmethod
    def pid_freq(X: np.ndarray, w: np.ndarray) -> np.ndarray:
        """``R(j w)`` of Eq. 13 for gain rows ``X`` (M, 4) and ``w`` broadcastable to (M, K)."""
        s = 1j * w
        Kp, Ki, Kd, N = (X[:, k, None] for k in range(4))
        return Kp + Ki / s + Kd * N * s / (s + N)

    def crossover(self, X) -> np.ndarray:
        """Gain crossover ``w_c``: the highest ``w`` where ``|R P|`` falls through 1, rad/s.

        0 if ``|L| < 1`` on the whole grid; ``w_max`` if ``|L| >= 1`` on the whole grid.
        """
        X = _as_gain_array(X)
        w = self.w_grid
        mag = np.abs(self.pid_freq(X, w[None, :])) * self._absP_grid[None, :]
        above = mag >= 1.0
        M, K = mag.shape
        # last index i with |L(w_i)| >= 1 (crossing is between i and i + 1)
        rev = above[:, ::-1]
        any_above = rev.any(axis=1)
        last = K - 1 - np.argmax(rev, axis=1)
        wc = np.zeros(M)
        all_above = any_above & (last == K - 1)
        wc[all_above] = w[-1]
        idx = np.nonzero(any_above & ~all_above)[0]
        if idx.size:
            lo = np.log(w[last[idx]])
            hi = np.log(w[last[idx] + 1])
            Xi = X[idx]
            for _ in range(40):
                mid = 0.5 * (lo + hi)
                wm = np.exp(mid)
                m = np.abs(self.pid_freq(Xi, wm[:, None])[:, 0] * self.plant_freq(wm))
                up = m >= 1.0
                lo = np.where(up, mid, lo)
                hi = np.where(up, hi, mid)
            wc[idx] = np.exp(0.5 * (lo + hi))
        return wc

    def evaluate(self, X) -> CostBreakdown:
        """All terms of Eq. 15 for gain rows ``X`` (M, 4)."""
        X = _as_gain_array(X)
        M = X.shape[0]
        A, B_ref, B_dist, C = closed_loop_batch(self.plant, X)
        max_real = np.max(np.linalg.eigvals(A).real, axis=1)
        stable = max_real < -STABILITY_MARGIN
        wc = self.crossover(X)
        itae_q = np.full(M, np.inf)
        itae_l = np.full(M, np.inf)
        idx = np.nonzero(stable)[0]
        if idx.size:
            As = A[idx]
            x_ref = -np.linalg.solve(As, B_ref[idx][:, :, None])[:, :, 0]
            x_dst = -np.linalg.solve(As, np.broadcast_to(B_dist, (idx.size, 6))[:, :, None])
            x_dst = x_dst[:, :, 0]
            z0 = np.concatenate([-x_ref, -x_dst])  # l = -C z, q = C z: same quadratic form
            A2 = np.concatenate([As, As])
            vals = int_t_squared(A2, C, z0)
            # offsets C x_ss must be 1 (setpoint) and 0 (disturbance); otherwise infinite
            off_l = np.abs(1.0 - x_ref @ C) > 1e-6
            off_q = np.abs(x_dst @ C) > 1e-6
            itae_l[idx] = np.where(off_l, np.inf, vals[: idx.size])
            itae_q[idx] = np.where(off_q, np.inf, vals[idx.size:])
        finite = stable & np.isfinite(itae_q) & np.isfinite(itae_l) & (itae_q >= 0) & (
            itae_l >= 0)
        cost = (self.w_c_des - wc) ** 2 + self.w1 * itae_q + self.w2 * itae_l
        penalty = PENALTY * (1.0 + np.maximum(max_real, 0.0))
        cost = np.where(finite, cost, penalty)
        return CostBreakdown(cost=cost, crossover=wc, itae_q=itae_q, itae_l=itae_l,
                             stable=stable, max_real=max_real)

    def __call__(self, X) -> np.ndarray:
        """Eq. 15 cost, shape (M,)."""
        return self.evaluate(X).cost


@dataclass
class TuneResult:
    """Result of :func:`tune_pid` (tuned gains next to Table II under the same cost)."""

    Kp: float
    Ki: float
    Kd: float
    N: float
    crossover_rad_s: float
    cost: float
    table2_cost: float
    table2_crossover_rad_s: float
    itae_q: float
    itae_l: float
    table2_itae_q: float
    table2_itae_l: float
    iterations: int
    evaluations: int
    stop_reason: str
    seed: int
    swarm: int
    chi: float
    wall_time_s: float

    def summary(self) -> dict:
        """The CLI's JSON: gains, crossover, cost and the Table II cost."""
        return {"Kp": self.Kp, "Ki": self.Ki, "Kd": self.Kd, "N": self.N,
                "crossover_rad_s": self.crossover_rad_s, "cost": self.cost,
                "table2_cost": self.table2_cost}


def tune_pid(seed: int = 0, iterations: int = 1000, swarm: int = 40, v_kmh: float = 14.0,
             stall_iterations: int = 60, tol: float = 1e-9, params=None,
             on_iteration=None) -> TuneResult:
    """Solve Eq. 15 by constriction PSO (Eq. 16) and compare with Table II.

    Parameters
    ----------
    seed : int
        PSO seed.
    iterations : int
        Maximum PSO iterations (paper: 1000).
    swarm : int
        Swarm size.
    v_kmh : float
        Design speed, km/h (paper: 14).
    stall_iterations, tol : int, float
        Stopping rule of :func:`bike_balance.pso.pso_minimize`.
    params : BikeParams, optional
    on_iteration : callable, optional
        Passed to :func:`bike_balance.pso.pso_minimize` (a progress bar).

    Returns
    -------
    TuneResult
    """
    from bike_model.linear import TABLE2_GAINS
    from bike_model.units import kmh_to_ms

    t0 = time.perf_counter()
    cost = PidCost(params=params, v=kmh_to_ms(v_kmh))
    res = pso_minimize(cost, BOUNDS_LOWER, BOUNDS_UPPER, swarm_size=swarm,
                       max_iterations=iterations, seed=seed, stall_iterations=stall_iterations,
                       tol=tol, on_iteration=on_iteration)
    best = cost.evaluate(res.x[None])
    t2 = cost.evaluate(_as_gain_array(TABLE2_GAINS))
    return TuneResult(
        Kp=float(res.x[0]), Ki=float(res.x[1]), Kd=float(res.x[2]), N=float(res.x[3]),
        crossover_rad_s=float(best.crossover[0]), cost=float(best.cost[0]),
        table2_cost=float(t2.cost[0]), table2_crossover_rad_s=float(t2.crossover[0]),
        itae_q=float(best.itae_q[0]), itae_l=float(best.itae_l[0]),
        table2_itae_q=float(t2.itae_q[0]), table2_itae_l=float(t2.itae_l[0]),
        iterations=res.iterations, evaluations=res.evaluations, stop_reason=res.stop_reason,
        seed=int(seed), swarm=int(swarm), chi=constriction(), wall_time_s=time.perf_counter() - t0)
