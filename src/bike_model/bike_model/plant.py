"""Nonlinear point-mass bicycle plant (Persson et al. Eq. 1-7, 11) with drive model.

State (index constants below)::

    [x, y, psi, v, phi, phi_dot, delta, delta_dot]

Sign conventions
----------------
* ``x, y``: position of the rear-wheel contact point (``base_link``) in the ``map`` frame,
  ENU (x east, y north), metres (REP-103).
* ``psi``: heading of the wheelbase line, measured from +x (east) counter-clockwise, rad.
* ``v``: forward speed of the rear contact point, m/s (non-holonomic: no side slip).
* ``delta``: steer angle about the (tilted, upward) steering axis, ``delta > 0`` steers left,
  so ``delta > 0`` gives ``psi_dot > 0`` (Eq. 5).
* ``phi``: lean angle with the paper's sign, ``phi > 0`` is a lean to the **left** (the top
  of the bike moves towards +y of the heading frame). This is the sign that makes Eq. 7/9
  physical: in a steady left turn (``delta > 0``) the equilibrium lean of Eq. 9 is
  ``phi > 0``, i.e. into the turn, and ``tan(phi) = v^2 / (g R)``. In REP-103 terms the
  ``base_link`` frame (x forward, y left, z up) is rolled by **-phi** about its x axis:
  ``R_map_base = Rz(psi) @ Rx(-phi)``; an IMU gyro x reads ``-phi_dot`` (see
  :mod:`bike_model.sensors`).

Equations
---------
* Eq. 1-2 (curvature): ``sigma = tan(beta) = tan(delta) p / cos(phi)``, ``p = sin(lambda)``.
* Eq. 5 (kinematics): ``x' = v cos psi``, ``y' = v sin psi``, ``psi' = sigma v / b``.
* Curvature rate (the paper's Eq. 4 only gives the small-angle form ``omega ~ p delta_dot``),
  differentiated exactly from Eq. 1-2::

      omega_sigma = d(sigma)/dt = p delta_dot / (cos(delta)^2 cos(phi)) + sigma tan(phi) phi_dot

* Eq. 7 (roll)::

      h^2 phi'' = g (h sin(phi) + c a p^2 / b tan(delta))
                  - (1 - h p / b tan(delta) tan(phi)) h p / b tan(delta) v^2
                  - a h p / b tan(delta) v'
                  - a h / b cos(phi) v omega_sigma

  (Eq. 6 as printed has the opposite sign on ``v omega_sigma``; Eq. 7 is the one consistent
  with the linearisation Eq. 8-9 and is used here.)
* Eq. 11 (steer motor): ``delta_dot' = -100 delta_dot + 100 u`` with
  ``u = clip(delta_dot_cmd + d(t), +-steer_rate_limit_rad_s)``, ``d`` the input disturbance.
* Drive: ``v' = clip((v_cmd - v) / drive_tau_s, +-max_accel_m_s2)``.
* Steer stop: after every step ``delta`` is clipped to ``+-steer_limit_rad`` and ``delta_dot``
  is zeroed if it points further outward.
* Fall: once ``|phi| > fall_angle_rad`` the flag :attr:`Plant.fallen` latches and the state
  freezes (time still advances).

Integration is classical RK4 with a fixed step (1 ms default) and zero-order-held inputs,
written with scalar ``math`` (no numpy in the inner loop) for speed.
"""

from __future__ import annotations

import math

import numpy as np

from .params import BikeParams

__all__ = [
    "X", "Y", "PSI", "V", "PHI", "PHI_DOT", "DELTA", "DELTA_DOT", "N_STATE",
    "STATE_NAMES", "Plant", "upright_state", "make_rk4",
]

X, Y, PSI, V, PHI, PHI_DOT, DELTA, DELTA_DOT = range(8)
N_STATE = 8
STATE_NAMES = ("x", "y", "psi", "v", "phi", "phi_dot", "delta", "delta_dot")

