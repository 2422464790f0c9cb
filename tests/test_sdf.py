"""SDF to a URDF tree and loop closures (`robot/sdf.py`): Cassie's legs opened at their four ball
joints, checked against the SDF's own numbers through Pinocchio's forward kinematics."""

import math
import xml.etree.ElementTree as ET

import numpy as np
import pinocchio as pin
import pytest

from safewbc.robot.loader import _share_dir
from safewbc.robot.sdf import SdfError, _pose, sdf_to_tree

CASSIE = _share_dir() / "example-robot-data" / "robots" / "cassie_description" / "robots" / "cassie_v2.sdf"
CUT = [f"{side}-{j}" for side in ("left", "right") for j in ("pitch-rod-joint", "plantar-foot-joint")]


def _model(urdf: str):
    m = pin.buildModelFromXML(urdf, pin.JointModelFreeFlyer())
    return m, m.createData()


@pytest.fixture(scope="module")
def cassie():
    if not CASSIE.exists():
        pytest.skip(f"example-robot-data's Cassie is not installed ({CASSIE})")
    text = CASSIE.read_text()
    return text, sdf_to_tree(text, CUT)


def test_cassie_opens_into_a_tree_of_22_revolute_joints_and_four_loops(cassie):
    text, tree = cassie
    m, d = _model(tree.urdf)
    assert tree.root == "pelvis" and len(tree.tree_joints) == 22 and m.nv == 6 + 22
    kinds = {m.joints[i].shortname() for i in range(2, m.njoints)}
    assert kinds <= {"JointModelRX", "JointModelRY", "JointModelRZ", "JointModelRevoluteUnaligned"}, kinds
    assert m.nq == m.nv + 1  # one coordinate per joint (springs without limits get one turn)
    assert [lc.name for lc in tree.loop_closures] == CUT
    sdf = ET.fromstring(text).find("model")
    masses = {ln.get("name"): float(ln.findtext("inertial/mass")) for ln in sdf.findall("link")}
    assert sum(i.mass for i in m.inertias) == pytest.approx(sum(masses.values()), abs=1e-9)
    # the loops join the links the SDF says, and their two anchors meet where the SDF has the joint
    joints = {j.get("name"): j for j in sdf.findall("joint")}
    q = pin.neutral(m)
    pin.forwardKinematics(m, d, q)
    pin.updateFramePlacements(m, d)
    for lc in tree.loop_closures:
        assert (lc.body_a, lc.body_b) == (
            joints[lc.name].findtext("parent"),
            joints[lc.name].findtext("child"),
        )
        a = d.oMf[m.getFrameId(lc.body_a)].act(np.array(lc.anchor_a))
        b = d.oMf[m.getFrameId(lc.body_b)].act(np.array(lc.anchor_b))
        child_pose = _pose(sdf.find(f"link[@name='{lc.body_b}']/pose"), "")
        root = _pose(sdf.find("link[@name='pelvis']/pose"), "")  # the free flyer at identity
        where = np.linalg.inv(root) @ child_pose @ _pose(joints[lc.name].find("pose"), "")
        assert np.linalg.norm(a - b) < 1e-9 and np.linalg.norm(a - where[:3, 3]) < 1e-9


def test_every_links_centre_of_mass_is_where_the_sdf_puts_it(cassie):
    """At the SDF's configuration (all joints zero), Pinocchio's world CoM of each link equals
    the SDF's link pose composed with its inertial pose (the frames' conversion, end to end)."""
    text, tree = cassie
    m, d = _model(tree.urdf)
    pin.forwardKinematics(m, d, pin.neutral(m))
    pin.updateFramePlacements(m, d)
    sdf = ET.fromstring(text).find("model")
    root = _pose(sdf.find("link[@name='pelvis']/pose"), "")  # the free flyer at identity: the root's frame
    checked = 0
    for ln in sdf.findall("link"):
        name = ln.get("name")
        X = np.linalg.inv(root) @ _pose(ln.find("pose"), "") @ _pose(ln.find("inertial/pose"), "")
        link_com = d.oMf[m.getFrameId(name)].act(_link_com(tree.urdf, name))
        assert np.linalg.norm(link_com - X[:3, 3]) < 1e-9, name
        checked += 1
    assert checked == 23


