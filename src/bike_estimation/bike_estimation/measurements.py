r"""Measurement models h(x) and their analytic Jacobians H = dh/dx.

Frames (REP-103): ``map`` is ENU with the heading :math:`\psi` counter-clockwise from +x;
``imu``/``base_link`` is the rear frame, x forward (horizontal, the rear frame does not pitch),
y left, z up, both tilted by the lean.  The rear frame is :math:`R = R_z(\psi) R_x(\rho)` where
:math:`\rho = s\,\varphi` is the right-hand rotation about body x and :math:`s = \pm 1`
(``lean_sign``) maps the state's lean angle to it (``bike_model.sensors`` defines which).

Gyro (rate of the rear frame in the body frame, plus biases):

.. math::

    \omega_b = \begin{bmatrix}\dot\rho + b_{gx}\\ \dot\psi\sin\rho\\
                \dot\psi\cos\rho + b_{gz}\end{bmatrix}

Accelerometer (specific force :math:`f = a - g_{vec}` in the body frame) of a sensor at
:math:`(x_i, 0, z_i)` in the rear frame, with the contact-point acceleration
:math:`[\dot v, v\dot\psi, 0]` in the heading frame (non-holonomic rear wheel):

.. math::

    f_x &= \dot v + 2\dot\psi z_i\cos\rho\,\dot\rho + \ddot\psi z_i\sin\rho
           - \dot\psi^2 x_i \\
    f_y &= v\dot\psi\cos\rho + g\sin\rho - z_i\ddot\rho + \ddot\psi x_i\cos\rho
           + \dot\psi^2 z_i \sin\rho\cos\rho \\
    f_z &= -v\dot\psi\sin\rho + g\cos\rho - z_i\dot\rho^2 - \ddot\psi x_i\sin\rho
           - \dot\psi^2 z_i\sin^2\rho

:math:`\dot\psi` is Eq. 5, :math:`\ddot\varphi` is Eq. 7 and
:math:`\ddot\psi = \frac{p}{b\cos\varphi}\left(\dot v\tan\delta + v\sec^2\delta\,
\dot\delta + v\tan\delta\tan\varphi\,\dot\varphi\right)`.  The gravity term makes the
lean observable when upright, the centripetal term :math:`v\dot\psi` separates lean from a
steady turn.

Steering encoder :math:`z = \delta`, rear wheel speed :math:`z = v`, GNSS antenna at
:math:`(x_a, 0, z_a)` in the rear frame:
:math:`[e, n] = [x + x_a\cos\psi + z_a\sin\rho\sin\psi,\;
y + x_a\sin\psi - z_a\sin\rho\cos\psi]`.
"""

from __future__ import annotations

import math

import numpy as np

from .model import (
    BGX,
    BGZ,
    DELTA,
    DELTA_DOT,
    N_STATE,
    PHI,
    PHI_DOT,
    PSI,
    ModelConstants,
    V,
    X,
    Y,
    roll_acceleration,
    roll_acceleration_grad,
)

# order of the local gradient vectors used below
_LOC = (V, PHI, PHI_DOT, DELTA, DELTA_DOT)


