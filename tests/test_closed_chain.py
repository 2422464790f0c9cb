"""Closed kinematic chains in the whole-body QP, proven on a four-bar linkage (paper Fig. 3).

The linkage is cut open at the coupler-rocker joint (Pinocchio builds the open tree) and closed
again by the holonomic loop constraint of eq. (2), which enters the QP through the constraint
Jacobian of the dynamics (13) and the acceleration equality (14). MuJoCo simulates the same
linkage with its own (soft) `<connect>` equality.

The linkage lies in a plane tilted 30 degrees about the world x axis: the three loop rows then
have rank 2 without any row being zero, so the redundancy is a generic dense one (a loop in a
world-aligned plane has an exactly zero out-of-plane row instead).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from safewbc.control.qp import InverseDynamicsQP, ReducedInverseDynamicsQP
from safewbc.control.tasks import TaskTerm
from safewbc.robot.closed_chain import LoopClosure, loop_closures_from_mujoco

# ---- the linkage ---------------------------------------------------------------------------
# Grashof crank-rocker (shortest + longest <= sum of the others, crank shortest): the crank can
# turn fully and the loop never reaches a singular (folded) configuration.
GROUND, CRANK, COUPLER, ROCKER = 0.40, 0.15, 0.40, 0.30
CRANK0 = np.deg2rad(60.0)  # crank angle of the MJCF pose (joint angle 0)
TILT = np.deg2rad(30.0)  # the linkage plane is tilted about world x
MASSES = {"crank": 0.5, "coupler": 1.0, "rocker": 0.8}
DT = 1e-3
# MuJoCo's loop is a spring-damper with time constant 2*DT (the smallest value MuJoCo accepts
# without clamping) and impedance 0.9999, i.e. regularizer R = 1e-4 of the constraint inertia.
LOOP_SOLREF = (2 * DT, 1.0)
LOOP_SOLIMP = (0.9999, 0.9999, 0.001)
TORQUE_LIMIT = np.array([20.0])
GAMMA = (1e-6, 1e-6, 1e-6)  # the project's default Regularization (eq. 16)
KP, KD = 400.0, 40.0
REF_AMPLITUDE, REF_OMEGA = 0.5, np.pi  # crank reference q_d(t) = A (1 - cos w t), 0.5 Hz
RUN_SECONDS = 3.0
SAMPLE_TIMES = (0.25, 0.75, 1.25, 1.6, 2.1, 2.75)  # states for the constraint-force checks


def linkage_points() -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Joint centres A (crank pivot), B (crank-coupler), C (loop closure), D (rocker pivot) in
    plane coordinates (x, z), assembled with the crank at CRANK0 (upper branch)."""
    A, D = np.zeros(2), np.array([GROUND, 0.0])
    B = A + CRANK * np.array([np.cos(CRANK0), np.sin(CRANK0)])
    dist = np.linalg.norm(D - B)
    ex = (D - B) / dist
    along = (COUPLER**2 - ROCKER**2 + dist**2) / (2 * dist)
    C = B + along * ex + np.sqrt(COUPLER**2 - along**2) * np.array([-ex[1], ex[0]])
    return A, B, C, D