def _link_com(urdf: str, link: str) -> np.ndarray:
    el = ET.fromstring(urdf).find(f"link[@name='{link}']/inertial/origin")
    return np.array([float(x) for x in el.get("xyz").split()])


TWO_LINKS = """<sdf version="1.6"><model name="m">
  <link name="base"><pose>0 0 1 0 0 0.3</pose>
    <inertial><mass>2</mass><inertia><ixx>1</ixx><iyy>1</iyy><izz>1</izz></inertia></inertial></link>
  <link name="arm"><pose>0.2 0 1 0.1 0.2 0.3</pose>
    <inertial><pose>0.1 0 0 0 0 0</pose><mass>1</mass>
      <inertia><ixx>1</ixx><iyy>1</iyy><izz>1</izz></inertia></inertial></link>
  <joint name="hinge" type="revolute"><pose>0.05 0 0 0 0 0</pose><parent>base</parent><child>arm</child>
    <axis><xyz>{axis}</xyz>{model_frame}<limit><lower>-1</lower><upper>1</upper></limit></axis></joint>
</model></sdf>"""


@pytest.mark.parametrize("model_frame", [False, True])
def test_a_joint_turns_its_child_about_its_axis(model_frame):
    """The child's SDF frame at joint angle θ is X_J Rot(a, θ) X_J⁻¹ X_C, with the axis a in the
    joint frame (or, with use_parent_model_frame, given in the model frame)."""
    axis = np.array([1.0, 0.0, 0.0]) if model_frame else np.array([0.0, 1.0, 0.0])
    flag = "<use_parent_model_frame>true</use_parent_model_frame>" if model_frame else ""
    text = TWO_LINKS.format(axis=" ".join(map(str, axis)), model_frame=flag)
    tree = sdf_to_tree(text, [])
    m, d = _model(tree.urdf)
    sdf = ET.fromstring(text).find("model")
    X_C = _pose(sdf.find("link[@name='arm']/pose"), "")
    X_J = X_C @ _pose(sdf.find("joint/pose"), "")
    a_model = axis if model_frame else X_J[:3, :3] @ axis
    theta = 0.7
    q = pin.neutral(m)
    q[7] = theta
    pin.forwardKinematics(m, d, q)
    pin.updateFramePlacements(m, d)
    base = _pose(sdf.find("link[@name='base']/pose"), "")
    # the floating base sits at the identity: the model's frames are relative to the base's
    to_world = np.eye(4)
    to_world[:3, :3], to_world[:3, 3] = base[:3, :3].T, -base[:3, :3].T @ base[:3, 3]
    R = np.eye(4)
    R[:3, :3] = pin.exp3(a_model * theta)
    Rj = np.eye(4)
    Rj[:3, :3], Rj[:3, 3] = R[:3, :3], X_J[:3, 3] - R[:3, :3] @ X_J[:3, 3]
    expected = to_world @ Rj @ X_C  # the arm's SDF frame, turned about the joint
    oMj = d.oMf[m.getFrameId("arm")].homogeneous
    got = oMj @ (np.linalg.inv(X_J) @ X_C)  # URDF frame (at the joint) -> the SDF link frame
    assert np.allclose(got, expected, atol=1e-9)
    assert math.isclose(m.lowerPositionLimit[7], -1.0) and math.isclose(m.upperPositionLimit[7], 1.0)