_MOTOR_A = -100.0  # Eq. 11
_MOTOR_B = 100.0


def upright_state(v, x=0.0, y=0.0, psi=0.0, phi=0.0) -> np.ndarray:
    """State vector for riding straight at speed ``v`` (steer angle and rates zero)."""
    s = np.zeros(N_STATE)
    s[X], s[Y], s[PSI], s[V], s[PHI] = x, y, psi, v, phi
    return s


def make_rk4(params: BikeParams):
    """Build scalar closures ``(deriv, rk4)`` for ``params``.

    ``deriv(psi, v, phi, phid, dl, dld, u, vcmd)`` returns the 8 state derivatives as a tuple;
    ``rk4(x, y, psi, v, phi, phid, dl, dld, u, vcmd, h)`` returns the new 8 states and the
    distance travelled in the step, ``u`` being the saturated motor input (desired steer rate
    plus disturbance).
    """
    g, h, a, b, c, p = params.g, params.h, params.a, params.b, params.c, params.p
    inv_h2 = 1.0 / (h * h)
    gh = g * h
    gcap2_b = g * c * a * p * p / b
    hp_b = h * p / b
    ahp_b = a * h * p / b
    ah_b = a * h / b
    p_b = p / b
    inv_tau = 1.0 / params.drive_tau_s
    amax = params.max_accel_m_s2
    sin, cos, tan = math.sin, math.cos, math.tan

    def deriv(psi, v, phi, phid, dl, dld, u, vcmd):
        sphi = sin(phi)
        cphi = cos(phi)
        td = tan(dl)
        icphi = 1.0 / cphi
        vd = (vcmd - v) * inv_tau
        if vd > amax:
            vd = amax
        elif vd < -amax:
            vd = -amax
        ws = p * dld * (1.0 + td * td) * icphi + p * td * sphi * icphi * icphi * phid
        phidd = (
            gh * sphi + gcap2_b * td
            - (1.0 - hp_b * td * sphi * icphi) * hp_b * td * v * v
            - ahp_b * td * vd
            - ah_b * cphi * v * ws
        ) * inv_h2
        return (v * cos(psi), v * sin(psi), p_b * td * icphi * v, vd, phid, phidd, dld,
                _MOTOR_A * dld + _MOTOR_B * u)

    def rk4(x, y, psi, v, phi, phid, dl, dld, u, vcmd, hs):
        # stage 1
        sphi = sin(phi); cphi = cos(phi); td = tan(dl); ic = 1.0 / cphi  # noqa: E702
        vd1 = (vcmd - v) * inv_tau
        vd1 = amax if vd1 > amax else (-amax if vd1 < -amax else vd1)
        ws = p * dld * (1.0 + td * td) * ic + p * td * sphi * ic * ic * phid
        k1x = v * cos(psi); k1y = v * sin(psi); k1p = p_b * td * ic * v  # noqa: E702
        k1f = phid
        k1fd = (gh * sphi + gcap2_b * td - (1.0 - hp_b * td * sphi * ic) * hp_b * td * v * v
                - ahp_b * td * vd1 - ah_b * cphi * v * ws) * inv_h2
        k1d = dld
        k1dd = _MOTOR_A * dld + _MOTOR_B * u
        # stage 2
        hh = 0.5 * hs
        psi2 = psi + hh * k1p; v2 = v + hh * vd1; phi2 = phi + hh * k1f  # noqa: E702
        phid2 = phid + hh * k1fd; dl2 = dl + hh * k1d; dld2 = dld + hh * k1dd  # noqa: E702
        sphi = sin(phi2); cphi = cos(phi2); td = tan(dl2); ic = 1.0 / cphi  # noqa: E702
        vd2 = (vcmd - v2) * inv_tau
        vd2 = amax if vd2 > amax else (-amax if vd2 < -amax else vd2)
        ws = p * dld2 * (1.0 + td * td) * ic + p * td * sphi * ic * ic * phid2
        k2x = v2 * cos(psi2); k2y = v2 * sin(psi2); k2p = p_b * td * ic * v2  # noqa: E702
        k2f = phid2
        k2fd = (gh * sphi + gcap2_b * td - (1.0 - hp_b * td * sphi * ic) * hp_b * td * v2 * v2
                - ahp_b * td * vd2 - ah_b * cphi * v2 * ws) * inv_h2
        k2d = dld2
        k2dd = _MOTOR_A * dld2 + _MOTOR_B * u
        # stage 3
        psi3 = psi + hh * k2p; v3 = v + hh * vd2; phi3 = phi + hh * k2f  # noqa: E702
        phid3 = phid + hh * k2fd; dl3 = dl + hh * k2d; dld3 = dld + hh * k2dd  # noqa: E702
        sphi = sin(phi3); cphi = cos(phi3); td = tan(dl3); ic = 1.0 / cphi  # noqa: E702
        vd3 = (vcmd - v3) * inv_tau
        vd3 = amax if vd3 > amax else (-amax if vd3 < -amax else vd3)
        ws = p * dld3 * (1.0 + td * td) * ic + p * td * sphi * ic * ic * phid3
        k3x = v3 * cos(psi3); k3y = v3 * sin(psi3); k3p = p_b * td * ic * v3  # noqa: E702
        k3f = phid3
        k3fd = (gh * sphi + gcap2_b * td - (1.0 - hp_b * td * sphi * ic) * hp_b * td * v3 * v3
                - ahp_b * td * vd3 - ah_b * cphi * v3 * ws) * inv_h2
        k3d = dld3
        k3dd = _MOTOR_A * dld3 + _MOTOR_B * u
        # stage 4
        psi4 = psi + hs * k3p; v4 = v + hs * vd3; phi4 = phi + hs * k3f  # noqa: E702
        phid4 = phid + hs * k3fd; dl4 = dl + hs * k3d; dld4 = dld + hs * k3dd  # noqa: E702
        sphi = sin(phi4); cphi = cos(phi4); td = tan(dl4); ic = 1.0 / cphi  # noqa: E702
        vd4 = (vcmd - v4) * inv_tau
        vd4 = amax if vd4 > amax else (-amax if vd4 < -amax else vd4)
        ws = p * dld4 * (1.0 + td * td) * ic + p * td * sphi * ic * ic * phid4
        k4x = v4 * cos(psi4); k4y = v4 * sin(psi4); k4p = p_b * td * ic * v4  # noqa: E702
        k4fd = (gh * sphi + gcap2_b * td - (1.0 - hp_b * td * sphi * ic) * hp_b * td * v4 * v4
                - ahp_b * td * vd4 - ah_b * cphi * v4 * ws) * inv_h2
        k4dd = _MOTOR_A * dld4 + _MOTOR_B * u
        h6 = hs / 6.0
        return (
            x + h6 * (k1x + 2.0 * (k2x + k3x) + k4x),
            y + h6 * (k1y + 2.0 * (k2y + k3y) + k4y),
            psi + h6 * (k1p + 2.0 * (k2p + k3p) + k4p),
            v + h6 * (vd1 + 2.0 * (vd2 + vd3) + vd4),
            phi + h6 * (k1f + 2.0 * (k2f + k3f) + phid4),
            phid + h6 * (k1fd + 2.0 * (k2fd + k3fd) + k4fd),
            dl + h6 * (k1d + 2.0 * (k2d + k3d) + dld4),
            dld + h6 * (k1dd + 2.0 * (k2dd + k3dd) + k4dd),
            h6 * (v + 2.0 * (v2 + v3) + v4),
        )

    return deriv, rk4


