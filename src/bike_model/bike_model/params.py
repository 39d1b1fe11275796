"""Bicycle parameters: Table I of Persson et al. plus the simulation plant extras.

YAML format (one mapping, SI units except the head angle in degrees)::

    a: 0.473              # m, CoG ahead of the rear contact point O (x)
    h: 0.515              # m, CoG height above O (z)
    g: 9.82               # m/s^2, gravity
    b: 1.080              # m, wheelbase
    m: 23.72              # kg, mass (cancels out of Eq. 7, kept for completeness)
    c: 0.087              # m, trail
    head_angle_deg: 72.95 # deg, head (caster) angle lambda, p = sin(lambda)
    # optional plant extras (defaults below):
    steer_limit_rad: 1.0472          # pi/3, max |delta| (MPC output bound of Table III)
    steer_rate_limit_rad_s: 20.0     # max |desired steer rate| fed to the motor Eq. 11
    drive_tau_s: 0.5                 # first-order speed response time constant
    max_accel_m_s2: 1.5              # |v_dot| limit of the drive model
    fall_angle_rad: 0.7854           # pi/4, |phi| beyond this counts as a fall

The seven Table I keys are required; the extras are optional. Unknown keys are errors
(they are almost always typos).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

from bike_model.yaml_file import read_yaml

__all__ = ["BikeParams", "ParamsError", "load_params", "save_params", "TABLE1_KEYS", "EXTRA_KEYS"]

TABLE1_KEYS = ("a", "h", "g", "b", "m", "c", "head_angle_deg")
EXTRA_KEYS = (
    "steer_limit_rad",
    "steer_rate_limit_rad_s",
    "drive_tau_s",
    "max_accel_m_s2",
    "fall_angle_rad",
)


class ParamsError(ValueError):
    """A parameter file or value is invalid. The message is one line naming the key."""


@dataclass(frozen=True)
class BikeParams:
    """Bicycle parameters (Table I) and plant extras. SI units, head angle in degrees.

    Attributes
    ----------
    a : float
        CoG position ahead of the rear contact point O, m (Table I: 0.473).
    h : float
        CoG height, m (0.515).
    g : float
        Gravity, m/s^2 (9.82).
    b : float
        Wheelbase, m (1.080).
    m : float
        Mass, kg (23.72). Cancels out of Eq. 7.
    c : float
        Trail, m (0.087).
    head_angle_deg : float
        Head (caster) angle lambda in degrees, in (0, 90) (72.95).
    steer_limit_rad : float
        Plant steer-angle stop, max |delta| (default pi/3).
    steer_rate_limit_rad_s : float
        Saturation of the desired steer rate entering the motor model Eq. 11 (default 20).
    drive_tau_s : float
        Time constant of the first-order drive model v_dot = (v_cmd - v) / tau (default 0.5 s).
    max_accel_m_s2 : float
        Limit on |v_dot| of the drive model (default 1.5 m/s^2).
    fall_angle_rad : float
        |phi| above this latches ``Plant.fallen`` (default pi/4).
    """

    a: float = 0.473
    h: float = 0.515
    g: float = 9.82
    b: float = 1.080
    m: float = 23.72
    c: float = 0.087
    head_angle_deg: float = 72.95
    steer_limit_rad: float = math.pi / 3
    steer_rate_limit_rad_s: float = 20.0
    drive_tau_s: float = 0.5
    max_accel_m_s2: float = 1.5
    fall_angle_rad: float = math.pi / 4

    def __post_init__(self):
        for f in fields(self):
            val = getattr(self, f.name)
            if isinstance(val, bool) or not isinstance(val, (int, float)):
                raise ParamsError(f"{f.name}: expected a number, got {val!r}")
            if not math.isfinite(val):
                raise ParamsError(f"{f.name}: must be finite, got {val!r}")
            object.__setattr__(self, f.name, float(val))
        for key in ("a", "h", "g", "b", "m"):
            if getattr(self, key) <= 0.0:
                raise ParamsError(f"{key}: must be > 0, got {getattr(self, key)!r}")
        if self.c < 0.0:
            raise ParamsError(f"c: trail must be >= 0, got {self.c!r}")
        if not 0.0 < self.head_angle_deg < 90.0:
            raise ParamsError(
                f"head_angle_deg: must be in (0, 90) degrees, got {self.head_angle_deg!r}"
            )
        for key in EXTRA_KEYS:
            if getattr(self, key) <= 0.0:
                raise ParamsError(f"{key}: must be > 0, got {getattr(self, key)!r}")
        if self.steer_limit_rad >= math.pi / 2:
            raise ParamsError(f"steer_limit_rad: must be < pi/2, got {self.steer_limit_rad!r}")
        if self.fall_angle_rad >= math.pi / 2:
            raise ParamsError(f"fall_angle_rad: must be < pi/2, got {self.fall_angle_rad!r}")

    @property
    def lam(self) -> float:
        """Head (caster) angle lambda in radians."""
        return math.radians(self.head_angle_deg)

    @property
    def p(self) -> float:
        """``p = sin(lambda)`` (Eq. 7)."""
        return math.sin(self.lam)

    def to_dict(self) -> dict:
        """All fields as a plain dict (the YAML mapping written by :func:`save_params`)."""
        return asdict(self)


def load_params(path) -> BikeParams:
    """Load :class:`BikeParams` from a YAML file.

    Raises
    ------
    ParamsError
        One line naming the problem: file missing/unreadable, not YAML, not a mapping,
        missing Table I key, unknown key, non-numeric value, negative length, head angle
        outside (0, 90).
    """
    data = read_yaml(path, ParamsError)
    if not isinstance(data, dict):
        kind = type(data).__name__
        raise ParamsError(f"{path}: expected a YAML mapping of parameters, got {kind}")
    for key in TABLE1_KEYS:
        if key not in data:
            raise ParamsError(f"{key}: missing required key in {path}")
    unknown = sorted(str(k) for k in data if k not in TABLE1_KEYS and k not in EXTRA_KEYS)
    if unknown:
        raise ParamsError(f"{unknown[0]}: unknown key in {path}")
    try:
        return BikeParams(**{str(k): v for k, v in data.items()})
    except ParamsError as exc:
        raise ParamsError(f"{exc} (in {path})") from None


def save_params(params: BikeParams, path) -> None:
    """Write ``params`` as YAML with every key (Table I keys first, then the extras)."""
    import yaml

    d = params.to_dict()
    ordered = {k: d[k] for k in TABLE1_KEYS + EXTRA_KEYS}
    with open(path, "w", encoding="utf-8") as fh:
        yaml.safe_dump(ordered, fh, sort_keys=False)
