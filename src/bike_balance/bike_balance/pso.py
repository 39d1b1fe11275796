"""Particle swarm optimisation with constriction coefficient (Persson et al., Sec. IV-A, Eq. 16).

Global-best PSO in the constriction form of Clerc and Kennedy, as the paper describes it::

    v <- chi v + c_L (p_best - x) + c_G (g_best - x),    c_L ~ U(0, chi phi1), c_G ~ U(0, chi phi2)
    x <- clip(x + v, lower, upper)

drawn per particle and per dimension, with Eq. 16::

    chi = 2 kappa / |2 - phi - sqrt(phi^2 - 4 phi)|,   phi = phi1 + phi2 > 4

(``phi1 = phi2 = 2.05``, ``kappa = 1`` give ``chi = 0.72984``). A particle that leaves the
box is put back on the violated bound and that velocity component is zeroed (absorbing
walls), so every evaluated position respects the bounds. Velocities are limited to the box
width. The objective is evaluated for the whole swarm at once (``fun(X)`` with ``X`` of shape
``(swarm, dim)`` returns ``(swarm,)``); non-finite values count as ``+inf``.

Stopping rule: at most ``max_iterations`` iterations (1000 as in the paper), and earlier when
the global best has not improved by more than ``tol * (1 + |f_best|)`` for
``stall_iterations`` consecutive iterations.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

__all__ = ["PsoResult", "constriction", "pso_minimize"]


def constriction(phi1: float = 2.05, phi2: float = 2.05, kappa: float = 1.0) -> float:
    """Constriction coefficient, Eq. 16: ``chi = 2 kappa / |2 - phi - sqrt(phi^2 - 4 phi)|``.

    Parameters
    ----------
    phi1, phi2 : float
        Local and global acceleration limits; ``phi = phi1 + phi2`` must exceed 4.
    kappa : float
        In (0, 1]; 1 in the paper.

    Returns
    -------
    float
        ``chi`` (0.729843788 for the paper's values).
    """
    phi = phi1 + phi2
    if not phi > 4.0:
        raise ValueError(f"Eq. 16 needs phi1 + phi2 > 4, got {phi}")
    if not 0.0 < kappa <= 1.0:
        raise ValueError(f"kappa must be in (0, 1], got {kappa}")
    return 2.0 * kappa / abs(2.0 - phi - math.sqrt(phi * phi - 4.0 * phi))


@dataclass
class PsoResult:
    """Outcome of :func:`pso_minimize`.

    Attributes
    ----------
    x : ndarray
        Best position found.
    fun : float
        Objective at ``x``.
    iterations : int
        Iterations run (the initial evaluation is iteration 0, not counted).
    evaluations : int
        Objective evaluations (particles x (iterations + 1)).
    stop_reason : str
        ``"stall"`` (stopping rule) or ``"max_iterations"``.
    history : ndarray
        Global best value after each iteration (length ``iterations + 1``).
    chi : float
        Constriction coefficient used.
    """

    x: np.ndarray
    fun: float
    iterations: int
    evaluations: int
    stop_reason: str
    history: np.ndarray = field(repr=False)
    chi: float = 0.0


def pso_minimize(fun: Callable[[np.ndarray], np.ndarray], lower, upper, *, swarm_size: int = 40,
                 max_iterations: int = 1000, seed: int = 0, phi1: float = 2.05,
                 phi2: float = 2.05, kappa: float = 1.0, stall_iterations: int = 60,
                 tol: float = 1e-9, initial: np.ndarray | None = None,
                 on_iteration: Callable[[int, float], None] | None = None) -> PsoResult:
    """Minimise a vectorised objective over a box with constriction PSO (Eq. 16).

    Parameters
    ----------
    fun : callable
        ``fun(X) -> costs``: ``X`` of shape ``(n, dim)``, costs of shape ``(n,)``.
    lower, upper : array_like
        Box bounds, shape ``(dim,)``, ``lower < upper``.
    swarm_size : int
        Number of particles.
    max_iterations : int
        Upper bound on iterations (the paper: 1000).
    seed : int
        Seed of the ``numpy.random.Generator`` (same seed, same result).
    phi1, phi2, kappa : float
        Eq. 16 parameters.
    stall_iterations, tol : int, float
        Stop when the best value improved by at most ``tol * (1 + |best|)`` over the last
        ``stall_iterations`` iterations.
    initial : ndarray, optional
        Positions ``(k, dim)``, ``k <= swarm_size``, that replace the first random particles
        (clipped to the box).
    on_iteration : callable, optional
        ``on_iteration(it, best)`` after each iteration (a progress bar); it does not change
        the result.

    Returns
    -------
    PsoResult
    """
    lo = np.asarray(lower, dtype=float).ravel()
    hi = np.asarray(upper, dtype=float).ravel()
    if lo.shape != hi.shape or not np.all(hi > lo):
        raise ValueError("need lower < upper with equal shapes")
    if swarm_size < 2 or max_iterations < 0 or stall_iterations < 1:
        raise ValueError("swarm_size >= 2, max_iterations >= 0, stall_iterations >= 1")
    dim = lo.size
    width = hi - lo
    chi = constriction(phi1, phi2, kappa)
    rng = np.random.default_rng(seed)

    def evaluate(X: np.ndarray) -> np.ndarray:
        f = np.asarray(fun(X), dtype=float).reshape(-1)
        if f.shape[0] != X.shape[0]:
            raise ValueError("fun must return one value per particle")
        return np.where(np.isfinite(f), f, np.inf)

    x = lo + rng.random((swarm_size, dim)) * width
    if initial is not None:
        init = np.clip(np.atleast_2d(np.asarray(initial, dtype=float)), lo, hi)
        x[: init.shape[0]] = init[:swarm_size]
    v = (rng.random((swarm_size, dim)) - 0.5) * width
    f = evaluate(x)
    p_x, p_f = x.copy(), f.copy()
    g = int(np.argmin(p_f))
    g_x, g_f = p_x[g].copy(), float(p_f[g])
    history = [g_f]
    last_improvement_f = g_f
    stall = 0
    it = 0
    stop = "max_iterations"
    while it < max_iterations:
        it += 1
        c_l = rng.uniform(0.0, chi * phi1, size=(swarm_size, dim))
        c_g = rng.uniform(0.0, chi * phi2, size=(swarm_size, dim))
        v = chi * v + c_l * (p_x - x) + c_g * (g_x - x)
        v = np.clip(v, -width, width)
        x = x + v
        out = (x < lo) | (x > hi)
        x = np.clip(x, lo, hi)
        v[out] = 0.0
        f = evaluate(x)
        better = f < p_f
        p_x[better] = x[better]
        p_f[better] = f[better]
        g = int(np.argmin(p_f))
        if p_f[g] < g_f:
            g_x, g_f = p_x[g].copy(), float(p_f[g])
        history.append(g_f)
        if on_iteration is not None:
            on_iteration(it, g_f)
        if last_improvement_f - g_f > tol * (1.0 + abs(g_f)):
            last_improvement_f = g_f
            stall = 0
        else:
            stall += 1
            if stall >= stall_iterations:
                stop = "stall"
                break
    return PsoResult(x=g_x, fun=g_f, iterations=it, evaluations=swarm_size * (it + 1),
                     stop_reason=stop, history=np.asarray(history), chi=chi)
