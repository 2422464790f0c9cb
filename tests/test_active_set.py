"""The warm active-set solve (control/active_set.py): what it returns is the QP's optimum, it
declines what it cannot solve, and its compiled and Python implementations agree."""

import shutil

import numpy as np
import pytest

from safewbc.control import active_set as AS
from safewbc.control import barriers as B
from safewbc.control import controller as C
from safewbc.control import joint_feedback as JF
from safewbc.control import qp as Q
from safewbc.control import tasks as T
from safewbc.control.qp import ACTIVE_SET_SOLVED
from safewbc.control.solver_backend import proxsuite

IMPLEMENTATIONS = [AS.WarmActiveSet] + ([AS.CompiledWarmActiveSet] if AS.CompiledWarmActiveSet else [])
TOL = 1e-7


def random_qp(rng, n=12, n_eq=3, n_in=10):
    """A strictly convex QP whose box rows bind at its optimum (the cost pulls x past them)."""
    R = rng.normal(size=(n, n))
    H = R @ R.T + 0.1 * np.eye(n)
    g = rng.normal(size=n) * 5
    A = rng.normal(size=(n_eq, n))
    b = rng.normal(size=n_eq)
    C = rng.normal(size=(n_in, n))
    lo, hi = -np.ones(n_in), np.ones(n_in)
    return [H, g, A, b, C, lo, hi]


def prox_solve(H, g, A, b, C, lo, hi, eps=1e-10):
    qp = proxsuite.proxqp.dense.QP(len(g), len(b), len(lo))
    qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = eps, 0.0, False
    qp.init(H, g, A, b, C, lo, hi)
    qp.solve()
    assert qp.results.info.status == proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED
    return np.array(qp.results.x), np.array(qp.results.z)


def kkt_optimal(x, H, g, A, b, C, lo, hi, tol=1e-6) -> bool:
    """x is the optimum: feasible, and the cost cannot decrease along any feasible direction
    (checked against ProxSuite's optimum of the same problem, which is unique)."""
    ref, _ = prox_solve(H, g, A, b, C, lo, hi)
    Cx = C @ x
    return bool(
        np.abs(A @ x - b).max() < tol
        and (Cx >= lo - tol).all()
        and (Cx <= hi + tol).all()
        and np.abs(x - ref).max() < 1e-5 * (1 + np.abs(ref).max())
    )


@pytest.mark.parametrize("cls", IMPLEMENTATIONS)
def test_nothing_is_assumed_before_an_active_set_is_learnt(cls):
    rng = np.random.default_rng(0)
    qp = random_qp(rng)
    ws = cls(12, 3, 10, TOL, 2)
    assert ws.solve(*qp) is None and not ws.known
    assert ws.declined == 0  # not even tried


@pytest.mark.parametrize("cls", IMPLEMENTATIONS)
def test_a_slightly_changed_problem_is_solved_exactly_on_the_learnt_set(cls):
    rng = np.random.default_rng(1)
    qp = random_qp(rng)
    _, z = prox_solve(*qp)
    assert (np.abs(z) > TOL).sum() >= 2  # the test means something: bounds bind
    ws = cls(12, 3, 10, TOL, 0)
    ws.learn(z)
    for k in range(5):  # the next ticks: the problem drifts a little
        qp[1] = qp[1] + rng.normal(size=12) * 1e-3
        qp[3] = qp[3] + rng.normal(size=3) * 1e-3
        x = ws.solve(*qp)
        assert x is not None, f"tick {k}: declined a problem with the same active set"
        assert kkt_optimal(x, *qp)
    assert ws.accepted == 5 and ws.updates == 0


@pytest.mark.parametrize("cls", IMPLEMENTATIONS)
def test_what_it_returns_is_the_optimum_or_nothing(cls):
    """Problems that change a lot between ticks: every returned x is the optimum; the ones it
    cannot solve within its updates are declined, never answered wrongly."""
    rng = np.random.default_rng(2)
    ws = cls(12, 3, 10, TOL, 2)
    qp = random_qp(rng)
    ws.learn(prox_solve(*qp)[1])
    answered = declined = 0
    for _ in range(40):
        qp = random_qp(rng)  # a new problem each time: the old active set is mostly wrong
        x = ws.solve(*qp)
        if x is None:
            declined += 1
            ws.learn(prox_solve(*qp)[1])
        else:
            answered += 1
            assert kkt_optimal(x, *qp)
    assert declined > 0 and answered + declined == 40
    assert ws.declined == declined and ws.accepted == answered


@pytest.mark.parametrize("cls", IMPLEMENTATIONS)
def test_updates_fix_a_stale_active_set(cls):
    """One row leaves the active set and another enters: the updates find the new optimum."""
    rng = np.random.default_rng(3)
    qp = random_qp(rng)
    _, z = prox_solve(*qp)
    stale = z.copy()
    active = np.flatnonzero(np.abs(z) > TOL)
    inactive = np.flatnonzero(np.abs(z) <= TOL)
    stale[active[0]] = 0.0  # forgotten
    stale[inactive[0]] = 1.0  # wrongly believed at its upper bound
    ws = cls(12, 3, 10, TOL, 3)
    ws.learn(stale)
    x = ws.solve(*qp)
    assert x is not None and kkt_optimal(x, *qp)
    assert ws.updates >= 1


