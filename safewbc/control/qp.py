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

Assembly cost. On a small VM every numpy call costs microseconds, so the per-tick assembly is
written for few calls: the QP matrices are preallocated and their blocks are written in place
through views made once (`_QPBlocks`), index sets that are contiguous (G1's actuated and
floating-base rows) are slices, and the whole least-squares part of the cost is one product
(`_LeastSquaresCost`): H = S̃ᵀ S̃, g = S̃ᵀ ẽ with the dense rows S̃ = √w [J, 0] stacked.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from . import compiled
from .active_set import warm_active_set
from .solver_backend import proxsuite  # the build selected before ProxSuite is first imported
from .tasks import TaskTerm, as_index

try:
    from ._kernels.reduced_assembly import ReducedAssembly as CompiledReducedAssembly
except ImportError:  # not built (no C++ compiler at install time): the Python assembly runs
    CompiledReducedAssembly = None
ASSEMBLY_BACKEND = compiled.backend(CompiledReducedAssembly)  # the reduced QP's, see `compiled.py`

INF = 1e20
_SOLVED = proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
FORMULATIONS = ("reduced", "full")
ACTIVE_SET_SOLVED = "ACTIVE_SET_SOLVED"  # the status of a solve `WarmActiveSet` answered


@dataclass
class QPSolution:
    ok: bool
    status: str
    x: np.ndarray  # X = [q̈, u, λ] in both formulations
    qdd: np.ndarray
    u: np.ndarray
    lam: np.ndarray
    iterations: int
    dynamics_residual: float
    assembly_s: float
    solve_s: float
    slack: np.ndarray  # per barrier row (0 for hard rows)


def add_task_costs(terms: list[TaskTerm], Hqq: np.ndarray, gq: np.ndarray) -> None:
    """Σ w ||J q̈ + J̇q̇ - y*||²  ->  Hqq += w JᵀJ, gq += w Jᵀ(J̇q̇ - y*) (cost of eq. 16).

    Reference implementation, one term at a time; the QPs use `_LeastSquaresCost`."""
    for t in terms:
        e = t.drift - t.target
        if t.J is None:
            Hqq[t.indices, t.indices] += t.weight
            gq[t.indices] += t.weight * e
        else:
            WJ = t.weight * t.J
            Hqq += WJ.T @ t.J
            gq += WJ.T @ e


