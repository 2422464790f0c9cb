"""The inverse-dynamics QP of the paper, eq. (16), solved with ProxSuite.

Decision variable X = [q̈ (nv), u (nu), λ (nλ)]; λ stacks the 6-D contact wrenches (contact
frame) and the forces of closed-chain constraints.

    min_X  Σ_k w_k ||J_k q̈ + J̇_k q̇ - y*_k||² + Xᵀ Γ X                    (16)
    s.t.   M q̈ - B u - Jᵀ λ = -h                 floating-base dynamics     (13)
           J q̈ = -J̇ q̇                            contacts and loops      (2, 3, 14)
           l <= C X <= u                           wrench cones, CoP, ZMP, torque limits,
                                                    barrier rows on q̈        (4-10, 30)

The solver object is created once per problem shape and warm-started from the previous solution.
"""

from __future__ import annotations

from dataclasses import dataclass

import time

import numpy as np
import proxsuite

from .tasks import TaskTerm

INF = 1e20
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED


@dataclass
class QPSolution:
    ok: bool
    status: str
    x: np.ndarray
    qdd: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    iterations: int
    dynamics_residual: float
    assembly_s: float
    solve_s: float


class InverseDynamicsQP:
    """Assembles and solves eq. (16) for a fixed problem shape.

    Inequality rows, in order: `n_lambda_rows` rows on λ (given per tick), `nu` torque-limit rows
    on u, then `n_qdd_rows` one-sided rows G q̈ >= lb on the accelerations (barriers, eq. 30).
    """

    def __init__(self, nv: int, nu: int, n_lambda: int, n_lambda_rows: int, n_qdd_rows: int,
                 B: np.ndarray, torque_limit: np.ndarray, gamma: tuple[float, float, float],
                 eps_abs: float = 1e-7, max_iter: int = 200):
        self.nv, self.nu, self.nl = nv, nu, n_lambda
        self.n = nv + nu + n_lambda
        self.n_eq = nv + n_lambda
        self.n_lrows, self.n_qrows = n_lambda_rows, n_qdd_rows
        self.n_in = n_lambda_rows + nu + n_qdd_rows
        n = self.n
        self.iu = slice(nv, nv + nu)
        self.il = slice(nv + nu, n)
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((self.n_eq, n))
        self.b = np.zeros(self.n_eq)
        self.C = np.zeros((self.n_in, n))
        self.l = np.full(self.n_in, -INF)
        self.u = np.full(self.n_in, INF)
        self.A[:nv, self.iu] = -B
        r0 = n_lambda_rows
        self.C[r0:r0 + nu, self.iu] = np.eye(nu)
        self.l[r0:r0 + nu] = -torque_limit
        self.u[r0:r0 + nu] = torque_limit
        self.gamma_diag = np.concatenate([np.full(nv, gamma[0]), np.full(nu, gamma[1]), np.full(n_lambda, gamma[2])])
        self._diag = np.arange(n)
        self._qp = proxsuite.proxqp.dense.QP(n, self.n_eq, self.n_in)
        self._qp.settings.eps_abs = eps_abs
        self._qp.settings.eps_rel = 0.0
        self._qp.settings.max_iter = max_iter
        self._qp.settings.verbose = False
        self._initialized = False

    def solve(self, M: np.ndarray, h: np.ndarray, J: np.ndarray, drift: np.ndarray, terms: list[TaskTerm],
              lambda_rows: np.ndarray, lambda_bounds: np.ndarray,
              qdd_rows: np.ndarray | None = None, qdd_lower: np.ndarray | None = None) -> QPSolution:
        t0 = time.perf_counter()
        nv, il = self.nv, self.il
        H, g = self.H, self.g
        # cost (16): tasks on q̈ + diagonal regularization Γ
        H.fill(0.0)
        g.fill(0.0)
        Hqq = H[:nv, :nv]
        gq = g[:nv]
        for t in terms:
            e = t.drift - t.target
            if t.J is None:
                Hqq[t.indices, t.indices] += t.weight
                gq[t.indices] += t.weight * e
            else:
                WJ = t.weight * t.J
                Hqq += WJ.T @ t.J
                gq += WJ.T @ e
        H[self._diag, self._diag] += self.gamma_diag
        # equalities (13), (14)
        A, b = self.A, self.b
        A[:nv, :nv] = M
        A[:nv, il] = -J.T
        b[:nv] = -h
        A[nv:, :nv] = J
        b[nv:] = -drift
        # inequalities
        C = self.C
        C[:self.n_lrows, il] = lambda_rows
        self.u[:self.n_lrows] = lambda_bounds
        if self.n_qrows:
            r0 = self.n_lrows + self.nu
            C[r0:, :nv] = qdd_rows
            self.l[r0:] = qdd_lower
        qp = self._qp
        t1 = time.perf_counter()
        if not self._initialized:
            qp.init(H, g, A, b, C, self.l, self.u)
            qp.solve()
            qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            self._initialized = True
        else:
            qp.update(H, g, A, b, C, self.l, self.u, update_preconditioner=False)
            qp.solve()
        t2 = time.perf_counter()
        info = qp.results.info
        x = qp.results.x
        ok = info.status == _SOLVED and bool(np.all(np.isfinite(x)))
        resid = float(np.max(np.abs(A @ x - b))) if ok else float("inf")
        return QPSolution(ok=ok, status=str(info.status).split(".")[-1], x=x.copy(), qdd=x[:nv].copy(),
                          u=x[self.iu].copy(), lam=x[il].copy(), iterations=int(info.iter), dynamics_residual=resid,
                          assembly_s=t1 - t0, solve_s=t2 - t1)