def test_what_it_cannot_convert_is_refused_by_name(cassie):
    text, _ = cassie
    with pytest.raises(SdfError, match=r"cut joints \['knee'\] are not joints"):
        sdf_to_tree(text, ["knee"])
    with pytest.raises(SdfError, match="left-pitch-rod-joint.*not revolute/prismatic/fixed"):
        sdf_to_tree(text, CUT[1:])
    ball_as_hinge = text.replace(
        'name="left-pitch-rod-joint" type="ball"', 'name="left-pitch-rod-joint" type="revolute"'
    )
    with pytest.raises(SdfError, match="link 'left-hip-pitch' has two parent joints"):
        sdf_to_tree(ball_as_hinge, CUT[1:])
    framed = TWO_LINKS.format(axis="0 1 0", model_frame="").replace("<pose>0.05", '<pose frame="base">0.05')
    with pytest.raises(SdfError, match="joint 'hinge': a pose in frame 'base' is not supported"):
        sdf_to_tree(framed, [])
    with pytest.raises(SdfError, match="not an SDF document"):
        sdf_to_tree("<robot/>", [])
    no_mass = TWO_LINKS.format(axis="0 1 0", model_frame="").replace("<mass>1</mass>", "")
    with pytest.raises(SdfError, match="link 'arm': its <inertial> needs <mass>"):
        sdf_to_tree(no_mass, [])


def test_sdf_poses_read_roll_pitch_yaw_as_urdf_does():
    """SDF's roll pitch yaw are URDF's (fixed axes x, y, z: R = Rz Ry Rx), here checked against
    Pinocchio's own rpy; every frame in the tests above is built on this."""
    rng = np.random.default_rng(0)
    for _ in range(5):
        xyz, rpy = rng.normal(size=3), rng.uniform(-3, 3, size=3)
        el = ET.fromstring(f"<pose>{' '.join(map(str, [*xyz, *rpy]))}</pose>")
        T = _pose(el, "")
        assert np.allclose(T[:3, :3], pin.rpy.rpyToMatrix(*rpy), atol=1e-12) and np.allclose(T[:3, 3], xyz)


def _hanging_cassie(tree, dense_jacobian: bool = False):
    """MuJoCo's model of the opened tree, the pelvis fixed (no free joint), the loops as the
    loader's <connect>s, no collisions: legs hanging under gravity."""
    import mujoco

    from safewbc.robot.loader import add_loop_closures

    ext = '<mujoco><compiler fusestatic="false" strippath="false" discardvisual="true"/></mujoco>'
    spec = mujoco.MjSpec.from_string(tree.urdf.replace("</robot>", ext + "</robot>", 1))
    spec.option.timestep = 1e-3
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    if dense_jacobian:
        spec.option.jacobian = mujoco.mjtJacobian.mjJAC_DENSE
    add_loop_closures(spec, tree.loop_closures, "cassie")
    for g in spec.geoms:
        g.contype = g.conaffinity = 0
    return spec.compile()


def test_cassies_loops_hold_in_mujoco(cassie):
    """The tree in MuJoCo with the loop closures as <connect> equalities (the loader's, as for the
    four-bar): the legs hanging from a fixed pelvis under gravity for 1 s (no motors, no springs
    yet: they swing) keep every loop closed to well within 1 mm."""
    import mujoco

    _, tree = cassie
    m = _hanging_cassie(tree)
    d = mujoco.MjData(m)
    assert m.neq == 4 and m.nv == 22
    sites = [
        [mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, f"{lc.name}_{t}") for t in "ab"]
        for lc in tree.loop_closures
    ]
    worst, moved = 0.0, 0.0
    for _ in range(1000):
        mujoco.mj_step(m, d)
        mujoco.mj_kinematics(m, d)
        worst = max(worst, max(np.linalg.norm(d.site_xpos[a] - d.site_xpos[b]) for a, b in sites))
        moved = max(moved, float(np.abs(d.qpos).max()))
    assert moved > 0.05  # the legs did swing: the loops were loaded
    assert worst < 1e-3, worst


