"""The inverse-dynamics QP of the paper, eq. (16), solved with ProxSuite.

Decision variable X = [q̈ (nv), u (nu), λ (nλ)]; λ stacks the 6-D contact wrenches (contact
frame) and the forces of closed-chain constraints.

    min_X  Σ_k w_k ||J_k q̈ + J̇_k q̇ - y*_k||² + Xᵀ Γ X                    (16)
    s.t.   M q̈ - B u - Jᵀ λ = -h                 floating-base dynamics     (13)
           J q̈ = -J̇ q̇                            contacts and loops      (2, 3, 14)
           l <= C X <= u                           wrench cones, CoP, ZMP, torque limits,
                                                    barrier rows on q̈        (4-10, 30)

Two formulations of the same problem, with the same solution X:

- `FullInverseDynamicsQP` hands eq. (16) to the solver as written, over all of X.
- `ReducedInverseDynamicsQP` (the default) substitutes the actuated rows of (13), which give u
  exactly as an affine function of the rest, u = M_a q̈ + h_a - J_aᵀ λ, and solves over
  ξ = [q̈, λ]; the cost term Γ_u ||u||² and the torque limits become expressions in ξ, and X is
  rebuilt from ξ. Only the unactuated rows of (13) (floating base, passive joints) remain as
  equalities. Fewer variables and equalities make the solve several times faster.

The solver object is created once per problem shape and warm-started from the previous solution.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import proxsuite

from .tasks import TaskTerm

INF = 1e20
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
FORMULATIONS = ("reduced", "full")


@dataclass
class QPSolution:
    ok: bool
    status: str
    x: np.ndarray          # X = [q̈, u, λ] in both formulations
    qdd: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    iterations: int
    dynamics_residual: float
    assembly_s: float
    solve_s: float
    slack: np.ndarray      # per barrier row (0 for hard rows)


def add_task_costs(terms: list[TaskTerm], Hqq: np.ndarray, gq: np.ndarray) -> None:
    """Σ w ||J q̈ + J̇q̇ - y*||²  ->  Hqq += w JᵀJ, gq += w Jᵀ(J̇q̇ - y*) (cost of eq. 16)."""
    for t in terms:
        e = t.drift - t.target
        if t.J is None:
            Hqq[t.indices, t.indices] += t.weight
            gq[t.indices] += t.weight * e
        else:
            WJ = t.weight * t.J
            Hqq += WJ.T @ t.J
            gq += WJ.T @ e


class _ProxQP:
    """A dense ProxSuite QP of fixed shape, initialized once and warm-started afterwards."""

    def __init__(self, n: int, n_eq: int, n_in: int, eps_abs: float, max_iter: int):
        self.H = np.zeros((n, n))
        self.g = np.zeros(n)
        self.A = np.zeros((n_eq, n))
        self.b = np.zeros(n_eq)
        self.C = np.zeros((n_in, n))
        self.l = np.full(n_in, -INF)
        self.u = np.full(n_in, INF)
        self.qp = proxsuite.proxqp.dense.QP(n, n_eq, n_in)
        self.qp.settings.eps_abs = eps_abs
        self.qp.settings.eps_rel = 0.0
        self.qp.settings.max_iter = max_iter
        self.qp.settings.verbose = False
        # ProxSuite's default infeasibility thresholds (1e-4) declare feasible, strictly convex
        # problems of this size infeasible (seen with warm starts, rank-deficient loop rows and
        # Γ = 1e-6 < eps_dual_inf); a truly infeasible problem still ends at max_iter.
        # bounded inner iterations: a hard problem fails in milliseconds instead of seconds
        self.qp.settings.max_iter_in = 150
        self.qp.settings.eps_primal_inf = 1e-12
        self.qp.settings.eps_dual_inf = 1e-12
        self._initialized = False
        self.retries = 0

    def solve(self) -> tuple[bool, str, np.ndarray, int]:
        """Warm-started solve; if it fails, one cold retry (fresh preconditioner, no initial guess).

        ProxSuite's infeasibility test can fire on a feasible problem when the warm start and the
        stale preconditioner meet a changed problem; the retry tells the two apart. The returned
        status says when the retry was needed."""
        qp = self.qp
        if self._initialized:
            qp.update(self.H, self.g, self.A, self.b, self.C, self.l, self.u, update_preconditioner=False)
            qp.solve()
            ok, status, x, it = self._result()
            if ok:
                return ok, status, x, it
            first = status
        else:
            first = None
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.NO_INITIAL_GUESS
        qp.init(self.H, self.g, self.A, self.b, self.C, self.l, self.u)
        qp.solve()
        # ProxSuite crashes if the warm start is requested before the first solve.
        qp.settings.initial_guess = proxsuite.proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        self._initialized = True
        ok, status, x, it = self._result()
        if first is not None:
            self.retries += 1
            status = f"{status} (cold retry after {first})"
        return ok, status, x, it

    def _result(self) -> tuple[bool, str, np.ndarray, int]:
        info = self.qp.results.info
        x = self.qp.results.x
        ok = info.status == _SOLVED and bool(np.all(np.isfinite(x)))
        return ok, str(info.status).split(".")[-1], x, int(info.iter)


class InverseDynamicsQPBase:
    """Common interface of both formulations. Inequality rows: `n_lambda_rows` rows on λ given per tick (upper bounds,
    `lambda_rows @ λ <= lambda_bounds`), the `nu` torque limits, and `n_qdd_rows` one-sided rows
    `qdd_rows @ q̈ >= qdd_lower` (barriers, eq. 30).

    Soft barrier rows (`soft[i]` True) get a slack s_i >= 0, `qdd_rows[i] @ q̈ + s_i >= qdd_lower[i]`,
    with the cost `slack_weight * s_i²`; the slacks are the last variables and are reported."""

    def __init__(self, nv: int, nu: int, n_lambda: int, n_lambda_rows: int, n_qdd_rows: int,
                 B: np.ndarray, torque_limit: np.ndarray, gamma: tuple[float, float, float],
                 eps_abs: float = 1e-7, max_iter: int = 200, soft=None, slack_weight: float = 1e6):
        self.nv, self.nu, self.nl = nv, nu, n_lambda
        self.n_lrows, self.n_qrows = n_lambda_rows, n_qdd_rows
        self.torque_limit = np.asarray(torque_limit, dtype=float).copy()
        self.gamma = gamma
        self.eps_abs, self.max_iter = eps_abs, max_iter
        self.soft = np.zeros(n_qdd_rows, bool) if soft is None else np.asarray(soft, bool)
        if self.soft.shape != (n_qdd_rows,):
            raise ValueError("soft must flag each barrier row")
        self.n_slack = int(self.soft.sum())
        self.slack_weight = float(slack_weight)
        self._slack_of_row = np.flatnonzero(self.soft)

    def _setup_slack(self, p: "_ProxQP", n_main: int) -> None:
        """Slack columns after the n_main variables; rows s >= 0 after every other row."""
        if not self.n_slack:
            return
        r0 = self.n_lrows + self.nu
        cols = n_main + np.arange(self.n_slack)
        p.C[r0 + self._slack_of_row, cols] = 1.0
        rs = r0 + self.n_qrows + np.arange(self.n_slack)
        p.C[rs, cols] = 1.0
        p.l[rs] = 0.0
        self._slack_cols = cols

    def _slack_values(self, x: np.ndarray) -> np.ndarray:
        out = np.zeros(self.n_qrows)
        if self.n_slack:
            out[self._slack_of_row] = x[self._slack_cols]
        return out

    def solve(self, M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows=None, qdd_lower=None) -> QPSolution:
        raise NotImplementedError

    @property
    def settings(self):
        return self._p.qp.settings

    def set_torque_limit(self, limit: np.ndarray) -> None:
        """Per-tick torque bounds (e.g. zero for a passive stance ankle)."""
        self.torque_limit[:] = limit


class FullInverseDynamicsQP(InverseDynamicsQPBase):
    """Eq. (16) over X = [q̈, u, λ] exactly as in the paper."""

    def __init__(self, nv, nu, n_lambda, n_lambda_rows, n_qdd_rows, B, torque_limit, gamma, eps_abs=1e-7, max_iter=200,
                 soft=None, slack_weight=1e6):
        super().__init__(nv, nu, n_lambda, n_lambda_rows, n_qdd_rows, B, torque_limit, gamma, eps_abs, max_iter, soft, slack_weight)
        nx = nv + nu + n_lambda
        n = nx + self.n_slack
        self.iu, self.il = slice(nv, nv + nu), slice(nv + nu, nx)
        n_in = n_lambda_rows + nu + n_qdd_rows + self.n_slack
        p = self._p = _ProxQP(n, nv + n_lambda, n_in, eps_abs, max_iter)
        self._setup_slack(p, nx)
        p.A[:nv, self.iu] = -B
        r0 = n_lambda_rows
        p.C[r0:r0 + nu, self.iu] = np.eye(nu)
        p.l[r0:r0 + nu] = -self.torque_limit
        p.u[r0:r0 + nu] = self.torque_limit
        self.gamma_diag = np.concatenate([np.full(nv, gamma[0]), np.full(nu, gamma[1]), np.full(n_lambda, gamma[2]),
                                          np.full(self.n_slack, self.slack_weight)])
        self._diag = np.arange(n)

    def set_torque_limit(self, limit: np.ndarray) -> None:
        self.torque_limit[:] = limit
        r0 = self.n_lrows
        self._p.l[r0:r0 + self.nu] = -self.torque_limit
        self._p.u[r0:r0 + self.nu] = self.torque_limit

    def solve(self, M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows=None, qdd_lower=None) -> QPSolution:
        t0 = time.perf_counter()
        nv, il, p = self.nv, self.il, self._p
        p.H.fill(0.0)
        p.g.fill(0.0)
        add_task_costs(terms, p.H[:nv, :nv], p.g[:nv])
        p.H[self._diag, self._diag] += self.gamma_diag
        p.A[:nv, :nv] = M                      # (13)
        p.A[:nv, il] = -J.T
        p.b[:nv] = -h
        p.A[nv:, :nv] = J                      # (14)
        p.b[nv:] = -drift
        p.C[:self.n_lrows, il] = lambda_rows
        p.u[:self.n_lrows] = lambda_bounds
        if self.n_qrows:
            r0 = self.n_lrows + self.nu
            p.C[r0:r0 + self.n_qrows, :nv] = qdd_rows
            p.l[r0:r0 + self.n_qrows] = qdd_lower
        t1 = time.perf_counter()
        ok, status, x, it = p.solve()
        t2 = time.perf_counter()
        resid = float(np.max(np.abs(p.A @ x - p.b))) if ok else float("inf")
        nx = self.il.stop
        return QPSolution(ok, status, x[:nx].copy(), x[:nv].copy(), x[self.iu].copy(), x[il].copy(), it, resid, t1 - t0, t2 - t1,
                          self._slack_values(x))


class ReducedInverseDynamicsQP(InverseDynamicsQPBase):
    """Eq. (16) with u = M_a q̈ + h_a - J_aᵀ λ substituted (actuated rows of eq. 13).

    Requires B to map each motor to one distinct generalized coordinate with unit gain (B's
    actuated rows form the identity after row selection), which holds for joint motors.
    """

    def __init__(self, nv, nu, n_lambda, n_lambda_rows, n_qdd_rows, B, torque_limit, gamma, eps_abs=1e-7, max_iter=200,
                 soft=None, slack_weight=1e6):
        super().__init__(nv, nu, n_lambda, n_lambda_rows, n_qdd_rows, B, torque_limit, gamma, eps_abs, max_iter, soft, slack_weight)
        rows, cols = np.nonzero(B)
        if len(rows) != nu or sorted(cols) != list(range(nu)) or not np.allclose(B[rows, cols], 1.0):
            raise ValueError("the reduced formulation needs one unit-gain motor per actuated coordinate; use formulation='full'")
        order = np.argsort(cols)
        self.act = rows[order]                                   # row of M driven by motor k
        self.pas = np.setdiff1d(np.arange(nv), self.act)         # floating base and passive joints
        nxi = nv + n_lambda
        n = nxi + self.n_slack
        self.n_pas = len(self.pas)
        n_in = n_lambda_rows + nu + n_qdd_rows + self.n_slack
        self._p = _ProxQP(n, self.n_pas + n_lambda, n_in, eps_abs, max_iter)
        self._setup_slack(self._p, nxi)
        self.D = np.zeros((nu, n))                               # u = D ξ + h_a (slack columns stay 0)
        self.gamma_diag = np.concatenate([np.full(nv, gamma[0]), np.full(n_lambda, gamma[2]), np.full(self.n_slack, self.slack_weight)])
        self._diag = np.arange(n)
        self._r_tau = slice(n_lambda_rows, n_lambda_rows + nu)
        self.x = np.zeros(nv + nu + n_lambda)

    def solve(self, M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows=None, qdd_lower=None) -> QPSolution:
        t0 = time.perf_counter()
        nv, p, D, act, pas, npas = self.nv, self._p, self.D, self.act, self.pas, self.n_pas
        JT = J.T
        nxi = nv + self.nl
        D[:, :nv] = M[act]
        D[:, nv:nxi] = -JT[act]
        h_a = h[act]
        # cost: tasks on q̈, Γ on q̈ and λ, and Γ_u ||D ξ + h_a||²
        gu = self.gamma[1]
        np.multiply(D.T @ D, gu, out=p.H)
        np.multiply(D.T @ h_a, gu, out=p.g)
        add_task_costs(terms, p.H[:nv, :nv], p.g[:nv])
        p.H[self._diag, self._diag] += self.gamma_diag
        # unactuated rows of (13), then (14)
        p.A[:npas, :nv] = M[pas]
        p.A[:npas, nv:nxi] = -JT[pas]
        p.b[:npas] = -h[pas]
        p.A[npas:, :nv] = J
        p.b[npas:] = -drift
        # inequalities: wrench rows on λ, torque limits on D ξ + h_a, barrier rows on q̈
        p.C[:self.n_lrows, nv:nxi] = lambda_rows
        p.u[:self.n_lrows] = lambda_bounds
        p.C[self._r_tau] = D
        np.subtract(-self.torque_limit, h_a, out=p.l[self._r_tau])
        np.subtract(self.torque_limit, h_a, out=p.u[self._r_tau])
        if self.n_qrows:
            r0 = self.n_lrows + self.nu
            p.C[r0:r0 + self.n_qrows, :nv] = qdd_rows
            p.l[r0:r0 + self.n_qrows] = qdd_lower
        t1 = time.perf_counter()
        ok, status, xi, it = p.solve()
        t2 = time.perf_counter()
        x = self.x
        x[:nv] = xi[:nv]
        x[nv + self.nu:] = xi[nv:nxi]
        u = D @ xi + h_a
        x[nv:nv + self.nu] = u
        resid = float(np.max(np.abs(p.A @ xi - p.b))) if ok else float("inf")
        return QPSolution(ok, status, x.copy(), xi[:nv].copy(), u, xi[nv:nxi].copy(), it, resid, t1 - t0, t2 - t1,
                          self._slack_values(xi))


# The paper's formulation under its plain name.
InverseDynamicsQP = FullInverseDynamicsQP


def make_qp(formulation: str, *args, **kwargs) -> InverseDynamicsQPBase:
    if formulation == "reduced":
        return ReducedInverseDynamicsQP(*args, **kwargs)
    if formulation == "full":
        return FullInverseDynamicsQP(*args, **kwargs)
    raise ValueError(f"unknown QP formulation {formulation!r}; choose one of {FORMULATIONS}")