class _LeastSquaresCost:
    """H and g of  ½ ξᵀ H ξ + gᵀ ξ = Σ_k w_k ||S_k ξ + e_k||² + Σ_i d_i ξ_i² (+ const), in one product.

    Every dense row block is stored scaled, S̃_k = √w_k S_k and ẽ_k = √w_k e_k, in one stacked
    matrix, so that H = S̃ᵀ S̃ (a single matrix product) and g = S̃ᵀ ẽ. The first `n_fixed`
    rows belong to the formulation (the reduced QP puts √Γ_u [M_a, -J_aᵀ] there, offset √Γ_u h_a);
    the dense task rows of eq. (16) follow, their Jacobians over q̈ zero-padded to all variables.
    Selection tasks (`TaskTerm.J is None`) and Γ only touch the diagonal of H and entries of g.

    The factor 2 of the squares is common to H and g and does not change the minimizer; as in
    `add_task_costs`, H = Σ w JᵀJ + Γ and g = Σ w Jᵀ e.
    """

    def __init__(self, n: int, nv: int, n_fixed: int, H: np.ndarray, g: np.ndarray, diagonal: np.ndarray):
        self.n, self.nv, self.n_fixed = n, nv, n_fixed
        self.H, self.g = H, g
        self.H_diagonal = H.reshape(-1)[:: n + 1]  # a view of H's diagonal
        assert np.shares_memory(self.H_diagonal, H)
        self.base_diagonal = np.asarray(diagonal, dtype=float).copy()
        self.diagonal = np.zeros(n)
        self._allocate(n_fixed + 12, keep=0)

    def _allocate(self, n_rows: int, keep: int) -> None:
        """(Re)allocate room for n_rows stacked rows, keeping the first `keep` rows written."""
        rows, offsets = np.zeros((n_rows, self.n)), np.zeros(n_rows)
        if keep:
            rows[:keep], offsets[:keep] = self.rows[:keep], self.offsets[:keep]
        self.rows, self.offsets = rows, offsets
        # numpy sends S.T @ S (one buffer) to BLAS syrk, slower here than gemm on a copy of S
        self._rows_copy = np.zeros_like(rows)
        self.fixed_rows, self.fixed_offsets = rows[: self.n_fixed], offsets[: self.n_fixed]

    def assemble(self, terms: list[TaskTerm]) -> None:
        """H = S̃ᵀ S̃ + diag(Γ + selection weights), g = S̃ᵀ ẽ + selection gradients (fixed rows set)."""
        nv, diagonal = self.nv, self.diagonal
        np.copyto(diagonal, self.base_diagonal)
        n_rows = self.n_fixed
        selections = []
        for t in terms:
            if t.J is None:
                diagonal[t.indices] += t.weight
                selections.append(t)
                continue
            k = len(t.J)
            if n_rows + k > len(self.rows):
                self._allocate(2 * (n_rows + k), keep=n_rows)
            root_w = math.sqrt(t.weight)
            np.multiply(t.J, root_w, out=self.rows[n_rows : n_rows + k, :nv])
            e = self.offsets[n_rows : n_rows + k]
            np.subtract(t.drift, t.target, out=e)
            e *= root_w
            n_rows += k
        S, S_copy = self.rows[:n_rows], self._rows_copy[:n_rows]
        np.copyto(S_copy, S)
        np.matmul(S.T, S_copy, out=self.H)  # H = S̃ᵀ S̃
        np.matmul(self.offsets[:n_rows], S, out=self.g)
        self.H_diagonal += diagonal
        for t in selections:
            self.g[t.indices] += t.weight * (t.drift - t.target)


MAX_ITER = 25  # outer iterations per solve (see _ProxQP)
MAX_ITER_IN = 20  # inner iterations per outer one


class _ProxQP:
    """A dense ProxSuite QP of fixed shape, initialized once and warm-started afterwards."""

    def __init__(self, n: int, n_eq: int, n_in: int, eps_abs: float, max_iter: int, active_set: bool = True):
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
        # Bounded work: ProxSuite counts inner iterations (`info.iter`) and bounds outer ones
        # (max_iter) and inner ones per outer (max_iter_in). Normal ticks take 1-20 inner
        # iterations (G1: squat, arms, walking); with 200 x 150 a hard single-support problem took
        # 7000-21000 iterations and 0.6-0.9 s per failing tick. With 25 x 20 a failing tick (warm
        # solve, cold retry, diagnostic solve) costs ~30 ms: p99 tick of
        # `safewbc run walk --duration 4 --set passive_ankle=false --set active_ankle_torque_fraction=1`.
        self.qp.settings.max_iter_in = MAX_ITER_IN
        self.qp.settings.eps_primal_inf = 1e-12
        self.qp.settings.eps_dual_inf = 1e-12
        self._initialized = False
        # the exact solve on last tick's active set, ProxSuite when it does not give the optimum
        self.active_set = warm_active_set(n, n_eq, n_in, eps_abs) if active_set else None

    def solve(self) -> tuple[bool, str, np.ndarray, int]:
        """The exact solve on last tick's active set (`active_set.WarmActiveSet`) when it gives the
        optimum (status ACTIVE_SET_SOLVED, 0 iterations); otherwise ProxSuite, whose multipliers
        then give the active set for the next tick."""
        qp = self.qp
        if self.active_set is not None:
            x = self.active_set.solve(self.H, self.g, self.A, self.b, self.C, self.l, self.u)
            if x is not None:
                return True, ACTIVE_SET_SOLVED, x, 0
        ok, status, x, it = self._solve_proxsuite()
        if ok and self.active_set is not None:
            self.active_set.learn(qp.results.z)
        return ok, status, x, it

    def _solve_proxsuite(self) -> tuple[bool, str, np.ndarray, int]:
        """Warm-started solve; if it fails, one cold retry (fresh preconditioner, no initial guess).

        ProxSuite's infeasibility test can fire on a feasible problem when the warm start and the
        stale preconditioner meet a changed problem; the retry tells the two apart. The returned
        status says when the retry was needed. The returned x is the solver's own buffer: it is
        overwritten by the next solve."""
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
            status = f"{status} (cold retry after {first})"
        return ok, status, x, it

    def _result(self) -> tuple[bool, str, np.ndarray, int]:
        results = self.qp.results
        info, x = results.info, results.x
        status = info.status  # a Python Enum member: compared by identity
        ok = status is _SOLVED and bool(np.isfinite(x).all())
        return ok, status.name, x, int(info.iter)

    def equality_residual(self, x: np.ndarray) -> float:
        """max |A x - b|: for the dynamics rows (13) and the contact rows (14)."""
        r = self.A @ x
        r -= self.b
        return float(np.abs(r, out=r).max())