def test_cassies_closed_chain_rows_are_mujocos_constraint_jacobian(cassie):
    """At a state MuJoCo's dynamics reached (legs hanging 0.3 s), the controller's loop rows
    (`closed_chain.LoopClosure`, eq. 2) on the Pinocchio tree equal MuJoCo's Jacobian of the
    same <connect> equalities, column for column by joint name (fixed pelvis)."""
    import mujoco

    from safewbc.robot.closed_chain import LoopClosure

    _, tree = cassie
    mj = _hanging_cassie(tree, dense_jacobian=True)
    d = mujoco.MjData(mj)
    for _ in range(300):
        mujoco.mj_step(mj, d)
    mujoco.mj_forward(mj, d)
    pm = pin.buildModelFromXML(tree.urdf)  # the same tree, fixed at the pelvis
    loops = [
        LoopClosure(pm, lc.name, lc.body_a, lc.anchor_a, lc.body_b, lc.anchor_b) for lc in tree.loop_closures
    ]
    pd = pm.createData()
    q, v = np.zeros(pm.nq), np.zeros(pm.nv)
    col = np.empty(pm.nv, int)  # MuJoCo's dof of each Pinocchio velocity coordinate
    for jid in range(1, pm.njoints):
        mj_j = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_JOINT, pm.names[jid])
        q[pm.joints[jid].idx_q] = d.qpos[mj.jnt_qposadr[mj_j]]
        v[pm.joints[jid].idx_v] = d.qvel[mj.jnt_dofadr[mj_j]]
        col[pm.joints[jid].idx_v] = mj.jnt_dofadr[mj_j]
    pin.computeJointJacobians(pm, pd, q)
    pin.forwardKinematics(pm, pd, q, v, np.zeros(pm.nv))
    pin.updateFramePlacements(pm, pd)
    efc_J = d.efc_J.reshape(d.nefc, mj.nv)
    for k, loop in enumerate(loops):
        rows = np.flatnonzero((d.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY) & (d.efc_id == k))
        assert len(rows) == 3
        J, _ = loop.compute(pm, pd)
        assert np.allclose(J, efc_J[rows][:, col], atol=1e-9), loop.name
        assert np.linalg.norm(loop.error(pd)) < 1e-3  # the state is one MuJoCo keeps closed
    assert np.abs(q).max() > 0.05  # not the trivial configuration


CASSIE_YAML = """
name: cassie_test
sdf:
  path: robots/cassie_description/robots/cassie_v2.sdf
  cut: [left-pitch-rod-joint, left-plantar-foot-joint, right-pitch-rod-joint, right-plantar-foot-joint]
  efforts: {{{efforts}}}
base_link: pelvis
actuated_joints: [{joints}]
contacts:
  - name: left_sole
    parent_link: left-foot
    offset: [0, 0, 0]
    sole: {{x_min: -0.05, x_max: 0.05, y_min: -0.01, y_max: 0.01}}
  - name: right_sole
    parent_link: right-foot
    offset: [0, 0, 0]
    sole: {{x_min: -0.05, x_max: 0.05, y_min: -0.01, y_max: 0.01}}
torso_frame: pelvis
"""
# Menagerie's agility_cassie: gear x ctrlrange at the joint (hip roll, yaw 25 x 4.5; hip pitch,
# knee 16 x 12.2; foot 50 x 0.9)
EFFORTS = {"roll-op": 112.5, "yaw-op": 112.5, "pitch-op": 195.2, "knee-op": 195.2, "foot-op": 45.0}


def _cassie_description(tmp_path, **override):
    from safewbc.robot.description import load_description

    joints = [f"{side}-{j}" for side in ("left", "right") for j in EFFORTS]
    efforts = {f"{side}-{j}": e for side in ("left", "right") for j, e in EFFORTS.items()} | override
    text = CASSIE_YAML.format(
        efforts=", ".join(f"{k}: {v}" for k, v in efforts.items()), joints=", ".join(joints)
    )
    path = tmp_path / "cassie_test.yaml"
    path.write_text(text)
    return load_description(path), joints, efforts


def test_a_description_gives_its_robot_as_sdf_with_its_loops(cassie, tmp_path):
    """`sdf:` in a description: the controller's model and the simulator's are built from the
    opened tree, both with the four loops, the motors' limits from `sdf.efforts`."""
    from safewbc.robot.loader import build_mujoco
    from safewbc.robot.model import RobotModel

    desc, joints, efforts = _cassie_description(tmp_path)
    robot = RobotModel(desc)
    assert (robot.nv, robot.nu, len(robot.loops)) == (28, 10, 4)
    assert robot.torque_limit.tolist() == [efforts[j] for j in joints]
    mj = build_mujoco(desc)
    assert (mj.nq, mj.nu, mj.neq) == (7 + 22, 10, 4)
    assert mj.actuator_ctrlrange[:, 1].tolist() == [efforts[j] for j in joints]


