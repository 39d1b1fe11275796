"""The MPC quadratic program of Eq. 23 in condensed OSQP form, built once and updated per step.

The dynamics are eliminated (condensed): with inputs held after the control horizon the
predicted states are an affine function of ``x_hat`` and the ``Hu`` free inputs,
``X = Phi x_hat + Gam U``, so the decision vector is only (``N = Hp``, ``M = Hu``, ``nu = 2``,
``ny = 5``)::

    z = [u_0, ..., u_{M-1},  s_1, ..., s_N]
         M nu                N ny   (slacks, soft output bounds only)

with ``u_k = u_{M-1}`` for ``k >= M``. Outputs ``Y = [y_1..y_N] = Py x_hat + G U``
(``Py = C Phi``, ``G = C Gam``, precomputed once per model).

Cost (Eq. 23; ``y_0 = C x_0`` is fixed by the measurement, so its term is a constant and
left out)::

    J = sum_{k=1}^{N} |y_k - r_k|_Q^2 + sum_{j=0}^{M-1} |u_j - u_r|_R^2 + |du_j|_S^2
        + sum_{k=1}^{N} (w1' s_k + w2 |s_k|^2),      du_j = u_j - u_{j-1},  u_{-1} = u_prev

i.e. ``P = 2 (G' Qb G + R_M + Dm' S_M Dm)`` (dense ``M nu`` block) ``+ 2 w2 I`` (slacks) and
``q_U = 2 G' Qb (Py x_hat - r) - 2 R u_r - 2 S u_prev e_0``.

Constraints ``l <= A z <= u``, row blocks::

    inp   u_min <= u_j <= u_max                         j = 0..M-1  (hard)  (M nu)
    rate  du_min <= u_j - u_{j-1} <= du_max             j = 0..M-1  (hard)  (M nu)
    ylo   G_k U + s_k >= y_min (+ r_k) - Py_k x_hat     k = 1..N    (soft)  (N ny)
    yhi   G_k U - s_k <= y_max (+ r_k) - Py_k x_hat     k = 1..N    (soft)  (N ny)
    slack s_k >= 0                                                          (N ny)

(``+ r_k`` only when the bounds apply to the tracking error, ``output_bounds_on="error"``.)
With hard output bounds there are no slacks and one block ``y_min <= y_k <= y_max``.

This is the same optimisation problem as the sparse form with states as variables and the
dynamics as equality rows (OSQP's MPC example, used before; ``docs/mpc.md``): the same
minimiser ``(U, s)``, the same multipliers of the bound rows. Condensing removes the
``(N+1) nx`` state variables and equality rows: ADMM then needs about half the iterations
(no equality multipliers to converge along the integrator chains ``phi -> psi -> y``,
``v -> x``), each iteration is cheaper (``n = M nu + N ny``), and ``x_hat`` enters only the
vectors, not a 1e-4-scaled row (no state scaling needed; ``state_scale`` is accepted for
compatibility and has no effect on the solution).

The L1 weight ``w1`` makes the penalty exact: when the hard-bounded problem is feasible and
``w1 > |lambda|_inf`` (its optimal output-bound multipliers), the soft problem has the same
solution with ``s = 0``; when it is infeasible the soft problem still has a solution, with
``s > 0`` measuring the violation.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np
import osqp
import scipy.sparse as sp

from .config import MpcConfig

__all__ = ["MpcQp", "QpSolution", "QpLayout", "prediction_matrices"]

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_SOLVED_INACCURATE = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_INF = np.inf
_OSQP_INF = 1e30  # OSQP_INFTY


@dataclass(frozen=True)
class QpLayout:
    """Sizes and offsets of the (condensed) decision vector and the constraint row blocks.

    ``K`` is the number of predicted outputs ``y_1..y_K`` with bound rows (``N`` unless
    ``bound_steps`` limits them with ``bound_tail="drop"``).
    """

    N: int
    M: int
    nx: int
    nu: int
    ny: int
    soft: bool
    K: int = -1

    def __post_init__(self):
        if self.K < 0:
            object.__setattr__(self, "K", self.N)

    @property
    def nU(self) -> int:  # noqa: N802 - matches the docs
        return self.M * self.nu

    @property
    def nY(self) -> int:  # noqa: N802
        return self.N * self.ny

    @property
    def nB(self) -> int:  # noqa: N802
        """Bounded output rows (``K ny``)."""
        return self.K * self.ny

    @property
    def nS(self) -> int:  # noqa: N802
        return self.nB if self.soft else 0

    @property
    def n(self) -> int:
        return self.nU + self.nS

    # row offsets
    @property
    def r_inp(self) -> int:
        return 0

    @property
    def r_rate(self) -> int:
        return self.nU

    @property
    def r_ylo(self) -> int:
        return 2 * self.nU

    @property
    def r_yhi(self) -> int:
        """Upper output rows (equal to ``r_ylo`` for hard bounds: one two-sided block)."""
        return self.r_ylo + (self.nB if self.soft else 0)

    @property
    def m(self) -> int:
        return self.r_yhi + self.nB + self.nS


def prediction_matrices(A, B, N: int, M: int):
    """``Phi`` ((N+1) nx, nx) and ``Gam`` ((N+1) nx, M nu) with ``X = Phi x_0 + Gam U``.

    ``x_{k+1} = A x_k + B u_{min(k, M-1)}`` (inputs held after the control horizon), rows
    ``k = 0..N`` stacked.
    """
    A = np.asarray(A, float)
    B = np.asarray(B, float)
    nx, nu = B.shape
    Phi = np.zeros((N + 1, nx, nx))
    Gam = np.zeros((N + 1, nx, M * nu))
    Phi[0] = np.eye(nx)
    for k in range(N):
        Phi[k + 1] = A @ Phi[k]
        Gam[k + 1] = A @ Gam[k]
        j = min(k, M - 1)
        Gam[k + 1][:, j * nu:(j + 1) * nu] += B
    return Phi.reshape(-1, nx), Gam.reshape(-1, M * nu)


class QpSolution:
    """One QP solve.

    Attributes
    ----------
    ok : bool
        Solver status accepted (solved, or solved inaccurate if allowed) and the solution
        finite.
    status : str
        OSQP's status text.
    status_val : int
        OSQP's status code (``osqp.SolverStatus``).
    iterations : int
    solve_time_s : float
        Wall time of the OSQP solve call (perf_counter; the C solver only).
    cost : float
        Value of Eq. 23's objective (with the slack penalty), constants included.
    U : ndarray, shape (Hu, 2)
        Optimal inputs ``u_0..u_{Hu-1}`` (projected onto the hard input and move bounds).
    X : ndarray, shape (Hp+1, 9)
        Predicted states (computed on first access).
    slack : ndarray, shape (Hp, 5)
        Output-bound slacks (zeros for hard bounds and for unbounded steps).
    slack_max : float
        Largest slack (0 without slacks).
    dual_max : float
        Largest ``|multiplier|`` of the output-bound rows. With soft bounds it stays below
        ``slack_l1`` while no bound is violated (the penalty is then exact) and equals it on
        a violated bound.
    """

    __slots__ = ("ok", "status", "status_val", "iterations", "solve_time_s", "cost", "U",
                 "_qp", "_w", "_z", "_y", "_X")

    def __init__(self, ok, status, status_val, iterations, solve_time_s, cost, U, qp, w, z,
                 y):
        self.ok, self.status, self.status_val = ok, status, status_val
        self.iterations, self.solve_time_s, self.cost, self.U = (iterations, solve_time_s,
                                                                 cost, U)
        self._qp, self._w, self._z, self._y, self._X = qp, w, z, y, None

    @property
    def X(self) -> np.ndarray:  # noqa: N802
        if self._X is None:
            L = self._qp.layout
            x0 = self._w[:L.nx]
            self._X = (self._qp.Phi @ x0 + self._qp.Gam @ self.U.ravel()).reshape(
                L.N + 1, L.nx)
        return self._X

    @property
    def slack(self) -> np.ndarray:
        L = self._qp.layout
        out = np.zeros((L.N, L.ny))
        if L.soft:
            out[:L.K] = self._z[L.nU:].reshape(L.K, L.ny)
        return out

    @property
    def slack_max(self) -> float:
        L = self._qp.layout
        return float(self._z[L.nU:].max()) if L.soft and L.nS else 0.0

    @property
    def dual_max(self) -> float:
        L = self._qp.layout
        y = self._y
        if not self.ok or y is None or len(y) != L.m or L.nB == 0:
            return float("nan")
        return float(np.abs(y[L.r_ylo:L.r_yhi + L.nB]).max())

    def predicted_xy(self, x: float = 0.0, y: float = 0.0, psi: float = 0.0) -> np.ndarray:
        """Predicted positions, shape (Hp+1, 2), in the map frame of a bike at pose
        ``(x, y, psi)`` (default: the bike frame), without computing the full ``X``."""
        c, s = math.cos(psi), math.sin(psi)
        return (self._qp._Wxy @ self._w).reshape(-1, 3) @ np.array(((c, s), (-s, c), (x, y)))


class MpcQp:
    """Condensed OSQP problem of Eq. 23 for one discrete model ``(A, B, C)``.

    Parameters
    ----------
    A, B, C : ndarray
        Discrete prediction model (Eq. 21 after ZOH), shapes (nx, nx), (nx, nu), (ny, nx).
    config : MpcConfig
        Horizons, weights, bounds and OSQP settings. ``config.nominal_speed`` sets the
        speed bounds and ``u_r``; it must be the speed the model was built for.
    state_scale : array_like, shape (nx,), optional
        Kept for compatibility with the sparse form (diagonal state scaling there); checked
        (positive, finite) but without effect: the condensed QP has no state variables.
    """

    def __init__(self, A, B, C, config: MpcConfig, state_scale=None):
        A = np.asarray(A, float)
        B = np.asarray(B, float)
        C = np.asarray(C, float)
        T = np.ones(A.shape[0]) if state_scale is None else np.asarray(state_scale, float)
        if T.shape != (A.shape[0],) or not (np.isfinite(T).all() and (T > 0).all()):
            raise ValueError("state_scale must be positive and finite, one per state")
        self.state_scale = T
        nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
        if A.shape != (nx, nx) or B.shape[0] != nx or C.shape[1] != nx:
            raise ValueError(f"inconsistent model shapes A{A.shape} B{B.shape} C{C.shape}")
        if len(config.Q) != ny or len(config.R) != nu:
            raise ValueError(f"weights do not fit the model (ny={ny}, nu={nu})")
        self.model = (A, B, C)
        self.A, self.B, self.C = A, B, C
        self.config = config
        N, M = config.Hp, config.Hu
        K = config.bound_steps or N          # steps with output bounds (0: all)
        tail_l2 = config.bound_tail == "l2" and K < N
        self._tail_l2 = tail_l2
        self.layout = L = QpLayout(N, M, nx, nu, ny, config.soft_outputs,
                                   N if tail_l2 else K)
        nU, nY, nB, nS = L.nU, L.nY, L.nB, L.nS

        # ---------------- prediction: X = Phi x0 + Gam U, Y = Py x0 + G U ----------------
        self.Phi, self.Gam = prediction_matrices(A, B, N, M)
        Cb = np.kron(np.eye(N), C)
        self.Py = Cb @ self.Phi[nx:]          # (N ny, nx)
        self.G = Cb @ self.Gam[nx:]           # (N ny, M nu)
        # rows of the predicted bike-frame position x, y (states 1, 2) for predicted_xy
        # as one affine map of w = [x0, U, 1]: rows [x_k, y_k, 1], k = 0..N
        xy_rows = (np.arange(N + 1)[:, None] * nx + np.array([1, 2])).ravel()
        nU_ = M * nu
        W = np.zeros((N + 1, 3, nx + nU_ + 1))
        W[:, :2, :nx] = self.Phi[xy_rows].reshape(N + 1, 2, nx)
        W[:, :2, nx:nx + nU_] = self.Gam[xy_rows].reshape(N + 1, 2, nU_)
        W[:, 2, -1] = 1.0
        self._Wxy = W.reshape(3 * (N + 1), nx + nU_ + 1)
        Qb = np.tile(np.asarray(config.Q, float), N)
        self._Qb = Qb
        self._Qdiag = np.asarray(config.Q, float)
        R = np.diag(config.R)
        S = np.diag(config.S)
        self._S = S
        self._Sd = tuple(float(v) for v in config.S)
        self._u_ref = config.u_ref
        self._const_R = M * float(self._u_ref @ R @ self._u_ref)

        # ---------------- P (built once) ----------------
        Dm = np.kron(np.eye(M) - np.eye(M, k=-1), np.eye(nu))  # du = Dm U - [u_prev; 0]
        PU = 2.0 * (self.G.T @ (Qb[:, None] * self.G) + np.kron(np.eye(M), R)
                    + Dm.T @ np.kron(np.eye(M), S) @ Dm)
        PU = 0.5 * (PU + PU.T)
        blocks = [sp.csc_matrix(PU)]
        if L.soft:
            blocks.append(sp.diags(np.full(nS, 2.0 * config.slack_l2)))
        self.P = sp.triu(sp.block_diag(blocks, format="csc"), format="csc")

        # ---------------- A (built once) ----------------
        Z = lambda r, c: sp.csc_matrix((r, c))  # noqa: E731
        Gs = sp.csc_matrix(self.G[:nB])
        rows = [sp.hstack([sp.eye(nU), Z(nU, nS)]), sp.hstack([sp.csc_matrix(Dm), Z(nU, nS)])]
        if L.soft:
            rows.append(sp.hstack([Gs, sp.eye(nS)]))
            rows.append(sp.hstack([Gs, -sp.eye(nS)]))
            rows.append(sp.hstack([Z(nS, nU), sp.eye(nS)]))
        else:
            rows.append(Gs)
        self.Acon = sp.vstack(rows, format="csc")
        assert self.Acon.shape == (L.m, L.n)

        # ---------------- constant parts of q, l, u and update operators ----------------
        # q_U = 2 G' Qb (Py x0 - r) - 2 R u_r - 2 S u_prev (first move only)
        self._qGt = 2.0 * (self.G.T * Qb)                        # (nU, nY)
        self._qx = self._qGt @ self.Py                           # (nU, nx): x0 -> q_U
        self._qS = -2.0 * S                                      # u_prev -> q_U[:nu]
        q = np.zeros(L.n)
        q[:nU] = np.tile(-2.0 * (R @ self._u_ref), M)
        if L.soft:
            w1 = np.tile(np.asarray(config.slack_l1, float), L.K)
            if tail_l2:
                w1[config.bound_steps * ny:] = 0.0   # L2-only penalty beyond bound_steps
            q[nU:] = w1
        self._q0U = q[:nU].copy()
        # OSQP's infinity (the Python wrapper clamps to it; the extension is called directly)
        big = _OSQP_INF
        lo = np.zeros(L.m)
        hi = np.zeros(L.m)
        lo[:nU] = np.tile(config.u_min, M)
        hi[:nU] = np.tile(config.u_max, M)
        lo[nU:2 * nU] = np.tile(config.du_min, M)
        hi[nU:2 * nU] = np.tile(config.du_max, M)
        self._ymin = np.maximum(np.tile(np.asarray(config.y_min, float), L.K), -big)
        self._ymax = np.minimum(np.tile(np.asarray(config.y_max, float), L.K), big)
        if L.soft:
            hi[L.r_ylo:L.r_ylo + nB] = big
            lo[L.r_yhi:L.r_yhi + nB] = -big
            lo[L.r_yhi + nB:] = 0.0
            hi[L.r_yhi + nB:] = big
        self._du = tuple(float(v) for v in (*config.du_min, *config.du_max))
        self._ub = tuple(float(v) for v in (*config.u_min, *config.u_max))
        self._du_min = np.asarray(config.du_min, float)
        self._du_max = np.asarray(config.du_max, float)
        self._u_min = config.u_min
        self._u_max = config.u_max
        self._error_bounds = config.output_bounds_on == "error"
        self._accept_inaccurate = bool(config.accept_inaccurate)
        # views rewritten in place each step
        self.q = q
        self.l = lo
        self.u = hi
        self._qU = q[:nU]
        self._lo_y = lo[L.r_ylo:L.r_ylo + nB]
        self._hi_y = hi[L.r_yhi:L.r_yhi + nB]
        self._held_rows = np.arange(L.r_yhi + 1, L.r_yhi + nB, ny)  # upper x-error rows
        self._e1 = np.zeros(nY + 1)
        self._e1[nY] = 1.0
        self._e = self._e1[:nY]
        self._qGt1 = np.hstack([self._qGt, self._q0U[:, None]])
        self._w = np.zeros(nx + nU + 1)           # [x0, U, 1]
        self._w[-1] = 1.0
        self._x0 = self._w[:nx]
        self._u_prev = self._u_ref.copy()
        self._up = (float(self._u_ref[0]), float(self._u_ref[1]))
        self._const = 0.0

        self.solver = osqp.OSQP()
        self.solver.setup(self.P, self.q, self.Acon, np.maximum(self.l, -big),
                          np.minimum(self.u, big), **config.osqp_settings())
        # the compiled solver behind the Python wrapper: its solve() builds a namespace of
        # the info fields and its update() clamps copies of l, u every call (~25 us a step)
        self._ext = getattr(self.solver, "_solver", None)

    # -----------------------------------------------------------------------------------
    def set_lean_limit(self, limit: float) -> None:
        """Tighten the lean-setpoint bound to ``|phi*| <= limit`` (never beyond the
        configured ``u_min``/``u_max``) for the following solves: the supervisor's command
        gate (docs/safety.md). The plan then obeys the limit balance applies downstream, so
        the PID states it reads back agree with the command it predicted from (a clamp
        after the MPC made it push against it: a +-30 deg limit cycle at the start)."""
        if not limit >= 0.0:   # NaN or negative: refuse, keep the current bound
            raise ValueError(f"lean limit must be >= 0, got {limit!r}")
        cfg = self.config
        lo = max(float(cfg.u_min[1]), -float(limit))
        hi = min(float(cfg.u_max[1]), float(limit))
        if lo > hi:   # the configured box excludes 0 and the limit: keep the nearest edge
            lo = hi = min(max(0.0, float(cfg.u_min[1])), float(cfg.u_max[1]))
        if (lo, hi) == (self._ub[1], self._ub[3]):
            return
        nU = self.layout.nU
        self.l[1:nU:2] = lo
        self.u[1:nU:2] = hi
        self._ub = (self._ub[0], lo, self._ub[2], hi)
        self._u_min = np.array([float(cfg.u_min[0]), lo])
        self._u_max = np.array([float(cfg.u_max[0]), hi])

    def clip_u_prev(self, u_prev) -> np.ndarray:
        """``u_prev`` clipped to the input bounds, so the rate rows stay feasible."""
        return np.minimum(np.maximum(u_prev, self._u_min), self._u_max)

    def update(self, x0_in, r, u_prev, held=None) -> None:
        """Write the step's data into ``q``, ``l``, ``u`` and pass them to OSQP.

        Parameters
        ----------
        x0_in : ndarray, shape (nx,)
            Current model state ``x_hat``.
        r : ndarray, shape (Hp, ny)
            Output references ``r_1..r_Hp``.
        u_prev : array_like, shape (nu,)
            Input applied in the previous sample (``u_{-1}``); clipped to the input bounds.
        held : ndarray of bool, shape (Hp,), optional
            Rows whose reference is the held final point of an open track. With
            ``output_bounds_on="error"`` their forward-error upper bound (``y_max[1]``: do not
            get ahead of the reference) is lifted: the schedule has ended, and a bike that
            cannot stop (``v >= v_min``) would otherwise violate it for certain.
        """
        L = self.layout
        ub = self._ub
        du = self._du
        up0 = min(max(float(u_prev[0]), ub[0]), ub[2])
        up1 = min(max(float(u_prev[1]), ub[1]), ub[3])
        self._up = (up0, up1)
        self._u_prev = np.array(self._up)
        x0 = self._x0
        x0[:] = x0_in
        e = self._e
        np.matmul(self.Py, x0, out=e)             # free response Py x0
        if not self._error_bounds:
            free_b = e[:L.nB].copy()
        e -= r.reshape(-1)                        # Py x0 - r
        q, lo, hi = self.q, self.l, self.u
        np.matmul(self._qGt1, self._e1, out=self._qU)  # 2 G' Qb e + q0_U (e1 = [e; 1])
        Sd = self._Sd
        q[0] -= 2.0 * Sd[0] * up0
        q[1] -= 2.0 * Sd[1] * up1
        nU = L.nU
        lo[nU] = du[0] + up0
        lo[nU + 1] = du[1] + up1
        hi[nU] = du[2] + up0
        hi[nU + 1] = du[3] + up1
        if L.nB:
            off = e[:L.nB] if self._error_bounds else free_b  # bounds on y - r (or y)
            np.subtract(self._ymin, off, out=self._lo_y)
            np.subtract(self._ymax, off, out=self._hi_y)
            if held is not None and self._error_bounds:
                hi[self._held_rows[held[:L.K]]] = _OSQP_INF
        # objective constant: |Py x0 - r|_Q^2 + |u_prev|_S^2 + M |u_r|_R^2
        self._const = (float(e @ (self._Qb * e)) + Sd[0] * up0 * up0 + Sd[1] * up1 * up1
                       + self._const_R)
        if self._ext is not None:
            self._ext.update_data_vec(q=q, l=lo, u=hi)
        else:  # pragma: no cover - another osqp wrapper layout
            self.solver.update(q=q, l=lo, u=hi)

    def solve(self) -> QpSolution:
        """Solve (warm-started) and check the status.

        Returns
        -------
        QpSolution
            ``ok`` is False for any status other than solved (or solved inaccurate when
            ``accept_inaccurate``), or a non-finite solution.
        """
        ext = self._ext
        if ext is not None:
            t0 = time.perf_counter()
            ext.solve()
            dt = time.perf_counter() - t0
            info = ext.info
            sol = ext.solution
            z, y = sol.x, sol.y
        else:  # pragma: no cover
            t0 = time.perf_counter()
            res = self.solver.solve(raise_error=False)
            dt = time.perf_counter() - t0
            info, z, y = res.info, res.x, res.y
        sv = int(info.status_val)
        ok = sv == _SOLVED or (sv == _SOLVED_INACCURATE and self._accept_inaccurate)
        L = self.layout
        if z is None or len(z) != L.n:
            z = np.full(L.n, np.nan)
        # ADMM meets the hard input and move rows to within its tolerance: project the plan
        # onto them (sequentially, u_j onto the input box and the move box around u_{j-1};
        # both contain u_{j-1}), a change within the primal residual. Plain floats: 2 Hu
        # numbers, cheaper than numpy calls.
        zl = z[:L.nU].tolist()
        if ok:
            ub, du = self._ub, self._du
            p0, p1 = self._up
            for j in range(0, L.nU, 2):
                a = zl[j]
                lo0 = p0 + du[0]
                hi0 = p0 + du[2]
                p0 = min(max(a, ub[0] if ub[0] > lo0 else lo0), ub[2] if ub[2] < hi0 else hi0)
                a = zl[j + 1]
                lo1 = p1 + du[1]
                hi1 = p1 + du[3]
                p1 = min(max(a, ub[1] if ub[1] > lo1 else lo1), ub[3] if ub[3] < hi1 else hi1)
                zl[j], zl[j + 1] = p0, p1
            if not all(map(math.isfinite, zl)):
                ok = False
        w = self._w.copy()                      # [x0, U, 1] of this solution
        nx = L.nx
        w[nx:nx + L.nU] = zl
        U = w[nx:nx + L.nU].reshape(L.M, L.nu)
        cost = float(info.obj_val) + self._const if ok else float("nan")
        if ok and not math.isfinite(cost):
            ok = False
            cost = float("nan")
        return QpSolution(ok, str(info.status), sv, int(info.iter), dt, cost, U, self,
                          w, z, y)

    def objective(self, X, U, slack, r, u_prev) -> float:
        """Eq. 23's objective evaluated directly (for tests): see the module docstring."""
        cfg = self.config
        u_prev = self.clip_u_prev(u_prev)
        e = X[1:] @ self.model[2].T - r
        J = float(np.sum(e * e * self._Qdiag))
        du = np.diff(np.vstack([u_prev, U]), axis=0)
        J += float(np.sum(du * du * np.asarray(cfg.S)))
        eu = U - self._u_ref
        J += float(np.sum(eu * eu * np.asarray(cfg.R)))
        if self.layout.soft:
            J += float(np.sum(slack * np.asarray(cfg.slack_l1)) + cfg.slack_l2 * np.sum(slack ** 2))
        return J

    def set_max_iter(self, max_iter: int) -> None:
        """Change OSQP's iteration limit (used to exercise the failure path)."""
        self.solver.update_settings(max_iter=int(max_iter))
