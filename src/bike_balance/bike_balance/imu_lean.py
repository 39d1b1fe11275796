r"""Lean and lean rate from the IMU alone: the balance fallback's estimate (no rclpy).

When ``/bike/state`` is stale or invalid, ``balance_node`` keeps the bike upright on this
estimate (:class:`bike_balance.balance_loop.BalanceLoop`, STATE_FALLBACK). It is a
complementary filter, seeded from every used state (so it starts from the last good one):

* the lean rate is the gyro's roll rate, :math:`\dot\phi = -\omega_x` (the IMU model of
  :mod:`bike_model.sensors`: ``gyro = [-phi_dot, -psi_dot sin(phi), psi_dot cos(phi)]`` in
  ``imu_link``);
* the lean integrates it from the seed and is pulled, with time constant ``tau_s``, towards the
  lean the accelerometer gives once the turn's centripetal part is known: with
  :math:`\dot\psi = \omega_z\cos\hat\phi - \omega_y\sin\hat\phi` and the speed ``v`` of the last
  good state, the specific force ``(a_y, a_z)`` is ``(v psi_dot, g)`` rolled by
  :math:`-\phi`, so :math:`\phi = \mathrm{atan2}(v\dot\psi, g) - \mathrm{atan2}(a_y, a_z)`.

The gyro alone would drift with its bias; the accelerometer alone is noisy and wrong while the
lean accelerates; together they hold the lean within a degree for many seconds in the sim
(``test_balance_fallback.py``).
"""

from __future__ import annotations

import math

__all__ = ["ImuLean"]


class ImuLean:
    """See the module docstring. Times are integer nanoseconds of the IMU stamps (the same
    time base as the state stamps: the estimator stamps a state with its newest sensor's)."""

    def __init__(self, tau_s: float = 0.5, g: float = 9.82, max_gap_s: float = 0.1):
        if not (math.isfinite(tau_s) and tau_s > 0):
            raise ValueError(f"tau_s must be finite and > 0, got {tau_s!r}")
        self.tau_s = tau_s
        self.g = g
        self.max_gap_s = max_gap_s
        self.phi = 0.0
        self.phi_dot = 0.0
        self.v = math.nan
        self.stamp_ns: int | None = None
        self.seeded = False
        self.samples = 0
        self.rejected = 0

    def seed(self, phi: float, phi_dot: float, v: float, stamp_ns: int) -> None:
        """Start (again) from a good state."""
        self.phi, self.phi_dot, self.v = float(phi), float(phi_dot), float(v)
        self.stamp_ns = int(stamp_ns)
        self.seeded = True

    def update(self, gyro, accel, stamp_ns: int) -> bool:
        """One IMU sample (imu_link, rad/s and m/s^2); False (counted) if not finite, out of
        order or before the first seed."""
        gx, gy, gz = gyro
        ay, az = accel[1], accel[2]
        if not all(math.isfinite(x) for x in (gx, gy, gz, ay, az)):
            self.rejected += 1
            return False
        if not self.seeded or self.stamp_ns is None:
            return False
        if stamp_ns <= self.stamp_ns:
            if self.stamp_ns - stamp_ns > self.max_gap_s * 1e9:
                self.stamp_ns = int(stamp_ns)   # the time base stepped back: go on from here
            return False   # older than the seed (a state carries the newest sensor stamp)
        dt = min((stamp_ns - self.stamp_ns) * 1e-9, self.max_gap_s)
        self.stamp_ns = int(stamp_ns)
        self.phi_dot = -gx
        phi = self.phi + self.phi_dot * dt
        if math.isfinite(self.v):
            c, s = math.cos(phi), math.sin(phi)
            psi_dot = gz * c - gy * s
            meas = math.atan2(self.v * psi_dot, self.g) - math.atan2(ay, az)
            phi += (meas - phi) * min(1.0, dt / self.tau_s)
        self.phi = phi
        self.samples += 1
        return True
