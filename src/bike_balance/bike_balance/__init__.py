"""Balance controller of the riderless bicycle (Persson et al., Sec. IV-A).

Pure Python, never imports rclpy. Public names:

- :class:`bike_balance.pid.BalancePid` -- discrete real PID (Eq. 13 / Eq. 17) with anti-windup,
  steer-rate saturation, steer-angle protection and derivative on measurement;
  :class:`~bike_balance.pid.BalanceLimits`, :class:`~bike_balance.pid.BalanceOptions`,
  :class:`~bike_balance.pid.BalanceDiagnostics`, :class:`~bike_balance.pid.BalanceInputError`.
- :mod:`bike_balance.pso` -- particle swarm optimiser with the constriction factor of Eq. 16.
- :mod:`bike_balance.tuning` -- the PID tuning cost of Eq. 15, vectorised over a swarm, and
  :func:`~bike_balance.tuning.tune_pid`.
- :mod:`bike_balance.cli` -- ``bike tune-pid``.
"""

from .pid import (
    BalanceDiagnostics,
    BalanceInputError,
    BalanceLimits,
    BalanceOptions,
    BalancePid,
    Gains,
    derivative_pole,
    table2_gains,
)

__all__ = [
    "BalanceDiagnostics",
    "BalanceInputError",
    "BalanceLimits",
    "BalanceOptions",
    "BalancePid",
    "Gains",
    "derivative_pole",
    "table2_gains",
]
