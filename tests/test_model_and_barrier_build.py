"""The model and the barrier build: the mass-matrix view check, joint-limit barrier indices, one
relative degree per barrier type."""

from types import SimpleNamespace
from typing import Union, get_args, get_origin

import numpy as np
import pinocchio as pin
import pytest

from safewbc.barrier_specs import (
    BARRIER_TYPES,
    AngularMomentumSpec,
    BarrierSpec,
    ComHeightSpec,
    FrameDistanceSpec,
    FramePositionSpec,
    JointLimitsSpec,
    SelfCollisionSpec,
    SwingClearanceSpec,
    TorsoTiltSpec,
)
from safewbc.control.barriers import (
    BarrierConfigError,
    ComHeightBarrier,
    JointLimitBarrier,
    build_barriers,
)
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel


@pytest.fixture(scope="module")
def g1():
    return RobotModel(load_description("g1"))


def random_state(robot, rng):
    q = pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq))
    q[:3] = rng.uniform(-1, 1, 3)
    return q, rng.normal(size=robot.nv)


def crba_mass_matrix(model, q):
    M = pin.crba(model, model.createData(), q).copy()
    return np.triu(M) + np.triu(M, 1).T  # versions whose crba fills only the upper triangle


# --- 2. the mass matrix ----------------------------------------------------------------------


def test_mass_matrix_equals_crba_after_update(g1):
    rng = np.random.default_rng(7)
    for _ in range(3):
        q, v = random_state(g1, rng)
        g1.update(q, v)
        assert np.allclose(g1.M, crba_mass_matrix(g1.model, q), rtol=0, atol=1e-10)
        assert np.allclose(g1.M, g1.M.T, rtol=0, atol=0)


def test_view_flag_tests_whether_data_M_is_pinocchios_buffer(g1):
    """`_M_is_view` holds exactly when an array taken from data.M follows a later crba."""
    d = g1.model.createData()
    held = d.M
    q, _ = random_state(g1, np.random.default_rng(1))
    pin.crba(g1.model, d, q)
    follows = np.shares_memory(held, d.M) and np.array_equal(held, d.M) and np.any(held != 0)
    assert g1._M_is_view == (g1._symmetric_M and follows)
    if g1._M_is_view:
        assert np.shares_memory(g1.M, g1.data.M)


def test_copy_path_gives_the_same_mass_matrix(g1_desc):
    robot = RobotModel(g1_desc)
    robot._M_is_view = False  # the path of bindings that return a copy of data.M
    robot.M = np.zeros((robot.nv, robot.nv))
    rng = np.random.default_rng(11)
    for _ in range(2):
        q, v = random_state(robot, rng)
        robot.update(q, v)
        assert not np.shares_memory(robot.M, robot.data.M)
        assert np.allclose(robot.M, crba_mass_matrix(robot.model, q), rtol=0, atol=1e-10)


# --- 3. joint-limit barriers ------------------------------------------------------------------


def test_joint_limit_barriers_on_g1(g1):
    margin = 0.03
    built = build_barriers([JointLimitsSpec(name="jl", margin=margin)], g1)
    assert len(built) == 2 * len(g1.desc.actuated_joints)
    q, v = random_state(g1, np.random.default_rng(5))
    g1.update(q, v)
    for _, b in built:
        _, joint, side = b.name.split("/")
        jm = g1.model.joints[g1.model.getJointId(joint)]
        iq, iv = jm.idx_q, jm.idx_v
        if side == "upper":
            limit, s = g1.model.upperPositionLimit[iq] - margin, -1.0
        else:
            limit, s = g1.model.lowerPositionLimit[iq] + margin, 1.0
        st = b.evaluate(g1)
        assert st.eta[0] == pytest.approx(s * (q[iq] - limit), abs=1e-15)
        assert st.eta[1] == pytest.approx(s * v[iv], abs=1e-15)
        assert st.F == 0.0
        unit = np.zeros(g1.nv)
        unit[iv] = s
        assert np.array_equal(st.G, unit)


def test_joint_limit_errors_on_g1(g1):
    with pytest.raises(BarrierConfigError, match=r"'jl'.*'root_joint'.*nq = 7, nv = 6.*1-dof"):
        build_barriers([JointLimitsSpec(name="jl", joints=["root_joint"])], g1)
    with pytest.raises(BarrierConfigError, match=r"'jl'.*unknown joint 'universe'"):
        build_barriers([JointLimitsSpec(name="jl", joints=["universe"])], g1)
    with pytest.raises(BarrierConfigError, match=r"'jl/x/upper'.*unknown joint 'x'"):
        JointLimitBarrier("jl/x/upper", g1, "x", 0.0, upper=True)