class Plant:
    """Nonlinear bicycle plant integrated with fixed-step RK4.

    Parameters
    ----------
    params : BikeParams
        Bicycle parameters (Table I + plant extras).
    dt : float
        Integration step, s (default 1 ms = 1 kHz).
    disturbance : callable or None
        ``t -> rad/s`` added to the desired steer rate before the motor (e.g.
        :meth:`bike_model.noise.PaperNoise.disturbance`); evaluated once per step at the step's
        start time (zero-order hold within a step).

    Attributes
    ----------
    t : float
        Simulation time, s.
    fallen : bool
        Latched once ``|phi| > params.fall_angle_rad``; the state then freezes.
    v_dot : float
        Drive-model acceleration ``v'`` at the current state and last speed command, m/s^2.
    distance : float
        Distance travelled by the rear contact point (rear wheel odometer), m.
    last_input : float
        Saturated motor input ``u`` (desired steer rate + disturbance) of the last step.
    """

    def __init__(self, params: BikeParams | None = None, dt: float = 1e-3, disturbance=None):
        self.params = params if params is not None else BikeParams()
        if not dt > 0:
            raise ValueError("dt must be > 0")
        self.dt = float(dt)
        self.disturbance = disturbance
        self._deriv, self._rk4 = make_rk4(self.params)
        self._ulim = self.params.steer_rate_limit_rad_s
        self._dlim = self.params.steer_limit_rad
        self._fall = self.params.fall_angle_rad
        self.reset()

    # ------------------------------------------------------------------ state
    def reset(self, state=None, t: float = 0.0) -> np.ndarray:
        """Set the state (default: all zeros, standing upright) and time; clear ``fallen``."""
        if state is None:
            s = [0.0] * N_STATE
        else:
            arr = np.asarray(state, dtype=float).reshape(-1)
            if arr.shape != (N_STATE,):
                raise ValueError(f"state must have {N_STATE} elements, got {arr.shape}")
            if not np.all(np.isfinite(arr)):
                raise ValueError("state must be finite")
            s = [float(z) for z in arr]
        self._s = s
        self.t = float(t)
        self.fallen = False
        self.v_dot = 0.0
        self.distance = 0.0
        self.last_input = 0.0
        self._step_count = 0
        self._t0 = self.t
        self._check_fall()
        return self.state

    @property
    def state(self) -> np.ndarray:
        """Copy of the state vector ``[x, y, psi, v, phi, phi_dot, delta, delta_dot]``."""
        return np.array(self._s)

    @state.setter
    def state(self, value) -> None:
        """Assigning the state is ``reset(value, t)`` (keeps ``t``, clears fallen/odometer)."""
        self.reset(value, self.t)

    @property
    def fall_reason(self) -> str | None:
        """``lean`` once fallen (``|phi|`` beyond ``fall_angle_rad``), else ``None``."""
        return "lean" if self.fallen else None

    def _check_fall(self) -> None:
        if abs(self._s[PHI]) > self._fall:
            self.fallen = True

    # --------------------------------------------------------------- dynamics
    def derivatives(self, state, steer_rate_cmd: float, speed_cmd: float) -> np.ndarray:
        """State derivative ``f(state, u)`` (Eq. 5, 7, 11 and the drive model).

        ``steer_rate_cmd`` is the total desired steer rate entering the motor (the disturbance
        is *not* added here); it is saturated at ``steer_rate_limit_rad_s``. The steer stop is
        not applied (it is a projection after each step).
        """
        s = np.asarray(state, dtype=float)
        u = float(steer_rate_cmd)
        u = max(-self._ulim, min(self._ulim, u))
        d = self._deriv(float(s[PSI]), float(s[V]), float(s[PHI]), float(s[PHI_DOT]),
                        float(s[DELTA]), float(s[DELTA_DOT]), u, float(speed_cmd))
        return np.array(d)

    def _one(self, ucmd: float, vcmd: float, h: float) -> None:
        s = self._s
        if self.fallen:
            self.t += h
            return
        u = ucmd
        dist = self.disturbance
        if dist is not None:
            u += dist(self.t)
        ul = self._ulim
        if u > ul:
            u = ul
        elif u < -ul:
            u = -ul
        self.last_input = u
        x, y, psi, v, phi, phid, dl, dld, ds = self._rk4(
            s[0], s[1], s[2], s[3], s[4], s[5], s[6], s[7], u, vcmd, h)
        lim = self._dlim
        if dl > lim:
            dl = lim
            if dld > 0.0:
                dld = 0.0
        elif dl < -lim:
            dl = -lim
            if dld < 0.0:
                dld = 0.0
        self._s = [x, y, psi, v, phi, phid, dl, dld]
        self.distance += ds
        self._step_count += 1
        # time as t0 + n*dt (no drift from repeated addition)
        self.t = self._t0 + self._step_count * h if h == self.dt else self.t + h
        if h != self.dt:
            self._t0 = self.t
            self._step_count = 0
        if abs(phi) > self._fall:
            self.fallen = True

    def step(self, steer_rate_cmd: float, speed_cmd: float, dt: float | None = None) -> np.ndarray:
        """Advance one RK4 step of length ``dt`` (default ``self.dt``); return the new state.

        Parameters
        ----------
        steer_rate_cmd : float
            Desired steer rate ``delta_dot*`` from the balance controller, rad/s.
        speed_cmd : float
            Speed command for the drive model, m/s.
        """
        self._one(float(steer_rate_cmd), float(speed_cmd), self.dt if dt is None else float(dt))
        self._update_vdot(float(speed_cmd))
        return np.array(self._s)

    def advance(self, steer_rate_cmd: float, speed_cmd: float, duration: float) -> np.ndarray:
        """Integrate ``round(duration / dt)`` steps with zero-order-held inputs; return state.

        Equivalent to calling :meth:`step` that many times (same arithmetic), but with the loop
        inlined for speed.
        """
        n = int(round(float(duration) / self.dt))
        vc = float(speed_cmd)
        if self.fallen or n <= 0:
            for _ in range(max(n, 0)):
                self._one(float(steer_rate_cmd), vc, self.dt)
            self._update_vdot(vc)
            return np.array(self._s)
        ucmd = float(steer_rate_cmd)
        h = self.dt
        rk4 = self._rk4
        dist = self.disturbance
        ul = self._ulim
        lim = self._dlim
        fall = self._fall
        x, y, psi, v, phi, phid, dl, dld = self._s
        t0 = self._t0
        cnt = self._step_count
        t = self.t
        total = 0.0
        u = ucmd
        done = 0
        for _ in range(n):
            u = ucmd if dist is None else ucmd + dist(t)
            if u > ul:
                u = ul
            elif u < -ul:
                u = -ul
            x, y, psi, v, phi, phid, dl, dld, ds = rk4(x, y, psi, v, phi, phid, dl, dld, u, vc, h)
            if dl > lim:
                dl = lim
                if dld > 0.0:
                    dld = 0.0
            elif dl < -lim:
                dl = -lim
                if dld < 0.0:
                    dld = 0.0
            total += ds
            cnt += 1
            t = t0 + cnt * h
            done += 1
            if phi > fall or phi < -fall:
                self.fallen = True
                break
        self._s = [x, y, psi, v, phi, phid, dl, dld]
        self.distance += total
        self._step_count = cnt
        self.t = t
        self.last_input = u
        for _ in range(n - done):  # fallen: the state is frozen, time advances
            self._one(ucmd, vc, h)
        self._update_vdot(vc)
        return np.array(self._s)

    def _update_vdot(self, vcmd: float) -> None:
        if self.fallen:
            self.v_dot = 0.0
            return
        vd = (vcmd - self._s[V]) / self.params.drive_tau_s
        a = self.params.max_accel_m_s2
        self.v_dot = max(-a, min(a, vd))
