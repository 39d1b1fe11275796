"""The MPC's model state from the estimator's state and the balance PID's internal terms.

The prediction model Eq. 21 has the state ``[psi, x, y, e1, e2, delta_dot, phi_dot, phi,
delta]``. In the bike frame of the current sample (Eq. 22) ``psi = x = y = 0``; the inner-loop
states ``phi, phi_dot, delta, delta_dot`` come from the state estimate (``/bike/state``), and
``e1, e2`` are the PID's states in the coordinates of Eq. 17, reconstructed from the balance
controller's published terms (``/bike/balance/status``: error, integral and derivative terms)
by :func:`pid_model_states`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

__all__ = ["MpcState", "pid_model_states", "as_mpc_state", "state_from_plant"]


def pid_model_states(error: float, i_term: float, d_term: float, gains) -> tuple[float, float]:
    """PID states ``(e1, e2)`` of Eq. 17 that reproduce a PID's integral and derivative terms.

    Eq. 17 (``e1' = -N e1 + e``, ``e2' = e1``) gives the output
    ``C_R x_R + D_R e = Kp e + Ki (N e2 + e1) + Kd N (e - N e1)``, i.e. the integral term is
    ``I = Ki (N e2 + e1)`` (``= Ki int e dt``) and the filtered derivative term
    ``D = Kd N (e - N e1)``. Solving for the states::

        e1 = (e - D / (Kd N)) / N
        e2 = (I / Ki - e1) / N

    Parameters
    ----------
    error : float
        ``e = phi* - phi`` of the PID's last sample, rad.
    i_term, d_term : float
        The PID's integral and derivative contributions to the steer-rate command, rad/s.
    gains : object with ``Kp, Ki, Kd, N``

    Returns
    -------
    e1, e2 : float
        With ``Kd = 0`` the derivative term is ignored (``e1 = e / N``); with ``Ki = 0`` the
        integral is taken as zero.
    """
    N = float(gains.N)
    Kd = float(gains.Kd)
    Ki = float(gains.Ki)
    e1 = (error - d_term / (Kd * N)) / N if Kd != 0.0 else error / N
    integ = i_term / Ki if Ki != 0.0 else 0.0
    return e1, (integ - e1) / N


@dataclass(frozen=True)
class MpcState:
    """What :meth:`bike_mpc.tracker.MpcTracker.step` needs, SI units and radians.

    Attributes
    ----------
    x, y, psi : float
        Pose of the rear contact point in the map frame.
    phi, phi_dot, delta, delta_dot : float
        Lean, lean rate, steer angle, steer rate (bike_model sign conventions).
    e1, e2 : float or None
        PID states in Eq. 17 coordinates (:func:`pid_model_states`). None: the tracker uses
        the quasi-static values ``e1 = (phi*_prev - phi) / N``, ``e2 = -e1 / N`` (zero
        derivative and integral terms).
    v : float
        Measured speed (informational; the model uses the nominal speed).
    """

    x: float
    y: float
    psi: float
    phi: float
    phi_dot: float
    delta: float
    delta_dot: float
    e1: float | None = None
    e2: float | None = None
    v: float = math.nan

    def is_finite(self) -> bool:
        """All fields needed by the model finite (``v`` is not needed)."""
        vals = (self.x, self.y, self.psi, self.phi, self.phi_dot, self.delta, self.delta_dot)
        if not all(math.isfinite(z) for z in vals):
            return False
        return all(z is None or math.isfinite(z) for z in (self.e1, self.e2))


_FIELDS = ("x", "y", "psi", "phi", "phi_dot", "delta", "delta_dot")


def as_mpc_state(obj) -> MpcState:
    """Accept an :class:`MpcState`, a mapping or any object with the attributes of one.

    Raises
    ------
    TypeError
        A required field is missing or not a number.
    """
    if isinstance(obj, MpcState):
        return obj
    get = obj.get if isinstance(obj, Mapping) else (lambda k, d=None: getattr(obj, k, d))
    try:
        vals = {k: float(get(k)) for k in _FIELDS}
    except (TypeError, ValueError) as exc:
        raise TypeError(f"state estimate needs numeric fields {_FIELDS}: {exc}") from None
    e1, e2 = get("e1", None), get("e2", None)
    v = get("v", math.nan)
    return MpcState(**vals, e1=None if e1 is None else float(e1),
                    e2=None if e2 is None else float(e2), v=float(v))


def state_from_plant(s, balance=None, gains=None) -> MpcState:
    """:class:`MpcState` from a ``bike_model.plant`` state vector (ground truth) and,
    optionally, a balance PID's diagnostics.

    Parameters
    ----------
    s : array_like, shape (8,)
        ``[x, y, psi, v, phi, phi_dot, delta, delta_dot]``.
    balance : object, optional
        With ``error`` and either ``i``/``d`` (``bike_balance.pid.BalanceDiagnostics``) or
        ``i_term``/``d_term`` (``bike_msgs/BalanceStatus``).
    gains : object with ``Kp, Ki, Kd, N``; required with ``balance``.
    """
    s = np.asarray(s, dtype=float)
    e1 = e2 = None
    if balance is not None:
        if gains is None:
            raise ValueError("gains are needed to map the PID terms to Eq. 17 states")
        i_term = getattr(balance, "i", None)
        if i_term is None:
            i_term = balance.i_term
        d_term = getattr(balance, "d", None)
        if d_term is None:
            d_term = balance.d_term
        e1, e2 = pid_model_states(balance.error, i_term, d_term, gains)
    return MpcState(x=float(s[0]), y=float(s[1]), psi=float(s[2]), phi=float(s[4]),
                    phi_dot=float(s[5]), delta=float(s[6]), delta_dot=float(s[7]),
                    e1=e1, e2=e2, v=float(s[3]))
