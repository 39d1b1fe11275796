r"""Process model of the estimator: Eq. 5 (kinematics), Eq. 7 (roll dynamics), Eq. 11 (motor).

The filter state is

=====  ==========  =====================================================  =======
index  name        meaning                                                unit
=====  ==========  =====================================================  =======
0      x           rear contact point, map x (east)                       m
1      y           rear contact point, map y (north)                      m
2      psi         heading, counter-clockwise from +x                     rad
3      v           forward speed of the rear contact point                m/s
4      phi         lean angle, > 0 leans left (``bike_model.plant``)      rad
5      phi_dot     lean rate                                              rad/s
6      delta       steering angle                                         rad
7      delta_dot   steering rate (state of the steer motor, Eq. 11)       rad/s
8      b_gx        gyro bias, body x (roll rate)                          rad/s
9      b_gz        gyro bias, body z (yaw rate)                           rad/s
=====  ==========  =====================================================  =======

The first eight entries use the order and meaning of ``bike_model.plant`` (``X .. DELTA_DOT``)
and of ``bike_msgs/BikeState``, so a state slice ``x[:8]`` can be compared with the plant state.

The continuous-time model (``continuous_derivatives``) is

.. math::

    \dot x = v\cos\psi,\quad \dot y = v\sin\psi,\quad
    \dot\psi = \frac{v\,p\tan\delta}{b\cos\varphi}                          (Eq. 5)

    h^2\ddot\varphi = g\left(h\sin\varphi + \frac{c a p^2}{b}\tan\delta\right)
      - \left(1 - \frac{hp}{b}\tan\delta\tan\varphi\right)\frac{hp}{b}\tan\delta\,v^2
      - \frac{ahp}{b}\tan\delta\,\dot v - \frac{ah}{b}\cos\varphi\, v\,\omega_\sigma,
      \qquad \omega_\sigma = \dot\sigma
      = \frac{d}{dt}\frac{p\tan\delta}{\cos\varphi}                   (Eq. 7, Eq. 1-2)

    \ddot\delta = -k(\dot\delta - \mathrm{clip}(u)),\quad k = 100\ \mathrm{s^{-1}}  (Eq. 11)

    \dot v = (v^* - v)/\tau_d                   (drive model, when the speed command is known)

with the steer-rate command :math:`u` and speed command :math:`v^*` held constant between
commands.  Without a steer-rate command the steer rate is a random walk and without a speed
command the speed is a random walk.  The biases are random walks.

The discrete map (``step``) integrates the linear motor and drive blocks exactly over the step
:math:`h` and the rest with a second-order (midpoint) scheme; ``step`` also returns the analytic
Jacobian :math:`F = \partial x_{k+1}/\partial x_k` used by the EKF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

X, Y, PSI, V, PHI, PHI_DOT, DELTA, DELTA_DOT, BGX, BGZ = range(10)
N_STATE = 10
STATE_NAMES = (
    "x", "y", "psi", "v", "phi", "phi_dot", "delta", "delta_dot", "gyro_bias_x", "gyro_bias_z",
)


@dataclass(frozen=True)
class ModelConstants:
    r"""Plain-float copy of the parameters the process model needs (fast attribute access).

    Parameters
    ----------
    a, h, g, b, c, p : float
        Table I: CoG x [m], CoG height [m], gravity [m/s^2], wheelbase [m], trail [m],
        :math:`p = \sin\lambda`.
    motor_pole : float
        Steer motor bandwidth :math:`k` of Eq. 11 (A = -k, B = k) [1/s].
    drive_tau : float
        Time constant of the first-order speed response [s].
    max_accel : float
        Acceleration limit of the drive model [m/s^2] (``inf`` for none).
    steer_rate_limit : float
        Saturation of the commanded steer rate [rad/s] (``inf`` for none).
    """

    a: float
    h: float
    g: float
    b: float
    c: float
    p: float
    motor_pole: float = 100.0
    drive_tau: float = 0.5
    max_accel: float = math.inf
    steer_rate_limit: float = math.inf
    #: None: Eq. 7. Else :func:`whipple_roll_coefficients`: the linearised Whipple roll row
    whipple_roll: tuple | None = None
    #: trail [m] in the heading rate (:func:`yaw_rate`): 0 for Eq. 5; ``c`` with the Whipple
    #: roll model (a steering front contact point swings the frame: ``c p delta_dot / b``)
    yaw_trail: float = 0.0

    @classmethod
    def from_params(cls, params, motor_pole: float = 100.0,
                    whipple_roll: tuple | None = None) -> ModelConstants:
        """Build from a ``bike_model.params.BikeParams`` (or any object with the same fields);
        with ``whipple_roll`` the heading rate also gets the trail term (``yaw_trail = c``)."""
        return cls(
            whipple_roll=whipple_roll,
            yaw_trail=float(params.c) if whipple_roll is not None else 0.0,
            a=float(params.a), h=float(params.h), g=float(params.g), b=float(params.b),
            c=float(params.c), p=float(params.p), motor_pole=float(motor_pole),
            drive_tau=float(getattr(params, "drive_tau_s", 0.5)),
            max_accel=float(getattr(params, "max_accel_m_s2", math.inf) or math.inf),
            steer_rate_limit=float(getattr(params, "steer_rate_limit_rad_s", math.inf)
                                   or math.inf),
        )


def roll_acceleration(k: ModelConstants, phi, phi_dot, delta, v, v_dot, delta_dot):
    r"""Lean acceleration of Eq. 7 with the exact curvature rate used by ``bike_model.plant``.

    .. math::

        \omega_\sigma = \dot\sigma = \frac{p\dot\delta}{\cos^2\delta\cos\varphi}
            + \sigma\tan\varphi\,\dot\varphi,\qquad
        \sigma = \frac{p\tan\delta}{\cos\varphi}                        (Eq. 1-2)

        h^2\ddot\varphi = g h\sin\varphi + \frac{g c a p^2}{b}\tan\delta
          - \left(1 - \frac{hp}{b}\tan\delta\tan\varphi\right)\frac{hp}{b}\tan\delta\,v^2
          - \frac{ahp}{b}\tan\delta\,\dot v - \frac{ah}{b}\cos\varphi\, v\,\omega_\sigma
                                                                               (Eq. 7)

    so that :math:`\cos\varphi\,\omega_\sigma = p(\sec^2\delta\,\dot\delta
    + \tan\delta\tan\varphi\,\dot\varphi)`.  (With the small-angle Eq. 4,
    :math:`\omega_\sigma \approx p\dot\delta`, this reduces to Eq. 8.)

    Returns
    -------
    float
        :math:`\ddot\varphi` [rad/s^2].
    """
    T = math.tan(delta)
    tphi = math.tan(phi)
    hp_b = k.h * k.p / k.b
    ahp_b = k.a * hp_b
    return (
        k.g * k.h * math.sin(phi) + k.g * k.c * k.a * k.p * k.p / k.b * T
        - hp_b * T * v * v + hp_b * hp_b * T * T * tphi * v * v
        - ahp_b * T * v_dot - ahp_b * v * ((1.0 + T * T) * delta_dot + T * tphi * phi_dot)
    ) / (k.h * k.h)


def roll_acceleration_grad(k: ModelConstants, phi, phi_dot, delta, v, v_dot, delta_dot):
    r"""Partial derivatives of :func:`roll_acceleration`.

    Returns
    -------
    tuple of float
        Derivatives of :math:`\ddot\varphi` with respect to
        :math:`(\varphi, \dot\varphi, \delta, v, \dot v, \dot\delta)`.
    """
    T = math.tan(delta)
    S = 1.0 + T * T
    tphi = math.tan(phi)
    sec2p = 1.0 + tphi * tphi
    hp_b = k.h * k.p / k.b
    ahp_b = k.a * hp_b
    ih2 = 1.0 / (k.h * k.h)
    d_phi = (k.g * k.h * math.cos(phi) + hp_b * hp_b * T * T * sec2p * v * v
             - ahp_b * v * T * sec2p * phi_dot) * ih2
    d_phid = -ahp_b * v * T * tphi * ih2
    d_delta = S * (k.g * k.c * k.a * k.p * k.p / k.b - hp_b * v * v
                   + 2.0 * hp_b * hp_b * T * tphi * v * v - ahp_b * v_dot
                   - ahp_b * v * (2.0 * T * delta_dot + tphi * phi_dot)) * ih2
    d_v = (-2.0 * hp_b * T * v + 2.0 * hp_b * hp_b * T * T * tphi * v
           - ahp_b * (S * delta_dot + T * tphi * phi_dot)) * ih2
    d_vdot = -ahp_b * T * ih2
    d_ddot = -ahp_b * v * S * ih2
    return d_phi, d_phid, d_delta, d_v, d_vdot, d_ddot


def whipple_roll_coefficients(spec="paper") -> tuple:
    r"""``(M11, M12, C11, C12, gK0_11, gK0_12, K2_11, K2_12)`` of a Whipple parameter set.

    The roll row of the benchmark equations (Meijaard et al. 2007, Eq. 10) with no roll
    torque and the steer driven by the motor (``bike_model.whipple_linear``):

    .. math::

        \ddot\varphi = -\frac{M_{12}\ddot\delta + v C_{1,11}\dot\varphi
            + v C_{1,12}\dot\delta + K_{11}\varphi + K_{12}\delta}{M_{11}},\qquad
        K = g K_0 + v^2 K_2,\quad \ddot\delta = -k(\dot\delta - u)

    It holds in this package's signs as well (lean and steer both flipped). Linear about
    upright straight running: the lean angles of a ride (|phi| < 0.3 rad) keep its error
    small, and ``q_phi_ddot`` covers the rest.
    """
    from bike_model.whipple_linear import set_matrices

    m = set_matrices(spec)
    return (float(m.M[0, 0]), float(m.M[0, 1]), float(m.C1[0, 0]), float(m.C1[0, 1]),
            float(m.g * m.K0[0, 0]), float(m.g * m.K0[0, 1]), float(m.K2[0, 0]),
            float(m.K2[0, 1]))


def whipple_roll_acceleration(w: tuple, phi, phi_dot, delta, v, delta_dot, delta_ddot):
    """:math:`\\ddot\varphi` of :func:`whipple_roll_coefficients` and its partials with
    respect to ``(phi, phi_dot, delta, v, delta_dot, delta_ddot)``."""
    m11, m12, c11, c12, gk11, gk12, k2_11, k2_12 = w
    i = -1.0 / m11
    acc = i * (m12 * delta_ddot + v * (c11 * phi_dot + c12 * delta_dot)
               + (gk11 + v * v * k2_11) * phi + (gk12 + v * v * k2_12) * delta)
    grad = (i * (gk11 + v * v * k2_11), i * v * c11, i * (gk12 + v * v * k2_12),
            i * (c11 * phi_dot + c12 * delta_dot + 2.0 * v * (k2_11 * phi + k2_12 * delta)),
            i * v * c12, i * m12)
    return acc, grad


def yaw_rate(k: ModelConstants, phi, delta, v, delta_dot=0.0):
    r"""Heading rate of Eq. 5, :math:`\dot\psi = p (v\tan\delta + c_\psi\dot\delta) /
    (b\cos\varphi)` with :math:`c_\psi` = ``k.yaw_trail`` (0 in Eq. 5; the trail ``c`` for
    a multibody bicycle, whose rear frame turns as the front contact point swings: on the
    Whipple plant this term is 0.07 rad/s rms of the heading rate in a ride with the
    Sec. V-A disturbance, the fit of its exact yaw rate gives 0.084 m for Table I's 0.087 m)."""
    return k.p * (v * math.tan(delta) + k.yaw_trail * delta_dot) / (k.b * math.cos(phi))


def continuous_derivatives(k: ModelConstants, x, u=None, v_cmd=None) -> np.ndarray:
    r"""Continuous-time derivative :math:`\dot{\mathbf x} = f(\mathbf x, u, v^*)` (Eq. 5, 7, 11).

    Parameters
    ----------
    k : ModelConstants
    x : array_like, shape (10,)
    u : float or None
        Steer-rate command [rad/s]; None: steer rate is a random walk.
    v_cmd : float or None
        Speed command [m/s]; None: speed is a random walk.
    """
    x = np.asarray(x, float)
    v = x[V]
    v_dot = 0.0 if v_cmd is None else drive_accel(k, v, v_cmd)
    dd = 0.0 if u is None else -k.motor_pole * (x[DELTA_DOT] - _clip(u, k.steer_rate_limit))
    out = np.zeros(N_STATE)
    out[X] = v * math.cos(x[PSI])
    out[Y] = v * math.sin(x[PSI])
    out[PSI] = yaw_rate(k, x[PHI], x[DELTA], v, x[DELTA_DOT])
    out[V] = v_dot
    out[PHI] = x[PHI_DOT]
    if k.whipple_roll is None:
        out[PHI_DOT] = roll_acceleration(k, x[PHI], x[PHI_DOT], x[DELTA], v, v_dot,
                                         x[DELTA_DOT])
    else:
        out[PHI_DOT] = whipple_roll_acceleration(k.whipple_roll, x[PHI], x[PHI_DOT], x[DELTA],
                                                 v, x[DELTA_DOT], dd)[0]
    out[DELTA] = x[DELTA_DOT]
    out[DELTA_DOT] = dd
    return out


def drive_accel(k: ModelConstants, v, v_cmd):
    r"""First-order drive model :math:`\dot v = \mathrm{clip}((v^*-v)/\tau_d, \pm a_{max})`."""
    return _clip((v_cmd - v) / k.drive_tau, k.max_accel)


def _clip(val, lim):
    return lim if val > lim else (-lim if val < -lim else val)


def step(k: ModelConstants, x: np.ndarray, h: float, u=None, v_cmd=None):
    r"""One discrete step of the process model and its Jacobian.

    Motor block (Eq. 11, exact zero-order-hold solution, :math:`\alpha = e^{-kh}`):

    .. math::

        \dot\delta_{k+1} = \alpha\dot\delta_k + (1-\alpha)u,\qquad
        \delta_{k+1} = \delta_k + \frac{1-\alpha}{k}\dot\delta_k
                        + \left(h - \frac{1-\alpha}{k}\right)u

    (without a command: :math:`\dot\delta_{k+1} = \dot\delta_k`,
    :math:`\delta_{k+1} = \delta_k + h\dot\delta_k`).  Drive block:
    :math:`v_{k+1} = \beta v_k + (1-\beta)v^*`, :math:`\beta = e^{-h/\tau_d}` (acceleration
    clipped to :math:`a_{max}`).  With the midpoint values :math:`\bar\delta, \bar{\dot\delta},
    \bar v` and :math:`\dot v = (v_{k+1}-v_k)/h`:

    .. math::

        \ddot\varphi = \ddot\varphi_{Eq.7}(\varphi_k, \dot\varphi_k, \bar\delta, \bar v,
                         \dot v, \bar{\dot\delta}),\quad
        \varphi_{k+1} = \varphi_k + h\dot\varphi_k + \tfrac12 h^2\ddot\varphi,\quad
        \dot\varphi_{k+1} = \dot\varphi_k + h\ddot\varphi

        \dot\psi = \dot\psi_{Eq.5}(\varphi_k + \tfrac h2\dot\varphi_k, \bar\delta, \bar v),
        \quad \psi_{k+1} = \psi_k + h\dot\psi,\quad
        (x, y)_{k+1} = (x, y)_k + h\bar v(\cos, \sin)(\psi_k + \tfrac h2\dot\psi)

    Parameters
    ----------
    k : ModelConstants
    x : np.ndarray, shape (10,)
    h : float
        Step [s], small (the caller sub-steps long intervals).
    u, v_cmd : float or None
        Held steer-rate and speed commands (None: random-walk model for that block).

    Returns
    -------
    x_next : np.ndarray, shape (10,)
    F : np.ndarray, shape (10, 10)
        Jacobian of the discrete map (exact for the motor/drive blocks and first order in ``h``
        plus the leading ``h^2`` lean term for the rest).
    """
    # Python floats: scalar arithmetic on numpy scalars is several times slower
    xl = np.asarray(x, float).tolist()
    phi, phid, delta, deld, v, psi = xl[PHI], xl[PHI_DOT], xl[DELTA], xl[DELTA_DOT], xl[V], xl[PSI]
    F = np.eye(N_STATE)
    # --- motor block (exact) ---
    if u is None:
        deld1 = deld
        delta1 = delta + h * deld
        g_d1_dd = h                      # d delta1 / d deld
        alpha = 1.0
    else:
        uu = _clip(u, k.steer_rate_limit)
        alpha = math.exp(-k.motor_pole * h)
        one_m = (1.0 - alpha) / k.motor_pole
        deld1 = alpha * deld + (1.0 - alpha) * uu
        delta1 = delta + one_m * deld + (h - one_m) * uu
        g_d1_dd = one_m
    F[DELTA_DOT, DELTA_DOT] = alpha
    F[DELTA, DELTA_DOT] = g_d1_dd
    # --- drive block ---
    if v_cmd is None:
        v1 = v
        dv1_dv = 1.0
    else:
        a_raw = (v_cmd - v) / k.drive_tau
        if abs(a_raw) > k.max_accel:
            v1 = v + h * _clip(a_raw, k.max_accel)
            dv1_dv = 1.0
        else:
            beta = math.exp(-h / k.drive_tau)
            v1 = beta * v + (1.0 - beta) * v_cmd
            dv1_dv = beta
    F[V, V] = dv1_dv
    vdot = (v1 - v) / h if h > 0 else 0.0
    dvdot_dv = (dv1_dv - 1.0) / h if h > 0 else 0.0
    # midpoint values and their partials (delta_m depends on delta, deld; deld_m on deld)
    dm = 0.5 * (delta + delta1)
    ddm = 0.5 * (deld + deld1)
    vm = 0.5 * (v + v1)
    gdm_dd = 0.5 * g_d1_dd
    gddm_dd = 0.5 * (1.0 + alpha)
    gvm_v = 0.5 * (1.0 + dv1_dv)
    # --- roll ---
    hh = 0.5 * h * h
    if k.whipple_roll is None:
        acc = roll_acceleration(k, phi, phid, dm, vm, vdot, ddm)
        a_phi, a_phid, a_d, a_v, a_vd, a_dd = roll_acceleration_grad(k, phi, phid, dm, vm,
                                                                     vdot, ddm)
        # d acc / d state entries
        acc_v = a_v * gvm_v + a_vd * dvdot_dv
        acc_ddot = a_d * gdm_dd + a_dd * gddm_dd
    else:
        # the steer's mean acceleration over the step, (deld1 - deld) / h (exact for the
        # motor block), reacts on the roll
        ddd = (deld1 - deld) / h if h > 0 else 0.0
        dddd_dd = (alpha - 1.0) / h if h > 0 else 0.0
        acc, (a_phi, a_phid, a_d, a_v, a_dd, a_ddd) = whipple_roll_acceleration(
            k.whipple_roll, phi, phid, dm, vm, ddm, ddd)
        acc_v = a_v * gvm_v
        acc_ddot = a_d * gdm_dd + a_dd * gddm_dd + a_ddd * dddd_dd
    F[PHI, PHI_DOT] = h + hh * a_phid
    F[PHI_DOT, PHI_DOT] = 1.0 + h * a_phid
    F[PHI, PHI] = 1.0 + hh * a_phi
    F[PHI, DELTA] = hh * a_d
    F[PHI, DELTA_DOT] = hh * acc_ddot
    F[PHI, V] = hh * acc_v
    F[PHI_DOT, PHI] = h * a_phi
    F[PHI_DOT, DELTA] = h * a_d
    F[PHI_DOT, DELTA_DOT] = h * acc_ddot
    F[PHI_DOT, V] = h * acc_v
    # --- heading ---
    phim = phi + 0.5 * h * phid
    T = math.tan(dm)
    cphim = math.cos(phim)
    pb = k.p / k.b
    r = pb * (vm * T + k.yaw_trail * ddm) / cphim
    r_v = pb * T / cphim * gvm_v
    r_d = vm * pb * (1.0 + T * T) / cphim
    r_phi = r * math.tan(phim)
    F[PSI, V] = h * r_v
    F[PSI, DELTA] = h * r_d
    F[PSI, DELTA_DOT] = h * (r_d * gdm_dd + pb * k.yaw_trail / cphim * gddm_dd)
    F[PSI, PHI] = h * r_phi
    F[PSI, PHI_DOT] = h * r_phi * 0.5 * h
    # --- position ---
    psim = psi + 0.5 * h * r
    c, s = math.cos(psim), math.sin(psim)
    F[X, PSI] = -h * vm * s
    F[Y, PSI] = h * vm * c
    F[X, V] = h * c * gvm_v
    F[Y, V] = h * s * gvm_v
    half_h = 0.5 * h
    for j, dr in ((DELTA, r_d), (PHI, r_phi)):
        F[X, j] = -h * vm * s * half_h * dr
        F[Y, j] = h * vm * c * half_h * dr
    xn = x.copy()
    xn[X] = x[X] + h * vm * c
    xn[Y] = x[Y] + h * vm * s
    xn[PSI] = psi + h * r
    xn[V] = v1
    xn[PHI] = phi + h * phid + hh * acc
    xn[PHI_DOT] = phid + h * acc
    xn[DELTA] = delta1
    xn[DELTA_DOT] = deld1
    return xn, F


def motor_noise_block(k: ModelConstants, h: float, psd: float) -> np.ndarray:
    r"""Exact discrete covariance of the motor block driven by white noise on the command.

    With :math:`\ddot\delta = -k\dot\delta + k(u + w)`, :math:`E[w(t)w(s)] = s_w\,\delta(t-s)`
    and :math:`\alpha = e^{-kh}`, :math:`\alpha_2 = e^{-2kh}`:

    .. math::

        Q_{\dot\delta\dot\delta} = k s_w \frac{1-\alpha_2}{2},\quad
        Q_{\delta\dot\delta} = s_w\left[(1-\alpha) - \frac{1-\alpha_2}{2}\right],\quad
        Q_{\delta\delta} = s_w\left[h - \frac{2(1-\alpha)}{k} + \frac{1-\alpha_2}{2k}\right]

    Returns
    -------
    np.ndarray, shape (2, 2)
        Covariance of :math:`[\delta, \dot\delta]`.
    """
    kk = k.motor_pole
    a1 = math.exp(-kk * h)
    a2 = a1 * a1
    qdd = kk * psd * (1.0 - a2) / 2.0
    qxd = psd * ((1.0 - a1) - (1.0 - a2) / 2.0)
    qxx = psd * (h - 2.0 * (1.0 - a1) / kk + (1.0 - a2) / (2.0 * kk))
    return np.array([[qxx, qxd], [qxd, qdd]])
