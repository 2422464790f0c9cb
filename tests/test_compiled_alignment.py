"""The compiled twins give the same bits wherever numpy put their arguments.

Eigen vectorizes an expression written into (or reduced over) memory whose alignment it learns
only at run time by peeling the first few coefficients off into scalar code, and the scalar and
the packet code round differently. A result that depends on where the allocator put a buffer
breaks the lockstep stack's promise (the single-process run bit for bit): the wbc process's
heap is laid out by its Zenoh threads as well as by the controller. Each twin is called with
every argument and output buffer at each 8-byte offset modulo 64 and must answer identically.
"""

import numpy as np
import pytest

from safewbc.control import controller as C
from safewbc.control import qp as Q
from safewbc.control.active_set import CompiledWarmActiveSet
from safewbc.control.tasks import TaskTerm

try:
    from safewbc.control._kernels import barriers, contacts, tasks
except ImportError:  # not built: test_active_set fails the build check where a compiler exists
    barriers = contacts = tasks = None

pytestmark = pytest.mark.skipif(contacts is None, reason="the _kernels extension is not built")
OFFSETS = range(0, 64, 8)
NV = 35


def at(a, offset: int) -> np.ndarray:
    """A C-contiguous copy of `a` whose data starts `offset` bytes past a 64-byte boundary."""
    a = np.ascontiguousarray(a, dtype=float)
    buf = np.empty(a.size + 16)
    start = ((offset - buf.ctypes.data) % 64) // 8
    out = buf[start : start + a.size].reshape(a.shape)
    out[...] = a
    assert out.ctypes.data % 64 == offset
    return out


def bits(*arrays) -> bytes:
    return b"".join(np.ascontiguousarray(x, dtype=float).tobytes() for x in arrays)


def same_everywhere(call) -> None:
    """`call(offset) -> bytes` answers the same at every offset."""
    answers = {off: call(off) for off in OFFSETS}
    differ = [off for off, a in answers.items() if a != answers[0]]
    assert not differ, f"results differ from offset 0 at offsets {differ}"


def rotation(rng) -> np.ndarray:
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.linalg.det(q))


@pytest.mark.parametrize("nc, zmp_rows", [(1, 4), (1, 6), (2, 8), (2, 5)])
def test_contact_rows_wrench_map_and_zmp_rows(nc, zmp_rows):
    rng = np.random.default_rng(nc * 10 + zmp_rows)
    J = [rng.normal(size=(6, NV)) for _ in range(nc)]
    drift = [rng.normal(size=6) for _ in range(nc)]
    R = [rotation(rng) for _ in range(nc)]
    p = [rng.normal(size=3) for _ in range(nc)]
    Z, origin = rng.normal(size=(zmp_rows, 6)), rng.normal(size=3)

    def call(off):
        ck = contacts.ContactKinematics(nc, NV, 1e-3)
        J_out, d_out = at(np.zeros((6 * nc, NV)), off), at(np.zeros(6 * nc), off)
        ck.update([at(x, off) for x in J], [at(x, off) for x in drift], R, p, J_out, d_out)
        W, zmp = at(np.zeros((6, 6 * nc)), off), at(np.zeros((zmp_rows, 6 * nc)), off)
        ck.wrench_rows(at(origin, off), at(Z, off), W, zmp)
        return bits(J_out, d_out, W, zmp)

    same_everywhere(call)


def test_frame_axis_barriers():
    rng = np.random.default_rng(1)
    JA, JB, v = rng.normal(size=(6, NV)), rng.normal(size=(6, NV)), rng.normal(size=NV)
    aA, aB, pA, pB, RB = (
        rng.normal(size=6),
        rng.normal(size=6),
        rng.normal(size=3),
        rng.normal(size=3),
        rotation(rng),
    )

    def call(off):
        s = [at(x, off) for x in (JA, aA, pA, JB, aB, RB, pB, v)]
        rel = barriers.frame_axis_relative(*s, 1, 1.0, 0.1)
        world = barriers.frame_axis_world(s[0], s[1], s[2], s[7], 2, -1.0, 0.3)
        return bits(rel[0], rel[1], rel[2], world[0], world[1], world[2])

    same_everywhere(call)


def test_sphere_pairs():
    rng = np.random.default_rng(4)
    nf, n = 5, 7
    J, p, a = rng.normal(size=(nf, 6, NV)), rng.normal(size=(nf, 3)), rng.normal(size=(nf, 6))
    pair_a, pair_b = [0, 0, 1, 2, 3, 4, 1], [1, 2, 3, 4, 0, 2, 4]
    clearance, v = rng.uniform(0.05, 0.1, n), rng.normal(size=NV)

    def call(off):
        out = at(np.zeros((n, 2)), off), at(np.zeros(n), off), at(np.zeros((n, NV)), off)
        barriers.sphere_pairs(
            [at(x, off) for x in J], [at(x, off) for x in p], [at(x, off) for x in a],
            pair_a, pair_b, at(clearance, off), at(v, off), *out,
        )  # fmt: skip
        return bits(*out)

    same_everywhere(call)