@pytest.fixture(scope="module")
def toy():
    """Free flyer -> spherical "ball" -> revolute "hinge": the hinge has idx_q = 11, idx_v = 9."""
    m = pin.Model()
    inertia = pin.Inertia.FromBox(1.0, 0.1, 0.1, 0.1)
    j = m.addJoint(0, pin.JointModelFreeFlyer(), pin.SE3.Identity(), "root")
    m.appendBodyToJoint(j, inertia, pin.SE3.Identity())
    j = m.addJoint(j, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    m.appendBodyToJoint(j, inertia, pin.SE3.Identity())
    j = m.addJoint(
        j, pin.JointModelRY(), pin.SE3.Identity(), "hinge", np.zeros(1), np.zeros(1), -np.ones(1), np.ones(1)
    )
    m.appendBodyToJoint(j, inertia, pin.SE3.Identity())
    return SimpleNamespace(model=m, nv=m.nv, desc=SimpleNamespace(name="toy"))


def test_joint_limit_uses_the_models_indices(toy):
    hinge = toy.model.joints[toy.model.getJointId("hinge")]
    assert (hinge.idx_q, hinge.idx_v) == (11, 9)
    toy.q = np.arange(toy.model.nq, dtype=float)
    toy.v = -np.arange(toy.model.nv, dtype=float)
    (_, upper), (_, lower) = build_barriers([JointLimitsSpec(name="jl", joints=["hinge"], margin=0.0)], toy)
    st = upper.evaluate(toy)
    assert np.allclose(st.eta, [1.0 - 11.0, 9.0])
    assert np.flatnonzero(st.G).tolist() == [9] and st.G[9] == -1.0
    st = lower.evaluate(toy)
    assert np.allclose(st.eta, [11.0 + 1.0, -9.0])
    assert np.flatnonzero(st.G).tolist() == [9] and st.G[9] == 1.0


def test_joint_limit_rejects_a_spherical_joint(toy):
    with pytest.raises(BarrierConfigError, match=r"'jl'.*'ball'.*toy.*Spherical.*nq = 4, nv = 3.*1-dof"):
        build_barriers([JointLimitsSpec(name="jl", joints=["ball"])], toy)
    with pytest.raises(BarrierConfigError, match=r"'b'.*'root'.*FreeFlyer.*nq = 7, nv = 6"):
        JointLimitBarrier("b", toy, "root", 0.0, upper=False)


# --- 4. one relative degree -------------------------------------------------------------------

ONE_OF_EACH = [
    FramePositionSpec(name="fp", frame="left_rubber_hand", relative_to="torso_link", axis="z", max=0.1),
    FramePositionSpec(name="fp_world", frame="right_rubber_hand", axis="x", min=-0.5),
    FrameDistanceSpec(name="fd", frame="left_sole", from_frame="right_sole", axis="y", min=0.05),
    SwingClearanceSpec(name="sc", min=0.05),
    ComHeightSpec(name="com", min=0.3),
    TorsoTiltSpec(name="tilt", max_tilt=1.0),
    JointLimitsSpec(name="jl", joints=["left_knee_joint"]),
    AngularMomentumSpec(name="am", max_norm=5.0),
    SelfCollisionSpec(
        name="sc_hands", frame_a="left_rubber_hand", frame_b="right_rubber_hand", radius_a=0.04, radius_b=0.04
    ),
]


def test_examples_cover_every_spec_type():
    union = get_args(BarrierSpec)[0]
    assert get_origin(union) is Union
    spec_classes = set(get_args(union))
    assert {type(s) for s in ONE_OF_EACH} == spec_classes
    assert {s.type for s in ONE_OF_EACH} == set(BARRIER_TYPES)


@pytest.mark.parametrize("spec", ONE_OF_EACH, ids=lambda s: s.type + ":" + s.name)
def test_spec_relative_degree_agrees_with_its_barrier(g1, spec):
    g1.update(g1.standing_configuration(), np.zeros(g1.nv))
    built = build_barriers([spec], g1)
    assert built
    for s, b in built:
        assert s is spec
        assert type(spec).relative_degree == b.relative_degree == len(spec.default_poles())
        assert len(b.evaluate(g1).eta) == b.relative_degree


def test_build_barriers_rejects_a_disagreeing_relative_degree(g1, monkeypatch):
    monkeypatch.setattr(ComHeightBarrier, "relative_degree", 1)
    with pytest.raises(
        BarrierConfigError, match=r"'com'.*'com_height'.*relative degree 2.*ComHeightBarrier.*1"
    ):
        build_barriers([ComHeightSpec(name="com", min=0.3)], g1)