def imu_model(k: ModelConstants, x: np.ndarray, v_cmd=None, imu_xz=(0.0, 0.0),
              lean_sign: float = 1.0):
    r"""Predicted IMU sample ``[gyro(3), accel(3)]`` and its Jacobian (6 x 10).

    Parameters
    ----------
    k : ModelConstants
    x : np.ndarray, shape (10,)
    v_cmd : float or None
        Held speed command (drive model gives :math:`\dot v`); None: :math:`\dot v = 0`.
    imu_xz : tuple of float
        Sensor position in the rear frame (forward, up) [m].
    lean_sign : float
        :math:`s` in :math:`\rho = s\varphi`; ``bike_model`` leans left for
        :math:`\varphi > 0` and rolls ``base_link`` by :math:`-\varphi`, so :math:`s = -1`.

    Returns
    -------
    z : np.ndarray, shape (6,)
    H : np.ndarray, shape (6, 10)
    """
    s = lean_sign
    xi, zi = imu_xz
    v, phi, phid, delta, deld = x[V], x[PHI], x[PHI_DOT], x[DELTA], x[DELTA_DOT]
    g = k.g
    pb = k.p / k.b
    T = math.tan(delta)
    S = 1.0 + T * T
    cphi = math.cos(phi)
    tphi = math.tan(phi)
    # v_dot from the drive model
    if v_cmd is None:
        vdot, vdot_v = 0.0, 0.0
    else:
        a_raw = (v_cmd - v) / k.drive_tau
        if abs(a_raw) > k.max_accel:
            vdot, vdot_v = math.copysign(k.max_accel, a_raw), 0.0
        else:
            vdot, vdot_v = a_raw, -1.0 / k.drive_tau
    # yaw rate (Eq. 5) and gradient over _LOC = (v, phi, phid, delta, deld)
    r = v * pb * T / cphi
    gr = np.array([pb * T / cphi, r * tphi, 0.0, v * pb * S / cphi, 0.0])
    # yaw acceleration
    B = vdot * T + v * S * deld + v * T * tphi * phid
    gB = np.array([
        vdot_v * T + S * deld + T * tphi * phid,
        v * T * (1.0 + tphi * tphi) * phid,
        v * T * tphi,
        vdot * S + 2.0 * v * T * S * deld + v * S * tphi * phid,
        v * S,
    ])
    rd = pb * B / cphi
    grd = (pb / cphi) * gB
    grd[1] += rd * tphi
    # lean acceleration (Eq. 7)
    acc = roll_acceleration(k, phi, phid, delta, v, vdot, deld)
    a_phi, a_phid, a_d, a_v, a_vd, a_dd = roll_acceleration_grad(k, phi, phid, delta, v, vdot,
                                                                 deld)
    gacc = np.array([a_v + a_vd * vdot_v, a_phi, a_phid, a_d, a_dd])
    # body roll rho = s*phi
    rho = s * phi
    rhod = s * phid
    rhodd = s * acc
    sr, cr = math.sin(rho), math.cos(rho)
    # gradients of rho, rhod, rhodd, v, vdot over _LOC
    grho = np.array([0.0, s, 0.0, 0.0, 0.0])
    grhod = np.array([0.0, 0.0, s, 0.0, 0.0])
    grhodd = s * gacc
    gv = np.array([1.0, 0.0, 0.0, 0.0, 0.0])
    gvdot = np.array([vdot_v, 0.0, 0.0, 0.0, 0.0])

    z = np.empty(6)
    Hl = np.empty((6, 5))
    # gyro
    z[0] = rhod + x[BGX]
    Hl[0] = grhod
    z[1] = r * sr
    Hl[1] = gr * sr + r * cr * grho
    z[2] = r * cr + x[BGZ]
    Hl[2] = gr * cr - r * sr * grho
    # accel x
    z[3] = vdot + 2.0 * r * zi * cr * rhod + rd * zi * sr - r * r * xi
    Hl[3] = (gvdot + 2.0 * zi * (gr * cr * rhod - r * sr * rhod * grho + r * cr * grhod)
             + zi * (grd * sr + rd * cr * grho) - 2.0 * r * xi * gr)
    # accel y
    z[4] = (v * r * cr + g * sr - zi * rhodd + rd * xi * cr + r * r * zi * sr * cr)
    Hl[4] = ((gv * r + v * gr) * cr - v * r * sr * grho + g * cr * grho - zi * grhodd
             + xi * (grd * cr - rd * sr * grho)
             + zi * (2.0 * r * gr * sr * cr + r * r * (cr * cr - sr * sr) * grho))
    # accel z
    z[5] = (-v * r * sr + g * cr - zi * rhod * rhod - rd * xi * sr - r * r * zi * sr * sr)
    Hl[5] = (-(gv * r + v * gr) * sr - v * r * cr * grho - g * sr * grho
             - 2.0 * zi * rhod * grhod - xi * (grd * sr + rd * cr * grho)
             - zi * (2.0 * r * gr * sr * sr + r * r * 2.0 * sr * cr * grho))
    H = np.zeros((6, N_STATE))
    H[:, _LOC] = Hl
    H[0, BGX] = 1.0
    H[2, BGZ] = 1.0
    return z, H


def gnss_model(x: np.ndarray, antenna_xz=(0.0, 0.0), lean_sign: float = 1.0):
    r"""Predicted GNSS east/north position of the antenna and its Jacobian (2 x 10).

    .. math::

        h = \begin{bmatrix} x + x_a\cos\psi + z_a\sin\rho\sin\psi \\
                             y + x_a\sin\psi - z_a\sin\rho\cos\psi \end{bmatrix},
        \quad \rho = s\varphi
    """
    xa, za = antenna_xz
    H = np.zeros((2, N_STATE))
    H[0, X] = 1.0
    H[1, Y] = 1.0
    if xa == 0.0 and za == 0.0:
        return x[[X, Y]].copy(), H
    psi = x[PSI]
    cp, sp = math.cos(psi), math.sin(psi)
    rho = lean_sign * x[PHI]
    sr, cr = math.sin(rho), math.cos(rho)
    z = np.array([x[X] + xa * cp + za * sr * sp, x[Y] + xa * sp - za * sr * cp])
    H[0, PSI] = -xa * sp + za * sr * cp
    H[1, PSI] = xa * cp + za * sr * sp
    H[0, PHI] = za * cr * sp * lean_sign
    H[1, PHI] = -za * cr * cp * lean_sign
    return z, H


def scalar_model(index: int):
    """Jacobian row for a direct measurement of one state (steer encoder, wheel speed)."""
    H = np.zeros((1, N_STATE))
    H[0, index] = 1.0
    return H


STEER_H = scalar_model(DELTA)
WHEEL_H = scalar_model(V)