def test_task_outputs():
    rng = np.random.default_rng(2)
    J6, v, drift6, R, R_ref = (
        rng.normal(size=(6, NV)),
        rng.normal(size=NV),
        rng.normal(size=6),
        *(rotation(rng) for _ in range(2)),
    )
    r3, r6, p = (
        [rng.normal(size=3) for _ in range(3)],
        [rng.normal(size=6) for _ in range(3)],
        rng.normal(size=3),
    )
    y7 = [rng.normal(size=7) for _ in range(5)]

    def call(off):
        e = tasks.euler_zyx(
            at(R, off), at(J6, off), at(v, off), at(drift6, off), *(at(x, off) for x in r3), 40.0, 9.0
        )
        f = tasks.frame_pose(
            at(p, off), at(R, off), at(J6, off), at(v, off), at(r6[0], off), at(R_ref, off),
            at(r6[1], off), at(r6[2], off), 30.0, 7.0,
        )  # fmt: skip
        d = tasks.pd(*(at(x, off) for x in y7), 20.0, 5.0)
        return bits(*e, *f, *d)

    same_everywhere(call)


@pytest.mark.skipif(CompiledWarmActiveSet is None, reason="the _active_set extension is not built")
def test_active_set_solve():
    rng = np.random.default_rng(3)
    n, n_eq, n_in = 40, 12, 30
    R = rng.normal(size=(n, n))
    H, g = R @ R.T + np.eye(n), rng.normal(size=n)
    A, C = rng.normal(size=(n_eq, n)), rng.normal(size=(n_in, n))
    x0 = rng.normal(size=n)
    b, Cx = A @ x0, C @ x0
    lo, up = Cx - rng.uniform(50, 60, n_in), Cx + rng.uniform(50, 60, n_in)  # inactive ...
    lo[:6] = up[:6] = Cx[:6]  # ... but six rows with equal bounds: active
    z = np.zeros(n_in)
    z[:6] = 1.0

    def call(off):
        s = CompiledWarmActiveSet(n, n_eq, n_in, 1e-9)
        s.learn(at(z, off))
        x = s.solve(*(at(m, off) for m in (H, g, A, b, C, lo, up)))
        return b"none" if x is None else bits(x)

    assert call(0) != b"none"  # the learnt set is the optimum's: it answers
    same_everywhere(call)


@pytest.mark.skipif(Q.CompiledReducedAssembly is None, reason="the extension is not built")
@pytest.mark.parametrize("nl", [6, 12])
def test_reduced_assembly(nl):
    rng = np.random.default_rng(nl)
    nv, nu, n_lrows, n_qrows = NV, NV - 6, 16, 3
    B = np.vstack([np.zeros((6, nu)), np.eye(nu)])
    R = rng.normal(size=(nv, nv))
    M = R @ R.T + np.eye(nv)
    terms = [
        TaskTerm(rng.normal(size=(3, nv)), None, rng.normal(size=3), rng.normal(size=3), 2.0),
        TaskTerm(None, np.array([9, 4]), rng.normal(size=2), rng.normal(size=2), 0.5),
        TaskTerm(rng.normal(size=(6, nv)), None, rng.normal(size=6), rng.normal(size=6), 7.0),
    ]
    args = (M, rng.normal(size=nv), rng.normal(size=(nl, nv)), rng.normal(size=nl))
    rows = (rng.normal(size=(n_lrows, nl)), rng.normal(size=n_lrows), rng.normal(size=(n_qrows, nv)))
    qdd_lower = rng.normal(size=n_qrows)

    def call(off):
        qp = Q.ReducedInverseDynamicsQP(
            nv, nu, nl, n_lrows, n_qrows, B, np.full(nu, 50.0), (1e-3, 1e-4, 1e-5)
        )
        p = qp._p
        buffers = [at(x, off) for x in (p.H, p.g, p.A, p.b, p.C, p.l, p.u)]
        qp._compiled.bind(*buffers)
        moved = [
            TaskTerm(
                None if t.J is None else at(t.J, off),
                t.indices,
                at(t.drift, off),
                at(t.target, off),
                t.weight,
            )
            for t in terms
        ]
        h_a = qp._compiled.assemble(
            *(at(x, off) for x in args),
            moved,
            *(at(x, off) for x in rows),
            at(qdd_lower, off),
            qp.torque_limit,
        )
        return bits(h_a, *buffers)

    same_everywhere(call)


def test_the_domain_update_is_one_of_these(g1_desc):
    """The domain update the controller runs calls the contact twin tested above (not another path)."""
    ctrl = C.WholeBodyController(g1_desc)
    d = C._Domain(ctrl.robot, g1_desc, ("left_sole",), "reduced", [])
    assert isinstance(d._contact_kinematics, contacts.ContactKinematics)