def test_an_sdf_description_that_does_not_fit_is_refused(cassie, tmp_path):
    from pydantic import ValidationError

    from safewbc.robot.description import DescriptionError, RobotDescription
    from safewbc.robot.model import RobotModel

    desc, _, _ = _cassie_description(tmp_path, **{"left-shin-tarsus-joint-x": 1.0})
    with pytest.raises(DescriptionError, match=r"efforts name joints .*left-shin-tarsus-joint-x"):
        RobotModel(desc)
    with pytest.raises(ValidationError, match="exactly one of urdf and sdf"):
        RobotDescription.model_validate(desc.model_dump() | {"urdf": {"path": "x.urdf"}})


def test_the_standing_configuration_closes_the_loops_with_the_passive_joints(cassie, tmp_path):
    """A nominal posture that bends the knees opens Cassie's loops; the standing configuration
    closes them again by the passive joints only (actuated joints as given), as MuJoCo sees it."""
    from safewbc.robot.description import RobotDescription
    from safewbc.robot.loader import build_mujoco
    from safewbc.robot.model import RobotModel

    desc, joints, _ = _cassie_description(tmp_path)
    posture = {"left-knee-op": -0.4, "right-knee-op": -0.4, "left-pitch-op": 0.3, "right-pitch-op": 0.3}
    desc = RobotDescription.model_validate(desc.model_dump() | {"nominal_posture": posture})
    robot = RobotModel(desc)
    q_open = pin.neutral(robot.model)
    for j, val in posture.items():
        q_open[robot.joint_q_indices([j])[0]] = val
    pin.framesForwardKinematics(robot.model, robot.data, q_open)
    opened = max(np.linalg.norm(lp.error(robot.data)) for lp in robot.loops)
    q = robot.standing_configuration()
    pin.framesForwardKinematics(robot.model, robot.data, q)
    closed = max(np.linalg.norm(lp.error(robot.data)) for lp in robot.loops)
    assert opened > 0.01 and closed < 1e-8
    act = robot.joint_q_indices(joints)
    assert np.allclose(q[act], q_open[act], atol=0)  # the actuated joints as the posture gives them
    # MuJoCo, handed the same configuration, finds its <connect>s satisfied
    import mujoco

    from safewbc.sim.mujoco_sim import StateMap

    mj = build_mujoco(desc)
    data = mujoco.MjData(mj)
    data.qpos[:] = StateMap(robot.model, mj, desc.actuated_joints).qpos_from_q(q)
    mujoco.mj_forward(mj, data)
    eq_rows = data.efc_type == mujoco.mjtConstraint.mjCNSTR_EQUALITY
    assert np.abs(data.efc_pos[eq_rows]).max() < 1e-8
    with pytest.raises(
        ValueError, match=r"cannot close its loops from this posture \(residual .* after 1 steps"
    ):
        robot.close_loops(q_open, max_iter=1)  # one step does not close a 1 cm opening