@pytest.mark.parametrize("cls", IMPLEMENTATIONS)
def test_a_row_with_equal_bounds_takes_a_multiplier_of_either_sign(cls):
    """l = u (a passive joint's torque fixed at 0): active whichever way its multiplier points."""
    n = 4
    H, g = np.eye(n), np.array([1.0, -2.0, 0.5, 0.0])
    A, b = np.zeros((0, n)), np.zeros(0)
    C = np.eye(n)[:2]
    lo = np.array([0.3, 0.3])
    hi = lo.copy()
    ws = cls(n, 0, 2, TOL, 0)
    ws.learn(np.array([-1.0, 1.0]))  # sides as a solver reported them
    x = ws.solve(H, g, A, b, C, lo, hi)
    assert x is not None
    assert np.allclose(x[:2], 0.3) and np.allclose(x[2:], -g[2:])
    ws.learn(np.array([1.0, -1.0]))  # the other sides: the same rows, the same optimum
    assert np.allclose(ws.solve(H, g, A, b, C, lo, hi), x)


@pytest.mark.parametrize("cls", IMPLEMENTATIONS)
def test_linearly_dependent_active_rows_are_declined(cls):
    """The same row twice in W makes the KKT matrix singular: no answer, or the optimum (the
    multipliers' split between the two copies is arbitrary, x is not), never a wrong one."""
    n = 3
    H, g = np.eye(n), np.array([-5.0, 0.0, 0.0])
    A, b = np.zeros((0, n)), np.zeros(0)
    C = np.array([[1.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    lo, hi = np.full(2, -1.0), np.full(2, 1.0)
    ws = cls(n, 0, 2, TOL, 2)
    ws.learn(np.array([1.0, 1.0]))
    x = ws.solve(H, g, A, b, C, lo, hi)
    assert x is None or np.allclose(x, [1.0, 0.0, 0.0], atol=1e-9)
    assert ws.declined + ws.accepted == 1


def test_compiled_and_python_agree_on_a_sequence():
    if AS.CompiledWarmActiveSet is None:
        pytest.skip("the compiled extension is not built (see test_compiled_backend_is_built)")
    rng = np.random.default_rng(4)
    qp = random_qp(rng, n=30, n_eq=8, n_in=25)
    z = prox_solve(*qp)[1]
    a, c = AS.WarmActiveSet(30, 8, 25, TOL, 2), AS.CompiledWarmActiveSet(30, 8, 25, TOL, 2)
    a.learn(z)
    c.learn(z)
    for _ in range(30):
        qp[1] = qp[1] + rng.normal(size=30) * 0.2
        xa, xc = a.solve(*qp), c.solve(*qp)
        assert (xa is None) == (xc is None)
        if xa is None:
            z = prox_solve(*qp)[1]
            a.learn(z)
            c.learn(z)
        else:
            assert np.abs(xa - xc).max() < 1e-9
    assert a.accepted == c.accepted > 0 and a.declined == c.declined and a.updates == c.updates


def test_compiled_solve_rejects_wrong_shapes():
    if AS.CompiledWarmActiveSet is None:
        pytest.skip("the compiled extension is not built")
    ws = AS.CompiledWarmActiveSet(4, 1, 2, TOL, 2)
    with pytest.raises(ValueError, match="shape of H"):
        ws.solve(
            np.eye(3), np.zeros(4), np.zeros((1, 4)), np.zeros(1), np.zeros((2, 4)), np.zeros(2), np.ones(2)
        )
    with pytest.raises(ValueError, match="size of z"):
        ws.learn(np.zeros(3))
    with pytest.raises(ValueError):
        AS.CompiledWarmActiveSet(4, 1, 2, 0.0, 2)


def test_compiled_backends_are_built():
    """No silent fallback: where a C++ compiler exists, the install builds every extension."""
    if not (shutil.which("c++") or shutil.which("g++")):
        pytest.skip("no C++ compiler here: the Python implementations run (control/compiled.py)")
    for name, cls in (
        ("_active_set", AS.CompiledWarmActiveSet),
        ("_kernels.reduced_assembly", Q.CompiledReducedAssembly),
        ("_kernels.tasks", T._compiled_tasks),
        ("_kernels.barriers", B._compiled_barriers),
        ("_kernels.joint_feedback", JF._compiled_feedback),
        ("_kernels.contacts", C.CompiledContactKinematics),
    ):
        assert cls is not None, (
            f"safewbc.control.{name} was not built although a C++ compiler exists; reinstall "
            "(python3 dev.py test reinstalls when setup.py or a .cpp changes) and read pip's log"
        )


def test_controller_ticks_are_answered_by_the_active_set_and_match_proxsuite(g1_desc):
    """A CoM moving over several ticks: after the first (ProxSuite), the active set answers, with
    the torques of ProxSuite solving to convergence (eps_abs 1e-11), closer to them than
    ProxSuite at the controller's eps_abs (1e-7) is."""
    from safewbc.control.controller import WholeBodyController
    from safewbc.control.references import References, TaskReference

    fast, plain = WholeBodyController(g1_desc), WholeBodyController(g1_desc, qp_active_set=False)
    contacts = ("left_sole", "right_sole")
    plain.domain(contacts).qp.settings.eps_abs = 1e-11  # the reference: ProxSuite to convergence
    r = fast.robot
    q, v = r.standing_configuration(), np.zeros(r.nv)
    r.update(q, v)
    com = r.com() + np.array([0.01, 0.0, -0.02])
    statuses = []
    for k in range(20):
        com[1] += 0.002
        refs = References(contacts, TaskReference(com.copy()), TaskReference(np.zeros(3)))
        out, ref = fast.compute(q, v, refs), plain.compute(q, v, refs)
        assert out.ok and ref.ok
        statuses.append(out.status)
        assert ref.status != ACTIVE_SET_SOLVED
        if k:  # tick 0 is ProxSuite's at eps_abs 1e-7 in both: ~1e-2 N m apart
            assert np.abs(out.torque - ref.torque).max() < 1e-4, k
    assert statuses[0] != ACTIVE_SET_SOLVED and statuses[1:].count(ACTIVE_SET_SOLVED) >= 15