class InverseDynamicsQPBase:
    """Common interface of both formulations. Inequality rows: `n_lambda_rows` rows on λ given per
    tick (upper bounds, `lambda_rows @ λ <= lambda_bounds`), the `nu` torque limits, and
    `n_qdd_rows` one-sided rows `qdd_rows @ q̈ >= qdd_lower` (barriers, eq. 30).

    Soft barrier rows (`soft[i]` True) get a slack s_i >= 0, `qdd_rows[i] @ q̈ + s_i >= qdd_lower[i]`,
    with the cost `slack_weight * s_i²`; the slacks are the last variables and are reported."""

    def __init__(
        self,
        nv: int,
        nu: int,
        n_lambda: int,
        n_lambda_rows: int,
        n_qdd_rows: int,
        B: np.ndarray,
        torque_limit: np.ndarray,
        gamma: tuple[float, float, float],
        eps_abs: float = 1e-7,
        max_iter: int = MAX_ITER,
        soft=None,
        slack_weight: float = 1e4,
        active_set: bool = True,
    ):
        self.nv, self.nu, self.nl = nv, nu, n_lambda
        self.active_set = bool(active_set)  # `WarmActiveSet` first, ProxSuite when it declines
        self.n_lrows, self.n_qrows = n_lambda_rows, n_qdd_rows
        self.torque_limit = np.asarray(torque_limit, dtype=float).copy()
        self._neg_torque_limit = -self.torque_limit
        self.gamma = gamma
        self.eps_abs, self.max_iter = eps_abs, max_iter
        self.soft = np.zeros(n_qdd_rows, bool) if soft is None else np.asarray(soft, bool)
        if self.soft.shape != (n_qdd_rows,):
            raise ValueError("soft must flag each barrier row")
        self.n_slack = int(self.soft.sum())
        self.slack_weight = float(slack_weight)
        self._slack_of_row = np.flatnonzero(self.soft)
        self._slack_cols = np.zeros(0, int)
        # inequality rows: [λ rows | torque limits | barrier rows | slack >= 0]
        self._r_lam = slice(0, n_lambda_rows)
        self._r_tau = slice(n_lambda_rows, n_lambda_rows + nu)
        self._r_bar = slice(n_lambda_rows + nu, n_lambda_rows + nu + n_qdd_rows)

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

    def _write_lambda_and_barrier_rows(self, lambda_rows, lambda_bounds, qdd_rows, qdd_lower) -> None:
        """Wrench-cone/ZMP rows on λ (4-10) and barrier rows on q̈ (30)."""
        b = self._blocks
        b.C_lam_lam[...] = lambda_rows
        b.u_lam[...] = lambda_bounds
        if self.n_qrows:
            b.C_bar_qdd[...] = qdd_rows
            b.l_bar[...] = qdd_lower

    def solve(
        self, M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows=None, qdd_lower=None
    ) -> QPSolution:
        raise NotImplementedError

    @property
    def settings(self):
        return self._p.qp.settings

    def set_torque_limit(self, limit: np.ndarray) -> None:
        """Per-tick torque bounds (e.g. zero for a passive stance ankle)."""
        self.torque_limit[:] = limit
        np.negative(self.torque_limit, out=self._neg_torque_limit)


