"""The reduced QP's assembly (control/qp.py): its compiled twin writes the matrices of the Python
reference, and it refuses what does not fit the QP instead of writing garbage."""

import numpy as np
import pytest

from safewbc.control import qp as Q
from safewbc.control.controller import WholeBodyController
from safewbc.control.references import References, TaskReference
from safewbc.control.tasks import TaskTerm

needs_compiled = pytest.mark.skipif(
    Q.CompiledReducedAssembly is None, reason="the extension is not built (test_active_set checks the build)"
)


def _problem(rng, nv=8, nl=6, nu=5, n_lrows=7, n_qrows=2):
    """A random reduced QP: B picks the last nu coordinates (a floating base of nv - nu)."""
    B = np.zeros((nv, nu))
    B[nv - nu :, :] = np.eye(nu)
    qp = Q.ReducedInverseDynamicsQP(
        nv, nu, nl, n_lrows, n_qrows, B, np.full(nu, 3.0), (1e-3, 1e-4, 1e-5), soft=[False, True]
    )
    R = rng.normal(size=(nv, nv))
    M = R @ R.T + np.eye(nv)
    terms = [
        TaskTerm(rng.normal(size=(3, nv)), None, rng.normal(size=3), rng.normal(size=3), 2.0),
        TaskTerm(None, np.array([5, 2]), rng.normal(size=2), rng.normal(size=2), 0.5),
        TaskTerm(rng.normal(size=(4, nv))[1:3], None, rng.normal(size=2), rng.normal(size=2), 7.0),
    ]
    args = (
        M,
        rng.normal(size=nv),
        rng.normal(size=(nl, nv)),
        rng.normal(size=nl),
        terms,
        rng.normal(size=(n_lrows, nl)),
        rng.normal(size=n_lrows),
        rng.normal(size=(n_qrows, nv)),
        rng.normal(size=n_qrows),
    )
    return qp, args


def _buffers(qp):
    p = qp._p
    return [a.copy() for a in (p.H, p.g, p.A, p.b, p.C, p.l, p.u)]


@needs_compiled
def test_compiled_assembly_writes_the_python_matrices():
    rng = np.random.default_rng(0)
    for _ in range(5):
        qp, args = _problem(rng)
        assert qp._compiled is not None
        h_a = qp._compiled.assemble(*args, qp.torque_limit)
        got = _buffers(qp)
        h_ref = qp._assemble_python(*args)
        ref = _buffers(qp)
        assert np.allclose(h_a, h_ref, rtol=0, atol=0)
        for name, a, b in zip("H g A b C l u".split(), got, ref):
            assert np.allclose(a, b, rtol=1e-13, atol=1e-12), name
        # and the written matrices mean something: H is the cost's Hessian, symmetric positive
        assert np.allclose(got[0], got[0].T) and np.linalg.eigvalsh(got[0]).min() > 0


@needs_compiled
def test_compiled_assembly_refuses_inconsistent_terms_and_buffers():
    rng = np.random.default_rng(1)
    qp, args = _problem(rng)
    M, h, J, drift, terms, *rest = args
    bad = [TaskTerm(rng.normal(size=(3, 7)), None, np.zeros(3), np.zeros(3), 1.0)]  # 7 columns, nv = 8
    with pytest.raises(ValueError, match="Jacobian"):
        qp._compiled.assemble(M, h, J, drift, bad, *rest, qp.torque_limit)
    out_of_range = [TaskTerm(None, np.array([8]), np.zeros(1), np.zeros(1), 1.0)]
    with pytest.raises(ValueError, match="out of range"):
        qp._compiled.assemble(M, h, J, drift, out_of_range, *rest, qp.torque_limit)
    with pytest.raises(ValueError, match="shape of M"):
        qp._compiled.assemble(M[:-1], h, J, drift, terms, *rest, qp.torque_limit)
    p = qp._p
    with pytest.raises(ValueError, match="writeable C-ordered"):
        qp._compiled.bind(
            np.asfortranarray(p.H + 0.0 * np.arange(p.H.shape[1])), p.g, p.A, p.b, p.C, p.l, p.u
        )
    with pytest.raises(ValueError, match="writeable C-ordered"):
        qp._compiled.bind(p.H.astype(np.float32), p.g, p.A, p.b, p.C, p.l, p.u)


def test_controller_ticks_agree_with_either_assembly(g1_desc):
    """The controller's torques with the compiled and the Python assembly (the same QP, solved the
    same way) over ticks of a moving CoM: equal to the solver's rounding."""
    if Q.CompiledReducedAssembly is None:
        pytest.skip("the extension is not built")
    ctrls = [WholeBodyController(g1_desc, formulation="reduced") for _ in range(2)]
    ctrls[1].domain(("left_sole", "right_sole")).qp._compiled = None  # the Python reference there
    assert ctrls[0].domain(("left_sole", "right_sole")).qp._compiled is not None
    r = ctrls[0].robot
    q, v = r.standing_configuration(), np.zeros(r.nv)
    r.update(q, v)
    c0 = r.com().copy()
    for k in range(20):
        refs = References(
            contacts=("left_sole", "right_sole"),
            com=TaskReference(c0 + [0, 0.01 * np.sin(0.1 * k), -0.005], np.zeros(3), np.zeros(3)),
            torso=TaskReference(np.zeros(3), np.zeros(3), np.zeros(3)),
        )
        a, b = (c.compute(q, v, refs) for c in ctrls)
        assert a.ok and b.ok
        assert np.abs(a.torque - b.torque).max() < 1e-6
        q = q.copy()
        q[7:] += 1e-3 * a.qdd[6:]
