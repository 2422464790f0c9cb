"""Eq. (16) solved exactly on the previous tick's active set, with the QP's optimality conditions
checked; the caller falls back to the iterative solver when they do not hold.

From one control tick to the next the QP changes little, and so does the set W of inequality
rows that hold with equality at its optimum (a foot's CoP at its edge, a torque at its limit, a
barrier row that binds). With W known, the QP

    min ½ xᵀ H x + gᵀ x   s.t.   A x = b,   l <= C x <= u

is the equality-constrained problem whose KKT system is one linear solve:

    [ H    Aᵀ   C_Wᵀ ] [x]   [-g ]
    [ A    0    0    ] [y] = [ b ]        b_W = l_i (lower side) or u_i (upper side), i ∈ W
    [ C_W  0    0    ] [z]   [b_W]

Its solution is the QP's optimum exactly when the remaining KKT conditions hold: every other row
within its bounds (primal feasibility) and every multiplier on the side of its bound, z_i <= 0 on
a lower bound, z_i >= 0 on an upper one (dual feasibility; rows with l_i = u_i either sign). H is
positive definite here (Γ > 0 in eq. 16), so that optimum is unique. The checks use the
iterative solver's own termination tolerances (absolute primal and dual residual eps_abs), so an
accepted x is as optimal as the one the solver would have returned, and exact in the active rows
and equalities up to rounding. When a check fails, W is updated once or twice the way a
primal-dual active-set method does (violated rows in, rows with a multiplier of the wrong sign
out) and the system solved again; if that does not give an optimum either (a contact switch, a
push, linearly dependent active rows), `solve` returns None.

W is learnt from the iterative solver's multipliers after each of its solves (`learn`), and from
each accepted solve. Nothing is assumed at the first tick of a problem shape.

Two implementations of the same algorithm: `WarmActiveSet` below (numpy and LAPACK: the reference,
and the fallback) and its compiled twin `safewbc.control._active_set.WarmActiveSet` (C++ over
Eigen, setup.py builds it), which `warm_active_set` uses when it is built. `BACKEND` says which;
`SAFEWBC_COMPILED=python` selects the reference (`compiled.py`). The twin solves the same KKT
system by the range-space method (Cholesky factors of H and of E H⁻¹ Eᵀ, E the equality and
active rows: H > 0 makes it the cheaper route) where the reference factorizes the whole KKT matrix
(LU); the two agree to rounding, tests/test_active_set.py holds them to it.
"""

from __future__ import annotations

import numpy as np
from scipy.linalg.lapack import dgesv

from . import compiled

try:
    from ._active_set import WarmActiveSet as CompiledWarmActiveSet
except ImportError:  # not built (no C++ compiler at install time): the reference below
    CompiledWarmActiveSet = None

BACKEND = compiled.backend(CompiledWarmActiveSet)


class WarmActiveSet:
    """The shortcut for one QP shape: n variables, n_eq equalities, n_in two-sided inequality rows.

    `max_updates` bounds the active-set updates after the first solve (each a solve of the same
    cost); `tol` is the primal and dual feasibility tolerance (absolute, as eps_abs)."""

    def __init__(self, n: int, n_eq: int, n_in: int, tol: float, max_updates: int = 2):
        self.n, self.n_eq, self.n_in = n, n_eq, n_in
        self.tol = float(tol)
        self.max_updates = int(max_updates)
        self._lower = np.zeros(0, dtype=int)  # active rows at their lower bound
        self._upper = np.zeros(0, dtype=int)  # ... at their upper bound
        self.known = False  # W learnt for this shape
        self.accepted = 0  # solves answered here
        self.declined = 0  # solves handed back to the iterative solver
        self.updates = 0  # active-set updates made in accepted solves

    def learn(self, z: np.ndarray) -> None:
        """W from the inequality multipliers of an optimum (z < 0: lower bound, z > 0: upper)."""
        self._lower = np.flatnonzero(z < -self.tol)
        self._upper = np.flatnonzero(z > self.tol)
        self.known = True

    def solve(self, H, g, A, b, C, lo, hi) -> np.ndarray | None:
        """The optimum x if it can be had from W (updated at most `max_updates` times), else None."""
        if not self.known:
            return None
        lower, upper = self._lower, self._upper
        for update in range(self.max_updates + 1):
            out = self._solve_on(H, g, A, b, C, lo, hi, lower, upper)
            if out is None:
                break
            x, z_lo, z_hi, Cx = out
            tol = self.tol
            both = lo == hi  # equality-like rows: a multiplier of either sign
            wrong_lo = lower[(z_lo > tol) & ~both[lower]]
            wrong_hi = upper[(z_hi < -tol) & ~both[upper]]
            below = np.flatnonzero(Cx < lo - tol)
            above = np.flatnonzero(Cx > hi + tol)
            if not (len(wrong_lo) or len(wrong_hi) or len(below) or len(above)):
                self._lower, self._upper = lower, upper
                self.accepted += 1
                self.updates += update
                return x
            lower = np.union1d(np.setdiff1d(lower, wrong_lo, assume_unique=True), below)
            upper = np.union1d(np.setdiff1d(upper, wrong_hi, assume_unique=True), above)
        self.declined += 1
        return None

    def _solve_on(self, H, g, A, b, C, lo, hi, lower, upper):
        """The KKT solve on W = lower ∪ upper; None if it is singular or not accurate to tol."""
        n, n_eq = self.n, self.n_eq
        nl = len(lower)
        rows = np.concatenate((lower, upper))
        CW = C[rows]
        m = n + n_eq + len(rows)
        K = np.zeros((m, m))
        K[:n, :n] = H
        K[n : n + n_eq, :n] = A
        K[:n, n : n + n_eq] = A.T
        K[n + n_eq :, :n] = CW
        K[:n, n + n_eq :] = CW.T
        rhs = np.concatenate((-g, b, lo[lower], hi[upper]))
        # K is symmetric: its transpose is the Fortran-ordered array LAPACK factorizes in place
        _, _, s, info = dgesv(K.T, rhs, overwrite_a=1, overwrite_b=1)
        if info != 0 or not np.isfinite(s).all():
            return None
        x, y, z = s[:n], s[n : n + n_eq], s[n + n_eq :]
        # the solve's accuracy: the dual and the equality residuals within the tolerance
        r = H @ x
        r += g
        r += A.T @ y
        r += CW.T @ z
        if np.abs(r).max() > self.tol or (n_eq and np.abs(A @ x - b).max() > self.tol):
            return None
        return x, z[:nl], z[nl:], C @ x


def warm_active_set(n: int, n_eq: int, n_in: int, tol: float, max_updates: int = 2):
    """A `WarmActiveSet` of the selected `BACKEND`."""
    cls = CompiledWarmActiveSet if BACKEND == "compiled" else WarmActiveSet
    return cls(n, n_eq, n_in, tol, max_updates)