class _QPBlocks:
    """Named views of the blocks of H, A, b, C, l, u that are written every tick (no copies)."""

    def __init__(self, p: _ProxQP, qp: InverseDynamicsQPBase, cols_lam: slice):
        self.C_lam_lam = p.C[qp._r_lam, cols_lam]  # wrench rows on λ      (4-10)
        self.u_lam = p.u[qp._r_lam]
        self.C_tau = p.C[qp._r_tau]  # torque-limit rows
        self.l_tau, self.u_tau = p.l[qp._r_tau], p.u[qp._r_tau]
        self.C_bar_qdd = p.C[qp._r_bar, : qp.nv]  # barrier rows on q̈    (30)
        self.l_bar = p.l[qp._r_bar]


class FullInverseDynamicsQP(InverseDynamicsQPBase):
    """Eq. (16) over X = [q̈, u, λ] exactly as in the paper."""

    def __init__(
        self,
        nv,
        nu,
        n_lambda,
        n_lambda_rows,
        n_qdd_rows,
        B,
        torque_limit,
        gamma,
        eps_abs=1e-7,
        max_iter=MAX_ITER,
        soft=None,
        slack_weight=1e4,
        active_set=True,
    ):
        super().__init__(
            nv,
            nu,
            n_lambda,
            n_lambda_rows,
            n_qdd_rows,
            B,
            torque_limit,
            gamma,
            eps_abs,
            max_iter,
            soft,
            slack_weight,
            active_set,
        )
        nx = nv + nu + n_lambda
        n = nx + self.n_slack
        self.iq, self.iu, self.il = slice(0, nv), slice(nv, nv + nu), slice(nv + nu, nx)
        n_in = n_lambda_rows + nu + n_qdd_rows + self.n_slack
        p = self._p = _ProxQP(n, nv + n_lambda, n_in, eps_abs, max_iter, self.active_set)
        self._setup_slack(p, nx)
        p.A[:nv, self.iu] = -B
        r0 = n_lambda_rows
        p.C[r0 : r0 + nu, self.iu] = np.eye(nu)
        p.l[r0 : r0 + nu] = -self.torque_limit
        p.u[r0 : r0 + nu] = self.torque_limit
        self.gamma_diag = np.concatenate(
            [
                np.full(nv, gamma[0]),
                np.full(nu, gamma[1]),
                np.full(n_lambda, gamma[2]),
                np.full(self.n_slack, self.slack_weight),
            ]
        )
        self._cost = _LeastSquaresCost(n, nv, 0, p.H, p.g, self.gamma_diag)
        self._blocks = _QPBlocks(p, self, self.il)
        # equality blocks: (13) on the first nv rows, (14) after
        self._A_dyn_qdd, self._A_dyn_lam, self._b_dyn = p.A[:nv, :nv], p.A[:nv, self.il], p.b[:nv]
        self._A_con_qdd, self._b_con = p.A[nv:, :nv], p.b[nv:]

    def set_torque_limit(self, limit: np.ndarray) -> None:
        super().set_torque_limit(limit)
        r0 = self.n_lrows
        self._p.l[r0 : r0 + self.nu] = -self.torque_limit
        self._p.u[r0 : r0 + self.nu] = self.torque_limit

    def solve(
        self, M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows=None, qdd_lower=None
    ) -> QPSolution:
        t0 = time.perf_counter()
        nv, nu, p = self.nv, self.nu, self._p
        self._cost.assemble(terms)  # cost of (16)
        self._A_dyn_qdd[...] = M  # (13)
        np.negative(J.T, out=self._A_dyn_lam)
        np.negative(h, out=self._b_dyn)
        self._A_con_qdd[...] = J  # (14)
        np.negative(drift, out=self._b_con)
        self._write_lambda_and_barrier_rows(lambda_rows, lambda_bounds, qdd_rows, qdd_lower)
        t1 = time.perf_counter()
        ok, status, x, it = p.solve()
        t2 = time.perf_counter()
        resid = p.equality_residual(x) if ok else float("inf")
        nx = self.il.stop
        X = x[:nx].copy()
        return QPSolution(
            ok,
            status,
            X,
            X[:nv],
            X[nv : nv + nu],
            X[nv + nu :],
            it,
            resid,
            t1 - t0,
            t2 - t1,
            self._slack_values(x),
        )


