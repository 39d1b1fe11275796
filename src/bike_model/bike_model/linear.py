"""Linear models of Persson et al., Eq. 9-21, and exact zero-order-hold discretisation.

All functions return :class:`StateSpace` named tuples ``(A, B, C, D)`` of 2-D float arrays.
Speeds ``v`` are in m/s. Sign conventions are the paper's (see :mod:`bike_model.plant`):
``phi > 0`` and ``delta > 0`` both go with a left (counter-clockwise) turn.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.linalg import expm

from .params import BikeParams

__all__ = [
    "PidGains",
    "TABLE2_GAINS",
    "StateSpace",
    "roll_ss",
    "steer_motor_ss",
    "roll_with_motor_ss",
    "roll_tf",
    "pid_ss",
    "open_loop_ss",
    "closed_loop_ss",
    "lateral_ss",
    "mpc_model_ss",
    "c2d_zoh",
    "STEER_MOTOR_A",
    "STEER_MOTOR_B",
]

#: Eq. 11 steer motor: d(delta_dot)/dt = A * delta_dot + B * delta_dot_desired.
STEER_MOTOR_A = -100.0
STEER_MOTOR_B = 100.0


@dataclass(frozen=True)
class PidGains:
    """Real PID in parallel form, Eq. 13: ``R(s) = Kp + Ki/s + Kd*N/(1 + N/s)``."""

    Kp: float
    Ki: float
    Kd: float
    N: float


#: Table II, tuned by PSO at v = 14 km/h.
TABLE2_GAINS = PidGains(Kp=-82.6193, Ki=-69.4433, Kd=-22.4138, N=234.4655)


class StateSpace(NamedTuple):
    """Continuous or discrete state space ``x' = A x + B u``, ``y = C x + D u``."""

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray


def _ss(A, B, C, D) -> StateSpace:
    return StateSpace(*(np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, C, D)))