def test_a_turned_contact_frame_is_the_same_in_both_models(cassie, tmp_path):
    """A contact's `rpy` turns its frame on the link (Cassie's foot axes are not the sole's): the
    controller's frame and the simulator's site agree at the standing configuration."""
    import mujoco

    from safewbc.robot.description import RobotDescription
    from safewbc.robot.loader import build_mujoco
    from safewbc.robot.model import RobotModel
    from safewbc.sim.mujoco_sim import StateMap

    desc, _, _ = _cassie_description(tmp_path)
    d = desc.model_dump()
    d["contacts"][0]["rpy"] = (1.5707963267948966, 0.3, -1.5707963267948966)
    d["contacts"][0]["offset"] = (0.02, 0.03, -0.01)
    desc = RobotDescription.model_validate(d)
    robot = RobotModel(desc)
    q = robot.standing_configuration()
    pin.framesForwardKinematics(robot.model, robot.data, q)
    mj = build_mujoco(desc)
    data = mujoco.MjData(mj)
    data.qpos[:] = StateMap(robot.model, mj, desc.actuated_joints).qpos_from_q(q)
    mujoco.mj_forward(mj, data)
    for c in desc.contacts:
        frame = robot.data.oMf[robot.contact_frame_ids[c.name]]
        site = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, c.name)
        assert np.allclose(frame.rotation, data.site_xmat[site].reshape(3, 3), atol=1e-9), c.name
        assert np.allclose(frame.translation, data.site_xpos[site], atol=1e-9), c.name
    link = robot.data.oMf[robot.model.getFrameId("left-foot")]
    turned = robot.data.oMf[robot.contact_frame_ids["left_sole"]]
    assert np.allclose(
        link.rotation.T @ turned.rotation, pin.rpy.rpyToMatrix(1.5707963267948966, 0.3, -1.5707963267948966)
    )


SPRINGS = [f"{side}-{j}" for side in ("left", "right") for j in ("knee-shin-joint", "tarsus-spring-joint")]


def test_rigid_joints_are_held_by_rows_of_their_own_in_both_models(cassie, tmp_path):
    """`rigid_joints` (the paper's springs in n_kc): the controller gets one row q̈_j = 0 per joint
    after the loops' (its λ is the holding torque), `close_loops` leaves them at their value, and
    MuJoCo holds them with a joint equality."""
    import mujoco
    from pydantic import ValidationError

    from safewbc.control.controller import WholeBodyController
    from safewbc.robot.description import RobotDescription
    from safewbc.robot.loader import build_mujoco

    desc, _, _ = _cassie_description(tmp_path)
    posture = {"left-pitch-op": 0.3, "right-pitch-op": 0.3, "left-foot-op": -0.4, "right-foot-op": -0.4}
    desc = RobotDescription.model_validate(
        desc.model_dump() | {"rigid_joints": SPRINGS, "nominal_posture": posture}
    )
    ctrl = WholeBodyController(desc)
    r = ctrl.robot
    assert [c.rows for c in r.constraints] == [3, 3, 3, 3, 1, 1, 1, 1]
    q = r.standing_configuration()
    pin.framesForwardKinematics(r.model, r.data, q)
    assert max(np.linalg.norm(lp.error(r.data)) for lp in r.loops) < 1e-8
    assert np.all(q[r.joint_q_indices(SPRINGS)] == 0.0)  # the loops closed without the springs
    r.update(q, np.zeros(r.nv))
    dom = ctrl.domain(("left_sole", "right_sole"))
    dom.update(r)
    assert dom.n_lambda == 12 + 4 * 3 + 4
    lock_rows = dom.J[-4:]
    assert np.array_equal(np.flatnonzero(lock_rows.any(axis=0)), np.sort(r.joint_v_indices(SPRINGS)))
    mj = build_mujoco(desc)
    assert mj.neq == 8 and mj.eq_type.tolist().count(int(mujoco.mjtEq.mjEQ_JOINT)) == 4
    with pytest.raises(ValidationError, match="rigid_joints are actuated"):
        RobotDescription.model_validate(desc.model_dump() | {"rigid_joints": ["left-knee-op"]})


def test_with_its_springs_rigid_the_sdfs_achilles_loop_does_not_close_for_a_bent_knee(cassie, tmp_path):
    """A fact of cassie_v2.sdf the next step must handle: its achilles rod ends in a ball at the
    hip and a hinge at the heel spring, so with both springs rigid a bent knee over-constrains
    the loop (Cassie's rod has balls at both ends; Menagerie's model cuts it at the heel)."""
    from safewbc.robot.description import RobotDescription
    from safewbc.robot.model import RobotModel

    desc, _, _ = _cassie_description(tmp_path)
    desc = RobotDescription.model_validate(
        desc.model_dump() | {"rigid_joints": SPRINGS, "nominal_posture": {"left-knee-op": -0.3}}
    )
    with pytest.raises(ValueError, match="cannot close its loops"):
        RobotModel(desc).standing_configuration()