def fourbar_xml(joint_offset: float = 0.0, coupler_name: str = "coupler", by_sites: bool = False) -> str:
    """MJCF of the four-bar. `joint_offset` moves the coupler's body origin away from its hinge
    (joint `pos` != 0, the case where Pinocchio's own connect parsing misplaces the anchor);
    `by_sites` defines the connect by two sites instead of body1 + anchor. The mechanism itself
    is the same in every variant."""
    A, B, C, D = linkage_points()
    R = pin.utils.rotate("x", TILT)
    quat = "{} {} 0 0".format(np.cos(TILT / 2), np.sin(TILT / 2))

    def loc(p):  # plane point -> local coordinates of a body whose frame is the plane frame
        return f"{p[0]:.17g} 0 {p[1]:.17g}"

    def world(p):
        return " ".join(f"{x:.17g}" for x in R @ np.array([p[0], 0.0, p[1]]))

    def inertial(tip, mass, origin=np.zeros(2)):  # slender rod from `origin` to `tip`
        length = np.linalg.norm(tip - origin)
        i = mass * length**2 / 12 + 1e-4
        return f'<inertial pos="{loc((origin + tip) / 2)}" mass="{mass}" diaginertia="{i} {i} 1e-4"/>'

    o = np.array([joint_offset, joint_offset])
    solref = " ".join(map(str, LOOP_SOLREF))
    solimp = " ".join(map(str, LOOP_SOLIMP))
    if by_sites:
        connect = 'site1="loop_a" site2="loop_b"'
    else:
        connect = f'body1="{coupler_name}" body2="rocker" anchor="{loc(C - B - o)}"'
    # Pinocchio 4.1's MJCF parser reads only the first body under <worldbody> and drops the
    # placement of a jointless root body: one fixed "base" body at the origin carries everything.
    return f"""
<mujoco model="fourbar">
  <option timestep="{DT}" gravity="0 0 -9.81" jacobian="dense" integrator="Euler"/>
  <worldbody>
    <body name="base">
      <geom name="ground_link" type="capsule" size="0.01" contype="0" conaffinity="0"
            fromto="{world(A)} {world(D)}"/>
      <body name="crank" pos="{world(A)}" quat="{quat}">
        <joint name="crank_joint" type="hinge" axis="0 1 0"/>
        <geom type="capsule" size="0.01" contype="0" conaffinity="0" fromto="0 0 0 {loc(B - A)}" mass="0"/>
        {inertial(B - A, MASSES["crank"])}
        <body name="{coupler_name}" pos="{loc(B - A + o)}">
          <joint name="coupler_joint" type="hinge" axis="0 1 0" pos="{loc(-o)}"/>
          <geom type="capsule" size="0.01" contype="0" conaffinity="0"
                fromto="{loc(-o)} {loc(C - B - o)}" mass="0"/>
          <site name="loop_a" pos="{loc(C - B - o)}"/>
          {inertial(C - B - o, MASSES["coupler"], -o)}
        </body>
      </body>
      <body name="rocker" pos="{world(D)}" quat="{quat}">
        <joint name="rocker_joint" type="hinge" axis="0 1 0"/>
        <geom type="capsule" size="0.01" contype="0" conaffinity="0" fromto="0 0 0 {loc(C - D)}" mass="0"/>
        <site name="loop_b" pos="{loc(C - D)}"/>
        {inertial(C - D, MASSES["rocker"])}
      </body>
    </body>
  </worldbody>
  <equality>
    <connect name="loop" {connect} solref="{solref}" solimp="{solimp}"/>
  </equality>
  <actuator>
    <motor name="crank_motor" joint="crank_joint" gear="1" ctrllimited="true"
           ctrlrange="{-TORQUE_LIMIT[0]} {TORQUE_LIMIT[0]}"/>
  </actuator>
</mujoco>"""


def pinocchio_from_xml(xml: str) -> pin.Model:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "fourbar.xml"
        path.write_text(xml)
        return pin.buildModelFromMJCF(str(path))


