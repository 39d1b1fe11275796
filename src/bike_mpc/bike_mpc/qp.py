"""The MPC quadratic program of Eq. 23 in sparse OSQP form, built once and updated per step.

Structure as in OSQP's MPC example: states and inputs are decision variables, the dynamics
are equality constraints, ``P`` and ``A`` are sparse and built once per model (per nominal
speed). A step only rewrites the vectors ``q``, ``l``, ``u`` (``OSQP.update``) and solves
warm-started from the previous solution.

Decision vector (``N = Hp``, ``M = Hu``, ``nx = 9``, ``nu = 2``, ``ny = 5``)::

    z = [x_0, x_1, ..., x_N,  u_0, ..., u_{M-1},  s_1, ..., s_N]
         (N+1) nx             M nu                N ny   (slacks, soft output bounds only)

with ``u_k = u_{M-1}`` for ``k >= M`` (inputs held after the control horizon).

Cost (Eq. 23; ``y_0 = C x_0`` is fixed by the measurement, so its term is a constant and
left out)::

    J = sum_{k=1}^{N} |C x_k - r_k|_Q^2 + sum_{j=0}^{M-1} |u_j - u_r|_R^2 + |du_j|_S^2
        + sum_{k=1}^{N} (w1' s_k + w2 |s_k|^2),      du_j = u_j - u_{j-1},  u_{-1} = u_prev

Constraints ``l <= A z <= u``, row blocks::

    x0    -x_0                                 = -x_hat                      (nx)
    dyn   A x_k - x_{k+1} + B u_{min(k, M-1)}  = 0,     k = 0..N-1          (N nx)
    inp   u_min <= u_j <= u_max                         j = 0..M-1  (hard)  (M nu)
    rate  du_min <= u_j - u_{j-1} <= du_max             j = 0..M-1  (hard)  (M nu)
    ylo   C x_k + s_k >= y_min (+ r_k)                  k = 1..N    (soft)  (N ny)
    yhi   C x_k - s_k <= y_max (+ r_k)                  k = 1..N    (soft)  (N ny)
    slack s_k >= 0                                                          (N ny)

(``+ r_k`` only when the bounds apply to the tracking error, ``output_bounds_on="error"``.)
With hard output bounds there are no slacks and one block ``y_min <= C x_k <= y_max``.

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

__all__ = ["MpcQp", "QpSolution", "QpLayout"]

_SOLVED = int(osqp.SolverStatus.OSQP_SOLVED)
_SOLVED_INACCURATE = int(osqp.SolverStatus.OSQP_SOLVED_INACCURATE)
_INF = np.inf


@dataclass(frozen=True)
class QpLayout:
    """Sizes and offsets of the decision vector and the constraint row blocks."""

    N: int
    M: int
    nx: int
    nu: int
    ny: int
    soft: bool

    @property
    def nX(self) -> int:  # noqa: N802 - matches the docs
        return (self.N + 1) * self.nx

    @property
    def nU(self) -> int:  # noqa: N802
        return self.M * self.nu

    @property
    def nS(self) -> int:  # noqa: N802
        return self.N * self.ny if self.soft else 0

    @property
    def n(self) -> int:
        return self.nX + self.nU + self.nS

    # row offsets
    @property
    def r_inp(self) -> int:
        return self.nX

    @property
    def r_rate(self) -> int:
        return self.nX + self.nU

    @property
    def r_ylo(self) -> int:
        return self.nX + 2 * self.nU

    @property
    def r_yhi(self) -> int:
        """Upper output rows (equal to ``r_ylo`` for hard bounds: one two-sided block)."""
        return self.r_ylo + (self.N * self.ny if self.soft else 0)

    @property
    def m(self) -> int:
        return self.r_yhi + self.N * self.ny + self.nS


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
    """Sparse OSQP problem of Eq. 23 for one discrete model ``(A, B, C)``.

    Parameters
    ----------
    A, B, C : ndarray
        Discrete prediction model (Eq. 21 after ZOH), shapes (nx, nx), (nx, nu), (ny, nx).
    config : MpcConfig
        Horizons, weights, bounds and OSQP settings. ``config.nominal_speed`` sets the
        speed bounds and ``u_r``; it must be the speed the model was built for.
    state_scale : array_like, shape (nx,), optional
        Diagonal ``T`` of the change of variables ``x = T xs``: the QP's state variables are
        ``xs`` (model ``T^-1 A T``, ``T^-1 B``, ``C T``). It only changes the conditioning
        (OSQP's tolerances are absolute per row): the PID states of Eq. 17 are ~``e / N``
        and get ``T = 1/N`` (see :class:`bike_mpc.tracker.MpcTracker`). ``update`` takes and
        :class:`QpSolution` returns unscaled states.
    """

    def __init__(self, A, B, C, config: MpcConfig, state_scale=None):
        A = np.asarray(A, float)
        B = np.asarray(B, float)
        C = np.asarray(C, float)
        T = np.ones(A.shape[0]) if state_scale is None else np.asarray(state_scale, float)
        if T.shape != (A.shape[0],) or not (np.isfinite(T).all() and (T > 0).all()):
            raise ValueError("state_scale must be positive and finite, one per state")
        self.state_scale = T
        self._Tinv = 1.0 / T
        self.model = (A, B, C)
        A = (A * T[None, :]) * self._Tinv[:, None]
        B = B * self._Tinv[:, None]
        C = C * T[None, :]
        nx, nu, ny = A.shape[0], B.shape[1], C.shape[0]
        if A.shape != (nx, nx) or B.shape[0] != nx or C.shape[1] != nx:
            raise ValueError(f"inconsistent model shapes A{A.shape} B{B.shape} C{C.shape}")
        if len(config.Q) != ny or len(config.R) != nu:
            raise ValueError(f"weights do not fit the model (ny={ny}, nu={nu})")
        self.config = config
        self.A, self.B, self.C = A, B, C
        self.layout = L = QpLayout(config.Hp, config.Hu, nx, nu, ny, config.soft_outputs)
        N, M = L.N, L.M
        Q = np.diag(config.Q)
        R = np.diag(config.R)
        S = np.diag(config.S)
        self._Qdiag = np.asarray(config.Q)
        self._S = S
        self._u_ref = config.u_ref
        self._Ru_ref = R @ self._u_ref
        self._const_R = M * float(self._u_ref @ R @ self._u_ref)
        # -2 Q C (ny, nx): q_x_k = -2 C^T Q r_k, written as r (N, ny) @ (-2 Q C)
        self._m2QC = -2.0 * Q @ C

        # ---------------- P (built once) ----------------
        wx = np.ones(N + 1)
        wx[0] = 0.0
        Px = sp.kron(sp.diags(wx), sp.csc_matrix(2.0 * C.T @ Q @ C))
        Dm = sp.kron(sp.eye(M) - sp.eye(M, k=-1), sp.eye(nu))  # du = Dm u - [u_prev; 0]
        Pu = 2.0 * (sp.kron(sp.eye(M), sp.csc_matrix(R)) + Dm.T @ sp.kron(sp.eye(M), S) @ Dm)
        blocks = [Px, Pu]
        w1 = np.asarray(config.slack_l1, float)
        self._cs = np.ones(L.nS)  # slack variable scale s = cs * ss (kept at 1)
        if L.soft:
            blocks.append(sp.diags(2.0 * config.slack_l2 * self._cs ** 2))
        P = sp.block_diag(blocks, format="csc")
        self.P = sp.triu(P, format="csc")

        # ---------------- A (built once) ----------------
        Ax = sp.kron(sp.eye(N + 1), -sp.eye(nx)) + sp.kron(sp.eye(N + 1, k=-1), sp.csc_matrix(A))
        E = np.zeros((N + 1, M))  # row k+1 of the dynamics uses u_{min(k, M-1)}
        E[np.arange(1, N + 1), np.minimum(np.arange(N), M - 1)] = 1.0
        Bu = sp.kron(sp.csc_matrix(E), sp.csc_matrix(B))
        Z = lambda r, c: sp.csc_matrix((r, c))  # noqa: E731
        nS = L.nS
        rows = [sp.hstack([Ax, Bu, Z(L.nX, nS)])]
        rows.append(sp.hstack([Z(L.nU, L.nX), sp.eye(L.nU), Z(L.nU, nS)]))
        rows.append(sp.hstack([Z(L.nU, L.nX), Dm, Z(L.nU, nS)]))
        Cx = sp.hstack([Z(N * ny, nx), sp.kron(sp.eye(N), sp.csc_matrix(C))])  # C x_k, k>=1
        if L.soft:
            Cs = sp.diags(self._cs)
            rows.append(sp.hstack([Cx, Z(N * ny, L.nU), Cs]))
            rows.append(sp.hstack([Cx, Z(N * ny, L.nU), -Cs]))
            rows.append(sp.hstack([Z(nS, L.nX + L.nU), sp.eye(nS)]))
        else:
            rows.append(sp.hstack([Cx, Z(N * ny, L.nU)]))
        self.Acon = sp.vstack(rows, format="csc")
        assert self.Acon.shape == (L.m, L.n)

        # ---------------- constant parts of q, l, u ----------------
        q = np.zeros(L.n)
        q[L.nX:L.nX + L.nU] = np.tile(-2.0 * self._Ru_ref, M)
        if L.soft:
            q[L.nX + L.nU:] = np.tile(w1, N) * self._cs
        self._q0 = q
        lo = np.zeros(L.m)
        hi = np.zeros(L.m)
        i0, i1 = L.r_inp, L.r_inp + L.nU
        lo[i0:i1] = np.tile(config.u_min, M)
        hi[i0:i1] = np.tile(config.u_max, M)
        i0, i1 = L.r_rate, L.r_rate + L.nU
        lo[i0:i1] = np.tile(config.du_min, M)
        hi[i0:i1] = np.tile(config.du_max, M)
        ymin = np.tile(config.y_min, N)
        ymax = np.tile(config.y_max, N)
        if L.soft:
            lo[L.r_ylo:L.r_yhi] = ymin
            hi[L.r_ylo:L.r_yhi] = _INF
            lo[L.r_yhi:L.r_yhi + N * ny] = -_INF
            hi[L.r_yhi:L.r_yhi + N * ny] = ymax
            lo[L.r_yhi + N * ny:] = 0.0
            hi[L.r_yhi + N * ny:] = _INF
        else:
            lo[L.r_ylo:L.r_ylo + N * ny] = ymin
            hi[L.r_ylo:L.r_ylo + N * ny] = ymax
        self._ymin = np.asarray(config.y_min)
        self._ymax = np.asarray(config.y_max)
        self._du_min = np.asarray(config.du_min)
        self._du_max = np.asarray(config.du_max)
        self._u_min = config.u_min
        self._u_max = config.u_max
        self._error_bounds = config.output_bounds_on == "error"
        self._l0 = lo
        self._u0 = hi
        # working copies, rewritten in place each step
        self.q = q.copy()
        self.l = lo.copy()
        self.u = hi.copy()
        self._const = 0.0

        self.solver = osqp.OSQP()
        self.solver.setup(self.P, self.q, self.Acon, np.maximum(self.l, -1e30),
                          np.minimum(self.u, 1e30), **config.osqp_settings())

    # -----------------------------------------------------------------------------------
    def clip_u_prev(self, u_prev) -> np.ndarray:
        """``u_prev`` clipped to the input bounds, so the rate rows stay feasible."""
        return np.minimum(np.maximum(u_prev, self._u_min), self._u_max)

    def update(self, x0, r, u_prev, held=None) -> None:
        """Write the step's data into ``q``, ``l``, ``u`` and pass them to OSQP.

        Parameters
        ----------
        x0 : ndarray, shape (nx,)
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
        nx, nu = L.nx, L.nu
        u_prev = self.clip_u_prev(u_prev)
        q, lo, hi = self.q, self.l, self.u
        q[nx:L.nX] = (r @ self._m2QC).ravel()
        q[L.nX:L.nX + nu] = self._q0[L.nX:L.nX + nu] - 2.0 * (self._S @ u_prev)
        xs0 = x0 * self._Tinv
        lo[:nx] = -xs0
        hi[:nx] = -xs0
        i = L.r_rate
        lo[i:i + nu] = self._du_min + u_prev
        hi[i:i + nu] = self._du_max + u_prev
        if self._error_bounds:
            rf = r.ravel()
            n = L.N * L.ny
            lo[L.r_ylo:L.r_ylo + n] = self._l0[L.r_ylo:L.r_ylo + n] + rf
            hi[L.r_yhi:L.r_yhi + n] = self._u0[L.r_yhi:L.r_yhi + n] + rf
            if held is not None:
                hi[L.r_yhi + 1:L.r_yhi + n:L.ny][held] = _INF
        # objective constant: sum |r_k|_Q^2 + |u_prev|_S^2 + M |u_r|_R^2
        self._const = float(np.dot(np.einsum("ij,ij->j", r, r), self._Qdiag)
                            + u_prev @ self._S @ u_prev) + self._const_R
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
        X = z[:L.nX].reshape(L.N + 1, L.nx) * self.state_scale
        U = z[L.nX:L.nX + L.nU].reshape(L.M, L.nu)
        slack = ((z[L.nX + L.nU:] * self._cs).reshape(L.N, L.ny) if L.soft
                 else np.zeros((L.N, L.ny)))
        if ok and not (np.isfinite(U).all() and np.isfinite(X).all()):
            ok = False
        cost = float(info.obj_val) + self._const if ok else float("nan")
        y = res.y
        dual_max = (float(np.abs(y[L.r_ylo:L.r_yhi + L.N * L.ny]).max())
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
