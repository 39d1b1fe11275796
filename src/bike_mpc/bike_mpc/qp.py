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


@dataclass(frozen=True)
class QpLayout:
    """Sizes and offsets of the (condensed) decision vector and the constraint row blocks."""

    N: int
    M: int
    nx: int
    nu: int
    ny: int
    soft: bool

    @property
    def nU(self) -> int:  # noqa: N802 - matches the docs
        return self.M * self.nu

    @property
    def nY(self) -> int:  # noqa: N802
        return self.N * self.ny

    @property
    def nS(self) -> int:  # noqa: N802
        return self.nY if self.soft else 0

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
        return self.r_ylo + (self.nY if self.soft else 0)

    @property
    def m(self) -> int:
        return self.r_yhi + self.nY + self.nS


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


@dataclass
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
        Wall time of ``OSQP.solve`` (perf_counter).
    cost : float
        Value of Eq. 23's objective (with the slack penalty), constants included.
    X : ndarray, shape (Hp+1, 9)
        Predicted states.
    U : ndarray, shape (Hu, 2)
        Optimal inputs ``u_0..u_{Hu-1}``.
    slack : ndarray, shape (Hp, 5)
        Output-bound slacks (zeros for hard bounds).
    dual_max : float
        Largest ``|multiplier|`` of the output-bound rows. With soft bounds it stays below
        ``slack_l1`` while no bound is violated (the penalty is then exact) and equals it on
        a violated bound.
    """

    ok: bool
    status: str
    status_val: int
    iterations: int
    solve_time_s: float
    cost: float
    X: np.ndarray
    U: np.ndarray
    slack: np.ndarray
    dual_max: float = float("nan")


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
        self.layout = L = QpLayout(config.Hp, config.Hu, nx, nu, ny, config.soft_outputs)
        N, M, nU, nY, nS = L.N, L.M, L.nU, L.nY, L.nS

        # ---------------- prediction: X = Phi x0 + Gam U, Y = Py x0 + G U ----------------
        self.Phi, self.Gam = prediction_matrices(A, B, N, M)
        Cb = np.kron(np.eye(N), C)
        self.Py = Cb @ self.Phi[nx:]          # (N ny, nx)
        self.G = Cb @ self.Gam[nx:]           # (N ny, M nu)
        Qb = np.tile(np.asarray(config.Q, float), N)
        self._Qb = Qb
        self._Qdiag = np.asarray(config.Q, float)
        R = np.diag(config.R)
        S = np.diag(config.S)
        self._S = S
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
        Gs = sp.csc_matrix(self.G)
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
            q[nU:] = np.tile(np.asarray(config.slack_l1, float), N)
        self._q0U = q[:nU].copy()
        lo = np.zeros(L.m)
        hi = np.zeros(L.m)
        lo[:nU] = np.tile(config.u_min, M)
        hi[:nU] = np.tile(config.u_max, M)
        lo[nU:2 * nU] = np.tile(config.du_min, M)
        hi[nU:2 * nU] = np.tile(config.du_max, M)
        self._ymin = np.tile(np.asarray(config.y_min, float), N)
        self._ymax = np.tile(np.asarray(config.y_max, float), N)
        if L.soft:
            hi[L.r_ylo:L.r_ylo + nY] = _INF
            lo[L.r_yhi:L.r_yhi + nY] = -_INF
            lo[L.r_yhi + nY:] = 0.0
            hi[L.r_yhi + nY:] = _INF
        self._du_min = np.asarray(config.du_min, float)
        self._du_max = np.asarray(config.du_max, float)
        self._u_min = config.u_min
        self._u_max = config.u_max
        self._error_bounds = config.output_bounds_on == "error"
        # row slices rewritten each step
        self._s_lo = slice(L.r_ylo, L.r_ylo + nY)
        self._s_hi = slice(L.r_yhi, L.r_yhi + nY)
        self._s_rate0 = slice(nU, nU + nu)
        self._held_rows = np.arange(L.r_yhi + 1, L.r_yhi + nY, ny)  # upper x-error rows
        # working copies, rewritten in place each step
        self.q = q
        self.l = lo
        self.u = hi
        self._x0 = np.zeros(nx)
        self._u_prev = self._u_ref.copy()
        self._const = 0.0

        self.solver = osqp.OSQP()
        self.solver.setup(self.P, self.q, self.Acon, np.maximum(self.l, -1e30),
                          np.minimum(self.u, 1e30), **config.osqp_settings())

    # -----------------------------------------------------------------------------------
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
        u_prev : ndarray, shape (nu,)
            Input applied in the previous sample (``u_{-1}``); clipped to the input bounds.
        held : ndarray of bool, shape (Hp,), optional
            Rows whose reference is the held final point of an open track. With
            ``output_bounds_on="error"`` their forward-error upper bound (``y_max[1]``: do not
            get ahead of the reference) is lifted: the schedule has ended, and a bike that
            cannot stop (``v >= v_min``) would otherwise violate it for certain.
        """
        L = self.layout
        nU = L.nU
        u_prev = np.minimum(np.maximum(u_prev, self._u_min), self._u_max)
        self._u_prev = u_prev
        x0 = self._x0
        x0[:] = x0_in
        rf = r.reshape(-1)
        free = self.Py @ x0                       # free response Py x0
        e = free - rf                             # Py x0 - r
        q, lo, hi = self.q, self.l, self.u
        qU = self._qGt @ e
        qU += self._q0U
        qU[:L.nu] += self._qS @ u_prev
        q[:nU] = qU
        lo[self._s_rate0] = self._du_min + u_prev
        hi[self._s_rate0] = self._du_max + u_prev
        off = e if self._error_bounds else free   # bounds on y - r (or y) minus free part
        lo[self._s_lo] = self._ymin - off
        hi[self._s_hi] = self._ymax - off
        if held is not None and self._error_bounds:
            hi[self._held_rows[held]] = _INF
        # objective constant: |Py x0 - r|_Q^2 + |u_prev|_S^2 + M |u_r|_R^2
        self._const = float(e @ (self._Qb * e) + u_prev @ self._S @ u_prev) + self._const_R
        self.solver.update(q=q, l=lo, u=hi)

    def solve(self) -> QpSolution:
        """Solve (warm-started) and check the status.

        Returns
        -------
        QpSolution
            ``ok`` is False for any status other than solved (or solved inaccurate when
            ``accept_inaccurate``), or a non-finite solution.
        """
        t0 = time.perf_counter()
        res = self.solver.solve(raise_error=False)
        dt = time.perf_counter() - t0
        info = res.info
        sv = int(info.status_val)
        ok = sv == _SOLVED or (sv == _SOLVED_INACCURATE and self.config.accept_inaccurate)
        L = self.layout
        z = res.x
        if z is None or len(z) != L.n:
            z = np.full(L.n, np.nan)
        # ADMM meets the hard input and move rows to within its tolerance: project the plan
        # onto them (sequentially, u_j onto the input box and the move box around u_{j-1};
        # both contain u_{j-1}), a change within the primal residual
        U = z[:L.nU].reshape(L.M, L.nu).copy()
        if ok:
            np.clip(U, self._u_min, self._u_max, out=U)
            du = np.diff(U, axis=0, prepend=self._u_prev[None, :])
            if (du < self._du_min).any() or (du > self._du_max).any():
                prev = self._u_prev
                for j in range(L.M):
                    U[j] = np.minimum(np.maximum(U[j], np.maximum(self._u_min,
                                                                  prev + self._du_min)),
                                      np.minimum(self._u_max, prev + self._du_max))
                    prev = U[j]
        Uf = U.ravel()
        X = (self.Phi @ self._x0 + self.Gam @ Uf).reshape(L.N + 1, L.nx)
        slack = z[L.nU:].reshape(L.N, L.ny) if L.soft else np.zeros((L.N, L.ny))
        if ok and not (np.isfinite(U).all() and np.isfinite(X).all()):
            ok = False
        cost = float(info.obj_val) + self._const if ok else float("nan")
        y = res.y
        dual_max = (float(np.abs(y[L.r_ylo:L.r_yhi + L.nY]).max())
                    if ok and y is not None and len(y) == L.m else float("nan"))
        return QpSolution(ok=ok, status=str(info.status), status_val=sv,
                          iterations=int(info.iter), solve_time_s=dt, cost=cost,
                          X=X, U=U, slack=slack, dual_max=dual_max)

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