@dataclass
class Rig:
    """The linkage in both engines. perm[k] is the Pinocchio velocity index of MuJoCo dof k."""

    mj: mujoco.MjModel
    md: mujoco.MjData
    model: pin.Model
    data: pin.Data
    loop: LoopClosure
    perm: np.ndarray
    crank: int  # Pinocchio velocity index of the crank
    passive: np.ndarray  # Pinocchio velocity indices of the passive joints
    B: np.ndarray = field(repr=False)

    def pin_state(self) -> tuple[np.ndarray, np.ndarray]:
        q, v = np.empty(self.model.nq), np.empty(self.model.nv)
        q[self.perm], v[self.perm] = self.md.qpos, self.md.qvel  # hinges only: qpos/qvel adr = dof
        return q, v

    def set_mj_state(self, q: np.ndarray, v: np.ndarray) -> None:
        self.md.qpos[:], self.md.qvel[:] = q[self.perm], v[self.perm]

    def update(self, q: np.ndarray, v: np.ndarray):
        """M, h and the loop rows of eq. (2) at (q, v), in the order LoopClosure.compute needs."""
        m, d = self.model, self.data
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T  # some Pinocchio versions fill only the upper triangle
        h = pin.nonLinearEffects(m, d, q, v).copy()
        pin.computeJointJacobians(m, d, q)
        pin.forwardKinematics(m, d, q, v, np.zeros(m.nv))
        pin.updateFramePlacements(m, d)
        J, drift = self.loop.compute(m, d)
        return M, h, J, drift

    def mj_loop_rows(self) -> np.ndarray:
        """Indices of MuJoCo's constraint rows of the connect equality (after mj_forward)."""
        rows = np.flatnonzero(
            (self.md.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (self.md.efc_id == 0)
        )
        assert len(rows) == 3
        return rows

    def mj_gap(self) -> np.ndarray:
        """Loop gap from MuJoCo's own body poses and anchors (eq_data), after kinematics."""
        m, d = self.mj, self.md
        assert m.eq_objtype[0] == mujoco.mjtObj.mjOBJ_BODY
        b1, b2 = m.eq_obj1id[0], m.eq_obj2id[0]
        p1 = d.xpos[b1] + d.xmat[b1].reshape(3, 3) @ m.eq_data[0, 0:3]
        p2 = d.xpos[b2] + d.xmat[b2].reshape(3, 3) @ m.eq_data[0, 3:6]
        return p1 - p2


def build_rig(**xml_kwargs) -> Rig:
    xml = fourbar_xml(**xml_kwargs)
    mj = mujoco.MjModel.from_xml_string(xml)
    model = pinocchio_from_xml(xml)
    loops = loop_closures_from_mujoco(mj, model)
    assert len(loops) == 1
    data = model.createData()
    assert mj.nq == mj.nv == model.nq == model.nv == 3
    names = [mj.joint(j).name for j in range(mj.njnt)]
    perm = np.empty(mj.nv, dtype=int)
    for j, name in enumerate(names):
        assert model.existJointName(name), name
        perm[mj.jnt_dofadr[j]] = model.joints[model.getJointId(name)].idx_v
    crank = int(perm[mj.jnt_dofadr[mj.joint("crank_joint").id]])
    B = np.zeros((model.nv, 1))
    B[crank, 0] = 1.0
    return Rig(
        mj,
        mujoco.MjData(mj),
        model,
        data,
        loops[0],
        perm,
        crank,
        np.setdiff1d(np.arange(model.nv), [crank]),
        B,
    )


def make_qp(qp_cls, B: np.ndarray, n_lambda: int = 3):
    """The project's QP for the linkage: nv = 3, one motor, λ = the loop force (no λ rows)."""
    qp = qp_cls(3, 1, n_lambda, 0, 0, B, TORQUE_LIMIT, GAMMA)
    # ProxSuite declares DUAL_INFEASIBLE when it sees a direction dx with ||H dx|| <= eps_dual_inf
    # ||dx|| (default 1e-4). With Γ = 1e-6 and the redundant loop rows, the first (cold,
    # preconditioned) solve is wrongly flagged, although H >= Γ > 0 rules dual infeasibility
    # out. The threshold is lowered here through the QP's public `settings`; with the default
    # the first two ticks of the closed-loop run fail.
    qp.settings.eps_dual_inf = 1e-12
    return qp


def crank_reference(t: float) -> tuple[float, float, float]:
    c, s = np.cos(REF_OMEGA * t), np.sin(REF_OMEGA * t)
    return REF_AMPLITUDE * (1 - c), REF_AMPLITUDE * REF_OMEGA * s, REF_AMPLITUDE * REF_OMEGA**2 * c


def crank_term(rig: Rig, q: np.ndarray, v: np.ndarray, t: float) -> TaskTerm:
    """Joint task on the crank with PD output dynamics, eq. (15)."""
    r, rd, rdd = crank_reference(t)
    target = -KP * (q[rig.crank] - r) - KD * (v[rig.crank] - rd) + rdd
    return TaskTerm(
        J=None, indices=np.array([rig.crank]), drift=np.zeros(1), target=np.array([target]), weight=1.0
    )


def assembled_state(rig: Rig, crank_angle: float, crank_rate: float) -> tuple[np.ndarray, np.ndarray]:
    """A state on the loop: passive joints solved (Newton) for n(q) = 0, velocity with J v = 0."""
    q, p = np.zeros(3), rig.passive
    q[rig.crank] = crank_angle
    for _ in range(30):
        _, _, J, _ = rig.update(q, np.zeros(3))
        gap = rig.loop.error(rig.data)
        if np.linalg.norm(gap) < 1e-14:
            break
        q[p] -= np.linalg.lstsq(J[:, p], gap, rcond=None)[0]
    assert np.linalg.norm(gap) < 1e-12
    v = np.zeros(3)
    v[rig.crank] = crank_rate
    v[p] = -np.linalg.lstsq(J[:, p], J[:, rig.crank] * crank_rate, rcond=None)[0]
    return q, v


NO_ROWS, NO_BOUNDS = np.zeros((0, 3)), np.zeros(0)
FORMULATIONS = {"full": InverseDynamicsQP, "reduced": ReducedInverseDynamicsQP}


@pytest.fixture(scope="module")
def rig() -> Rig:
    return build_rig()


# ---- model and loop-closure unit tests -------------------------------------------------------
def test_linkage_models_agree(rig):
    """Same joints (by name and order), mass matrix, bias forces and body poses in both engines."""
    mj, md, model, data = rig.mj, rig.md, rig.model, rig.data
    assert [mj.joint(j).name for j in range(mj.njnt)] == list(model.names)[1:]
    rng = np.random.default_rng(0)
    for _ in range(5):
        q, v = rng.uniform(-np.pi, np.pi, 3), rng.normal(size=3)
        rig.set_mj_state(q, v)
        mujoco.mj_forward(mj, md)
        Mmj = np.zeros((3, 3))
        mujoco.mj_fullM(mj, md, Mmj)
        M, h, _, _ = rig.update(q, v)
        np.testing.assert_allclose(M[np.ix_(rig.perm, rig.perm)], Mmj, atol=1e-12)
        np.testing.assert_allclose(h[rig.perm], md.qfrc_bias, atol=1e-12)
        for body in ("crank", "coupler", "rocker"):
            oMb = data.oMf[model.getFrameId(body, pin.FrameType.BODY)]
            np.testing.assert_allclose(oMb.translation, md.xpos[mj.body(body).id], atol=1e-12)
            np.testing.assert_allclose(oMb.rotation, md.xmat[mj.body(body).id].reshape(3, 3), atol=1e-12)


@pytest.mark.parametrize("joint_offset,by_sites", [(0.0, False), (0.05, False), (0.05, True)])
def test_loop_closure_matches_mujoco_constraint(joint_offset, by_sites):
    """One closure; anchors, gap, Jacobian (eq. 2) and drift agree with MuJoCo's connect rows."""
    r = build_rig(joint_offset=joint_offset, by_sites=by_sites)
    mj, md, loop = r.mj, r.md, r.loop
    assert (loop.body_a, loop.body_b) == ("coupler", "rocker")
    if by_sites:
        np.testing.assert_allclose(loop.anchor_a, mj.site("loop_a").pos, atol=1e-12)
        np.testing.assert_allclose(loop.anchor_b, mj.site("loop_b").pos, atol=1e-12)
    else:  # MuJoCo's compiler stores the body2 anchor it derived at qpos0 in eq_data[3:6]
        np.testing.assert_allclose(loop.anchor_a, mj.eq_data[0, 0:3], atol=1e-12)
        np.testing.assert_allclose(loop.anchor_b, mj.eq_data[0, 3:6], atol=1e-12)
    rng = np.random.default_rng(1)
    for k in range(6):
        q = np.zeros(3) if k == 0 else rng.uniform(-np.pi, np.pi, 3)
        v = rng.normal(size=3)
        r.set_mj_state(q, v)
        mujoco.mj_forward(mj, md)
        rows = r.mj_loop_rows()
        J_mj = md.efc_J.reshape(md.nefc, mj.nv)[rows]
        _, _, J, drift = r.update(q, v)
        np.testing.assert_allclose(J[:, r.perm], J_mj, atol=1e-9)
        np.testing.assert_allclose(loop.error(r.data), md.efc_pos[rows], atol=1e-12)
        if k == 0:  # assembled configuration: the loop is closed
            assert np.linalg.norm(loop.error(r.data)) < 1e-12
        # J̇ q̇ = d/dt (J(q) q̇) at q̈ = 0, by central differences of MuJoCo's own Jacobian
        eps = 1e-5
        Jpm = []
        for sgn in (1.0, -1.0):
            r.set_mj_state(q + sgn * eps * v, v)
            mujoco.mj_forward(mj, md)
            Jpm.append(md.efc_J.reshape(md.nefc, mj.nv)[r.mj_loop_rows()])
        np.testing.assert_allclose(drift, (Jpm[0] - Jpm[1]) @ v[r.perm] / (2 * eps), atol=1e-7)


def test_loop_closure_rejects_unknown_bodies():
    mj = mujoco.MjModel.from_xml_string(fourbar_xml())
    renamed = pinocchio_from_xml(fourbar_xml(coupler_name="link2"))  # same linkage, other body name
    with pytest.raises(ValueError, match="coupler"):
        loop_closures_from_mujoco(mj, renamed)
    with pytest.raises(ValueError, match="no_such_body"):
        LoopClosure(renamed, "bad", "no_such_body", np.zeros(3), "rocker", np.zeros(3))


def test_mujoco_soft_loop_law(rig):
    """MuJoCo's loop is soft and has no J̇q̇ term: with A = J M⁻¹ Jᵀ, its constraint force is
    f = -(A + R)⁻¹ (J M⁻¹ (τ - h) - a_ref), reproduced here from Pinocchio's M, h, J. This is why
    its acceleration differs from the rigid eq. (2)/(14) of the QP by a small, known amount."""
    mj, md = rig.mj, rig.md
    rng = np.random.default_rng(2)
    for _ in range(5):  # states near the loop (gaps of a few mm), with loop velocity errors
        q, v = rng.uniform(-0.02, 0.02, 3), rng.normal(size=3)
        rig.set_mj_state(q, v)
        md.ctrl[:] = rng.uniform(-5, 5)
        mujoco.mj_forward(mj, md)
        rows = rig.mj_loop_rows()
        M, h, J, drift = rig.update(q, v)
        tau = rig.B @ md.ctrl - h
        Minv = np.linalg.inv(M)
        A = J @ Minv @ J.T
        f = -np.linalg.solve(A + np.diag(md.efc_R[rows]), J @ Minv @ tau - md.efc_aref[rows])
        assert np.linalg.norm(md.efc_pos[rows]) > 1e-4  # a real gap, so a_ref matters
        np.testing.assert_allclose(f, md.efc_force[rows], rtol=0, atol=1e-9 * np.abs(f).max())
        qacc = Minv @ (tau + J.T @ f)
        np.testing.assert_allclose(qacc[rig.perm], md.qacc, rtol=0, atol=1e-9 * np.abs(qacc).max())


# ---- the QP with redundant loop rows -----------------------------------------------------------
@pytest.mark.parametrize("formulation", list(FORMULATIONS))
def test_qp_tolerates_redundant_loop_rows(rig, formulation):
    """3 loop rows of rank 2 (planar loop): the QP solves and gives the rigid-loop solution, the
    same as with the 2 independent rows or with the redundant row made exactly zero."""
    rng = np.random.default_rng(3)
    qps = {
        key: make_qp(FORMULATIONS[formulation], rig.B, n)
        for key, n in (("3 rows", 3), ("2 rows", 2), ("zero row", 3))
    }
    for k in range(5):  # cold solve at rest in the MJCF pose, then warm-started solves elsewhere
        q, v = (
            (np.zeros(3), np.zeros(3))
            if k == 0
            else assembled_state(rig, *rng.uniform([-1.0, -3.0], [1.5, 3.0]))
        )
        M, h, J, drift = rig.update(q, v)
        np.testing.assert_allclose(J @ v, 0.0, atol=1e-12)
        U, s, Vt = np.linalg.svd(J)
        assert s[1] > 0.05 and s[2] < 1e-12 * s[0]  # rank 2 ...
        assert np.min(np.linalg.norm(J, axis=1)) > 1e-2  # ... with no zero row
        term = crank_term(rig, q, v, 0.1 * k)
        Jz, dz = U.T @ J, U.T @ drift
        Jz[2], dz[2] = 0.0, 0.0
        sols = {
            "3 rows": qps["3 rows"].solve(M, h, J, drift, [term], NO_ROWS, NO_BOUNDS),
            "2 rows": qps["2 rows"].solve(
                M, h, (U.T @ J)[:2], (U.T @ drift)[:2], [term], np.zeros((0, 2)), NO_BOUNDS
            ),
            "zero row": qps["zero row"].solve(M, h, Jz, dz, [term], NO_ROWS, NO_BOUNDS),
        }
        assert all(s_.ok for s_ in sols.values()), {key: s_.status for key, s_ in sols.items()}
        # rigid solution: J q̈ = -J̇q̇ fixes q̈ up to the 1-D null space, the crank task fixes the rest
        n = Vt[2]
        qdd_p = -np.linalg.pinv(J) @ drift
        qdd_rigid = qdd_p + (term.target[0] - qdd_p[rig.crank]) / n[rig.crank] * n
        ref = sols["2 rows"]
        for key, sol in sols.items():
            np.testing.assert_allclose(sol.qdd, qdd_rigid, rtol=1e-5, atol=1e-6, err_msg=key)  # Γ = 1e-6 bias
            np.testing.assert_allclose(sol.qdd, ref.qdd, atol=1e-6, err_msg=key)
            np.testing.assert_allclose(sol.u, ref.u, atol=1e-6, err_msg=key)
        np.testing.assert_allclose(J.T @ sols["3 rows"].lam, (U.T @ J)[:2].T @ ref.lam, atol=1e-6)


# ---- closed loop in MuJoCo ---------------------------------------------------------------------
@dataclass
class Run:
    gaps: np.ndarray  # |loop gap| from MuJoCo's poses, every tick
    crank_error: np.ndarray  # q_crank - q_d, every tick
    max_drift: float  # max |J̇q̇| seen by the controller
    failures: int
    samples: list[dict]


@pytest.fixture(scope="module", params=list(FORMULATIONS))
def run(request) -> Run:
    """Track the crank reference for RUN_SECONDS with the QP in the loop, torques applied in MuJoCo.

    Each tick: state -> Pinocchio M, h, loop J, drift -> QP -> ctrl -> mj_forward (qacc, constraint
    force and poses for this state and torque) -> mj_Euler, which together are mj_step.
    """
    r = build_rig()
    qp = make_qp(FORMULATIONS[request.param], r.B)
    mj, md = r.mj, r.md
    mujoco.mj_resetData(mj, md)
    n = int(round(RUN_SECONDS / DT))
    sample_ticks = {int(round(t / DT)) for t in SAMPLE_TIMES}
    gaps, errs, failures, max_drift, samples = np.empty(n), np.empty(n), 0, 0.0, []
    for k in range(n):
        t = k * DT
        q, v = r.pin_state()
        M, h, J, drift = r.update(q, v)
        term = crank_term(r, q, v, t)
        sol = qp.solve(M, h, J, drift, [term], NO_ROWS, NO_BOUNDS)
        failures += not sol.ok
        md.ctrl[:] = sol.u if sol.ok else 0.0
        mujoco.mj_forward(mj, md)
        gaps[k] = np.linalg.norm(r.mj_gap())
        errs[k] = q[r.crank] - crank_reference(t)[0]
        max_drift = max(max_drift, float(np.linalg.norm(drift)))
        if k in sample_ticks:
            rows = r.mj_loop_rows()
            samples.append(
                dict(
                    t=t,
                    q=q,
                    v=v,
                    M=M,
                    h=h,
                    J=J,
                    drift=drift,
                    sol=sol,
                    term=term,
                    pin_gap=r.loop.error(r.data).copy(),
                    mj_gap=r.mj_gap(),
                    qacc=md.qacc[np.argsort(r.perm)].copy(),  # MuJoCo dofs -> Pinocchio order
                    efc_force=md.efc_force[rows].copy(),
                    qfrc_constraint=md.qfrc_constraint[np.argsort(r.perm)].copy(),
                )
            )
        mujoco.mj_Euler(mj, md)
    return Run(gaps, errs, max_drift, failures, samples)


def test_four_bar_closed_loop_in_mujoco(run):
    """The QP drives the crank through its reference while MuJoCo's loop stays closed."""
    assert run.failures == 0
    # MuJoCo's soft loop settles where its spring (stiffness k = 1/(dmax tc)^2 = 2.5e5 s^-2)
    # balances the centripetal drift J̇q̇ that MuJoCo's loop law omits: |gap| ~ |J̇q̇| / k
    # (about 1 µm here). Allow twice that estimate, and never more than 10 µm.
    k_loop = 1.0 / (LOOP_SOLIMP[1] * LOOP_SOLREF[0]) ** 2
    assert run.max_drift > 0.1  # the linkage really moved
    assert run.gaps.max() < 2 * run.max_drift / k_loop
    assert run.gaps.max() < 1e-5
    # Tracking: PD output dynamics (kp 400, kd 40) at 1 kHz with a one-tick input lag and a
    # semi-implicit Euler integrator; measured RMSE 1.6e-4 rad, max 2.4e-4 rad over a 1 rad stroke.
    rmse = float(np.sqrt(np.mean(run.crank_error**2)))
    assert rmse < 5e-4
    assert np.abs(run.crank_error).max() < 1e-3
    for s in run.samples:  # LoopClosure.error sees the same gap as MuJoCo
        np.testing.assert_allclose(s["pin_gap"], s["mj_gap"], atol=1e-12)


def test_constraint_force_matches_passive_joint_relation(run, rig):
    """The QP's loop force λ is what relates the crank torque to the passive joints (Fig. 3)."""
    assert len(run.samples) == len(SAMPLE_TIMES)
    for s in run.samples:
        M, h, J, drift, sol = s["M"], s["h"], s["J"], s["drift"], s["sol"]
        assert sol.ok
        lhs = M @ sol.qdd + h
        JTl = J.T @ sol.lam
        # (a) dynamics (1)/(13) and the loop acceleration (2)/(14) hold for the QP solution
        np.testing.assert_allclose(lhs, rig.B @ sol.u + JTl, atol=1e-6)
        np.testing.assert_allclose(J @ sol.qdd, -drift, atol=1e-6)
        # (b) passive joints carry no motor: their torques come from the loop force alone ...
        np.testing.assert_allclose(lhs[rig.passive], JTl[rig.passive], atol=1e-6)
        assert np.abs(JTl[rig.passive]).min() > 0.1  # ... and they are not trivially zero
        # ... and the loop maps them onto the crank: along the loop's single free motion n
        # (J n = 0), the loop force does no work, so n·(M q̈ + h) = n_crank u.
        n = np.linalg.svd(J)[2][2]
        np.testing.assert_allclose(n @ lhs, n[rig.crank] * sol.u[0], atol=1e-6)
        # the task is met: with one free motion the crank acceleration is the PD target
        np.testing.assert_allclose(sol.qdd[rig.crank], s["term"].target[0], atol=1e-4)
        # (c) MuJoCo's acceleration for the same torque. Both satisfy M q̈ + h = B u + Jᵀ(force)
        # with the same J, so Δ = q̈_mj - q̈_qp = M⁻¹Jᵀ A⁺ e exactly, with e = J q̈_mj + J̇q̇ the
        # acceleration of MuJoCo's soft loop gap (zero for the rigid loop of eq. 2) ...
        delta = s["qacc"] - sol.qdd
        e = J @ s["qacc"] + drift
        Minv = np.linalg.inv(M)
        np.testing.assert_allclose(
            delta, Minv @ J.T @ np.linalg.pinv(J @ Minv @ J.T) @ e, atol=1e-6
        )  # QP tolerance
        # ... and that gap acceleration is small: the soft loop tracks within 1 % of the drift the
        # rigid loop compensates (measured: |e| <= 1e-3 m/s², |J̇q̇| up to 0.3 m/s²), which keeps
        # the mismatch at the 1e-3 rad/s² level on accelerations of several rad/s².
        assert np.linalg.norm(e) < 0.01 * run.max_drift
        assert np.abs(delta).max() < 1e-2
        # the loop force itself, in MuJoCo's frame (world) and sign (on body1 = coupler): MuJoCo's
        # soft solution differs by its regularization R = 1e-4 and the gap acceleration above.
        np.testing.assert_allclose(s["qfrc_constraint"], JTl, rtol=0, atol=1e-3 * np.abs(JTl).max())
        np.testing.assert_allclose(s["efc_force"], sol.lam, rtol=0, atol=1e-3 * np.abs(sol.lam).max())