def roll_ss(params: BikeParams, v: float) -> StateSpace:
    """Linearised roll dynamics, Eq. 9-10.

    Eq. 9: ``phi_dd = g/h phi + g c a p^2/(b h^2) delta - p/(b h) v^2 delta - a p/(b h) v delta_d``.

    Eq. 10, state ``[phi_dot, phi, delta]``, input ``delta_dot``, output ``phi``::

        A = [[0, g/h, p/(b h) (g c a p / h - v^2)],     B = [[-a p v / (b h)],
             [1, 0,   0                         ],          [0],
             [0, 0,   0                         ]]          [1]]
        C = [[0, 1, 0]],  D = [[0]]
    """
    a, h, g, b, c, p = params.a, params.h, params.g, params.b, params.c, params.p
    A = [[0.0, g / h, p / (b * h) * (g * c * a * p / h - v * v)], [1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]
    B = [[-a * p * v / (b * h)], [0.0], [1.0]]
    return _ss(A, B, [[0.0, 1.0, 0.0]], [[0.0]])


def steer_motor_ss() -> StateSpace:
    """Steer motor, Eq. 11: ``A=[-100], B=[100], C=[1], D=[0]``.

    Input the desired steer rate ``delta_dot*``, state and output the actual ``delta_dot``.
    """
    return _ss([[STEER_MOTOR_A]], [[STEER_MOTOR_B]], [[1.0]], [[0.0]])


def roll_with_motor_ss(params: BikeParams, v: float) -> StateSpace:
    """Series of the steer motor and the roll dynamics, Eq. 12.

    ``A = [[A_d, 0], [B_phi C_d, A_phi]]``, ``B = [[B_d], [B_phi D_d]]``,
    ``C = [D_phi C_d, C_phi]``, ``D = D_phi D_d``; state ``[delta_dot, phi_dot, phi, delta]``,
    input ``delta_dot*``, output ``phi``. The ``B_phi C_d`` block is the coupling: the motor's
    output ``delta_dot`` is the roll model's input.
    """
    Ad, Bd, Cd, Dd = steer_motor_ss()
    Ap, Bp, Cp, Dp = roll_ss(params, v)
    A = np.block([[Ad, np.zeros((1, 3))], [Bp @ Cd, Ap]])
    B = np.vstack([Bd, Bp @ Dd])
    C = np.hstack([Dp @ Cd, Cp])
    D = Dp @ Dd
    return _ss(A, B, C, D)


def roll_tf(params: BikeParams, v: float):
    """Transfer function ``H(s) = Phi(s) / Delta_dot(s)``, Eq. 14.

    ``H(s) = ((g c a p^2 - h p v^2) - a h p v s) / (b h^2 s^3 - b h g s)``.

    Returns
    -------
    num, den : ndarray
        Polynomial coefficients in descending powers of ``s`` (``num`` of length 2,
        ``den`` of length 4). Poles are ``0`` and ``+-sqrt(g/h)``.
    """
    a, h, g, b, c, p = params.a, params.h, params.g, params.b, params.c, params.p
    num = np.array([-a * h * p * v, g * c * a * p * p - h * p * v * v])
    den = np.array([b * h * h, 0.0, -b * h * g, 0.0])
    return num, den


def pid_ss(gains: PidGains) -> StateSpace:
    """State space of the real PID Eq. 13, Eq. 17.

    ``A_R = [[-N, 0], [1, 0]]``, ``B_R = [[1], [0]]``,
    ``C_R = [[Ki - Kd N^2, Ki N]]``, ``D_R = [[Kp + Kd N]]``; state ``[e1, e2]``,
    input ``e = phi* - phi``, output ``delta_dot*``.
    """
    Kp, Ki, Kd, N = gains.Kp, gains.Ki, gains.Kd, gains.N
    A = [[-N, 0.0], [1.0, 0.0]]
    return _ss(A, [[1.0], [0.0]], [[Ki - Kd * N * N, Ki * N]], [[Kp + Kd * N]])


def open_loop_ss(params: BikeParams, v: float, gains: PidGains = TABLE2_GAINS) -> StateSpace:
    """PID in series with steer motor and roll dynamics, Eq. 18.

    ``A_O = [[A_R, 0], [B_dphi C_R, A_dphi]]``, ``B_O = [[B_R], [B_dphi D_R]]``,
    ``C_O = [D_dphi C_R, C_dphi]``, ``D_O = D_dphi D_R``; state
    ``[e1, e2, delta_dot, phi_dot, phi, delta]``, input ``e``, output ``phi``.
    """
    Ar, Br, Cr, Dr = pid_ss(gains)
    Ap, Bp, Cp, Dp = roll_with_motor_ss(params, v)
    A = np.block([[Ar, np.zeros((2, 4))], [Bp @ Cr, Ap]])
    B = np.vstack([Br, Bp @ Dr])
    C = np.hstack([Dp @ Cr, Cp])
    D = Dp @ Dr
    return _ss(A, B, C, D)


def closed_loop_ss(params: BikeParams, v: float, gains: PidGains = TABLE2_GAINS) -> StateSpace:
    """Unity negative feedback ``e = phi* - phi`` around Eq. 18, Eq. 19.

    ``A_C = A_O - B_O C_O``, ``B_C = B_O``, ``C_C = C_O``, ``D_C = D_O`` (valid because
    ``D_O = 0``); state ``[e1, e2, delta_dot, phi_dot, phi, delta]``, input ``phi*``,
    output ``phi``.
    """
    Ao, Bo, Co, Do = open_loop_ss(params, v, gains)
    return _ss(Ao - Bo @ Co, Bo, Co, Do)


def lateral_ss(params: BikeParams, v: float) -> StateSpace:
    """Linearised planar kinematics Eq. 5 at constant speed ``v_c = v``, Eq. 20.

    State ``[psi, x, y]``, input ``[delta, v]``::

        A_K = [[0, 0, 0], [0, 0, 0], [v, 0, 0]],   B_K = [[p v / b, 0], [0, 1], [0, 0]]
        C_K = I_3,  D_K = 0 (3x2)

    i.e. ``psi' = p v delta / b``, ``x' = v`` (the input), ``y' = v psi``.
    """
    p, b = params.p, params.b
    A = [[0.0, 0.0, 0.0], [0.0, 0.0, 0.0], [v, 0.0, 0.0]]
    B = [[p * v / b, 0.0], [0.0, 1.0], [0.0, 0.0]]
    return _ss(A, B, np.eye(3), np.zeros((3, 2)))


def mpc_model_ss(params: BikeParams, v: float, gains: PidGains = TABLE2_GAINS) -> StateSpace:
    """Full MPC prediction model, Eq. 21: Eq. 20 augmented with the closed loop Eq. 19.

    ``A = [[A_K, 0(3x5), B_K1], [0(6x3), A_C]]``, ``B = [[B_K2, 0(3x1)], [0(6x1), B_C]]``,
    where ``B_K1``/``B_K2`` are the first/second columns of ``B_K`` (the steer angle, last
    state of ``A_C``, now drives the heading). State
    ``[psi, x, y, e1, e2, delta_dot, phi_dot, phi, delta]``, input ``[v, phi*]``, output
    ``[psi, x, y, phi, delta]``.

    The paper writes ``C = [C_K C_C]`` and ``D = 0(4x2)``; with five outputs the consistent
    reading (used here) is ``C = blkdiag(C_K, S)`` with ``S`` picking ``phi`` and ``delta``
    from the closed-loop state, and ``D = 0(5x2)``.
    """
    Ak, Bk, Ck, _ = lateral_ss(params, v)
    Ac, Bc, _, _ = closed_loop_ss(params, v, gains)
    A = np.zeros((9, 9))
    A[:3, :3] = Ak
    A[:3, 8] = Bk[:, 0]
    A[3:, 3:] = Ac
    B = np.zeros((9, 2))
    B[:3, 0] = Bk[:, 1]
    B[3:, 1] = Bc[:, 0]
    C = np.zeros((5, 9))
    C[:3, :3] = Ck
    C[3, 7] = 1.0  # phi
    C[4, 8] = 1.0  # delta
    return _ss(A, B, C, np.zeros((5, 2)))


def c2d_zoh(sys: StateSpace, Ts: float) -> StateSpace:
    """Exact zero-order-hold discretisation.

    ``expm([[A, B], [0, 0]] Ts) = [[Ad, Bd], [0, I]]``; ``Cd = C``, ``Dd = D``.
    """
    A, B, C, D = sys
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + m, n + m))
    M[:n, :n] = A
    M[:n, n:] = B
    E = expm(M * float(Ts))
    return _ss(E[:n, :n], E[:n, n:], C.copy(), D.copy())