class ReducedInverseDynamicsQP(InverseDynamicsQPBase):
    """Eq. (16) with u = M_a q̈ + h_a - J_aᵀ λ substituted (actuated rows of eq. 13).

    Requires B to map each motor to one distinct generalized coordinate with unit gain (B's
    actuated rows form the identity after row selection), which holds for joint motors.
    """

    def __init__(
        self,
        nv,
        nu,
        n_lambda,
        n_lambda_rows,
        n_qdd_rows,
        B,
        torque_limit,
        gamma,
        eps_abs=1e-7,
        max_iter=MAX_ITER,
        soft=None,
        slack_weight=1e4,
        active_set=True,
    ):
        super().__init__(
            nv,
            nu,
            n_lambda,
            n_lambda_rows,
            n_qdd_rows,
            B,
            torque_limit,
            gamma,
            eps_abs,
            max_iter,
            soft,
            slack_weight,
            active_set,
        )
        rows, cols = np.nonzero(B)
        if len(rows) != nu or sorted(cols) != list(range(nu)) or not np.allclose(B[rows, cols], 1.0):
            raise ValueError(
                "the reduced formulation needs one unit-gain motor per actuated coordinate; "
                "use formulation='full'"
            )
        order = np.argsort(cols)
        self.act = rows[order]  # row of M driven by motor k
        self.pas = np.setdiff1d(np.arange(nv), self.act)  # floating base and passive joints
        self._act, self._pas = as_index(self.act), as_index(self.pas)  # slices when contiguous
        nxi = nv + n_lambda
        n = nxi + self.n_slack
        self.n_pas = len(self.pas)
        n_in = n_lambda_rows + nu + n_qdd_rows + self.n_slack
        p = self._p = _ProxQP(n, self.n_pas + n_lambda, n_in, eps_abs, max_iter, self.active_set)
        self._setup_slack(p, nxi)
        self.gamma_diag = np.concatenate(
            [np.full(nv, gamma[0]), np.full(n_lambda, gamma[2]), np.full(self.n_slack, self.slack_weight)]
        )
        self._blocks = _QPBlocks(p, self, slice(nv, nxi))
        # u = D ξ + h_a: D = [M_a, -J_aᵀ, 0] lives in the torque-limit rows of C (slack columns 0)
        self.D = self._blocks.C_tau
        self._D_qdd, self._D_lam = self.D[:, :nv], self.D[:, nv:nxi]
        # Γ_u ||D ξ + h_a||²: the fixed rows √Γ_u D of the least-squares cost, offset √Γ_u h_a
        self._cost = _LeastSquaresCost(n, nv, nu, p.H, p.g, self.gamma_diag)
        self._root_gamma_u = math.sqrt(gamma[1])
        # equality blocks: unactuated rows of (13), then (14)
        npas = self.n_pas
        self._A_dyn_qdd, self._A_dyn_lam, self._b_dyn = p.A[:npas, :nv], p.A[:npas, nv:nxi], p.b[:npas]
        self._A_con_qdd, self._b_con = p.A[npas:, :nv], p.b[npas:]
        self._no_qdd_rows, self._no_qdd_lower = np.zeros((0, nv)), np.zeros(0)
        # the compiled twin of `_assemble_python` (the same matrices, `_reduced_assembly.cpp`)
        cls = compiled.use(CompiledReducedAssembly)
        self._compiled = (
            None
            if cls is None
            else cls(
                nv,
                n_lambda,
                n,
                self.act.tolist(),
                self.pas.tolist(),
                float(gamma[1]),
                self.gamma_diag,
                n_lambda_rows,
                n_qdd_rows,
            )
        )
        if self._compiled is not None:
            self._compiled.bind(p.H, p.g, p.A, p.b, p.C, p.l, p.u)

    def solve(
        self, M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows=None, qdd_lower=None
    ) -> QPSolution:
        t0 = time.perf_counter()
        nv, nu, p = self.nv, self.nu, self._p
        nxi = nv + self.nl
        if self._compiled is None:
            h_a = self._assemble_python(
                M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows, qdd_lower
            )
        else:
            if qdd_rows is None:
                qdd_rows, qdd_lower = self._no_qdd_rows, self._no_qdd_lower
            h_a = self._compiled.assemble(
                M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows, qdd_lower, self.torque_limit
            )
        t1 = time.perf_counter()
        ok, status, xi, it = p.solve()
        t2 = time.perf_counter()
        u = self.D @ xi  # X = [q̈, u, λ] rebuilt from ξ
        u += h_a
        x = np.concatenate((xi[:nv], u, xi[nv:nxi]))
        resid = p.equality_residual(xi) if ok else float("inf")
        return QPSolution(
            ok,
            status,
            x,
            x[:nv],
            x[nv : nv + nu],
            x[nv + nu :],
            it,
            resid,
            t1 - t0,
            t2 - t1,
            self._slack_values(xi),
        )

    def _assemble_python(self, M, h, J, drift, terms, lambda_rows, lambda_bounds, qdd_rows, qdd_lower):
        """The QP's matrices for this tick, written into the solver's buffers; returns h_a. The
        reference of `_reduced_assembly.cpp` (tests/test_reduced_assembly.py)."""
        act, pas, b = self._act, self._pas, self._blocks
        h_a = h[act]
        # D = [M_a, -J_aᵀ]: u = D ξ + h_a; also the torque-limit rows
        self._D_qdd[...] = M[act]
        np.negative(J[:, act].T, out=self._D_lam)
        # cost: tasks on q̈, Γ on q̈ and λ, and Γ_u ||D ξ + h_a||²
        cost = self._cost
        np.multiply(self.D, self._root_gamma_u, out=cost.fixed_rows)
        np.multiply(h_a, self._root_gamma_u, out=cost.fixed_offsets)
        cost.assemble(terms)
        # unactuated rows of (13), then (14)
        self._A_dyn_qdd[...] = M[pas]
        np.negative(J[:, pas].T, out=self._A_dyn_lam)
        np.negative(h[pas], out=self._b_dyn)
        self._A_con_qdd[...] = J
        np.negative(drift, out=self._b_con)
        # inequalities: wrench rows on λ, torque limits on D ξ + h_a, barrier rows on q̈
        np.subtract(self._neg_torque_limit, h_a, out=b.l_tau)
        np.subtract(self.torque_limit, h_a, out=b.u_tau)
        self._write_lambda_and_barrier_rows(lambda_rows, lambda_bounds, qdd_rows, qdd_lower)
        return h_a


# The paper's formulation under its plain name.
InverseDynamicsQP = FullInverseDynamicsQP


def make_qp(formulation: str, *args, **kwargs) -> InverseDynamicsQPBase:
    if formulation == "reduced":
        return ReducedInverseDynamicsQP(*args, **kwargs)
    if formulation == "full":
        return FullInverseDynamicsQP(*args, **kwargs)
    raise ValueError(f"unknown QP formulation {formulation!r}; choose one of {FORMULATIONS}")
