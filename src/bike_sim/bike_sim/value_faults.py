"""Value faults of the sim plant's sensors (``bike faults run``, docs/safety.md; no rclpy).

A value fault leaves the sample's stamp and rate alone and changes what it says, as a failing
sensor does. Each is a :class:`bike_common.fault_windows.FaultWindow` on the plant's ride
clock (the same :class:`~bike_common.fault_windows.FaultSchedule` as the sensor losses):

* ``imu_stuck``: the IMU repeats the gyro and accelerometer values of its last sample before
  the window (a frozen driver or bus);
* ``gyro_step``: every gyro axis reads ``gyro_step_rad_s`` more (a bias step), for good;
* ``gnss_jump``: the fixes in the window lie ``gnss_jump_m`` east of the truth (one fix: a
  window shorter than the GNSS period; a run of them: longer);
* ``gnss_drift``: the fixes drift east at ``gnss_drift_m_s`` from the window's start, for good;
* ``wheel_stuck``: the wheel encoder repeats its last angle and rate before the window;
* ``steer_offset``: the steer encoder reads ``steer_offset_rad`` more, for good.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from bike_common.fault_windows import FaultSchedule

__all__ = ["VALUE_FAULTS", "ValueFaultConfig", "ValueFaults"]

#: the window names of the value faults (in :class:`FaultSchedule`)
VALUE_FAULTS = ("imu_stuck", "gyro_step", "gnss_jump", "gnss_drift", "wheel_stuck",
                "steer_offset")

#: WGS-84 semi-major axis [m] and first eccentricity squared: east metres to degrees of
#: longitude on the parallel of a fix (prime-vertical radius N cos(lat))
_A = 6378137.0
_E2 = 6.69437999014e-3


@dataclass(frozen=True)
class ValueFaultConfig:
    """The values of the value faults (their windows are in the schedule)."""

    gyro_step_rad_s: float = 0.0
    gnss_jump_m: float = 0.0
    gnss_drift_m_s: float = 0.0
    steer_offset_rad: float = 0.0

    def __post_init__(self) -> None:
        for name in ("gyro_step_rad_s", "gnss_jump_m", "gnss_drift_m_s", "steer_offset_rad"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"{name} must be finite, got {getattr(self, name)!r}")


class ValueFaults:
    """The value faults of one plant: call the sample methods in sample order."""

    def __init__(self, schedule: FaultSchedule, config: ValueFaultConfig | None = None):
        self.schedule = schedule
        self.cfg = config or ValueFaultConfig()
        self._imu_last: tuple | None = None     # the last sample before imu_stuck
        self._wheel_last: tuple | None = None
        self._drift_t0: float | None = None

    def _on(self, name: str, t: float, held: bool) -> bool:
        return name in self.schedule.windows and self.schedule.active(name, t, held)

    def imu(self, t: float, held: bool, gyro, accel) -> tuple:
        """(gyro, accel) as the faulty IMU reports them at plant time ``t``."""
        if self._on("imu_stuck", t, held) and self._imu_last is not None:
            gyro, accel = self._imu_last
        else:
            self._imu_last = (tuple(gyro), tuple(accel))
        if self._on("gyro_step", t, held):
            b = self.cfg.gyro_step_rad_s
            gyro = tuple(g + b for g in gyro)
        return gyro, accel

    def joints(self, t: float, held: bool, steer: float, steer_rate: float,
               wheel_angle: float, wheel_rate: float) -> tuple:
        """(steer, steer_rate, wheel_angle, wheel_rate) as the faulty encoders report them."""
        if self._on("wheel_stuck", t, held) and self._wheel_last is not None:
            wheel_angle, wheel_rate = self._wheel_last
        else:
            self._wheel_last = (wheel_angle, wheel_rate)
        if self._on("steer_offset", t, held):
            steer = steer + self.cfg.steer_offset_rad
        return steer, steer_rate, wheel_angle, wheel_rate

    def gnss(self, t: float, held: bool, lat: float, lon: float) -> tuple:
        """(lat, lon) [deg] of the faulty fix: moved east by the jump and the drift."""
        east = 0.0
        if self._on("gnss_jump", t, held):
            east += self.cfg.gnss_jump_m
        if self._on("gnss_drift", t, held):
            if self._drift_t0 is None:
                self._drift_t0 = t
            east += self.cfg.gnss_drift_m_s * (t - self._drift_t0)
        if east:
            phi = math.radians(lat)
            n = _A / math.sqrt(1.0 - _E2 * math.sin(phi) ** 2)
            lon = lon + math.degrees(east / (n * math.cos(phi)))
        return lat, lon
