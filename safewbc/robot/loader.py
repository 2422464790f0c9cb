"""Build the Pinocchio model and the MuJoCo model of one robot from the same URDF.

Nothing is downloaded: the URDF comes from an installed data package (example-robot-data). The
MuJoCo model is generated in memory from that URDF (free joint on the base, a floor, one torque
motor per actuated joint with the URDF effort limit); sole frames of the description are added to
both models (a Pinocchio operational frame and a MuJoCo site).
"""

from __future__ import annotations

import functools
import sysconfig
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from .description import DescriptionError, LoopClosureSpec, RobotDescription
from .sdf import SdfError, SdfTree, sdf_to_tree

if TYPE_CHECKING:  # the controller (wbc) never loads the simulator; only the MuJoCo builders import it
    import mujoco

FLOOR_GEOM = "floor"


def _share_dir() -> Path:
    """`<site-packages>/cmeel.prefix/share`, where example-robot-data installs its files."""
    for key in ("purelib", "platlib"):
        share = Path(sysconfig.get_paths()[key]) / "cmeel.prefix" / "share"
        if share.is_dir():
            return share
    raise DescriptionError("example-robot-data is not installed (no cmeel.prefix/share in site-packages)")


def urdf_path(desc: RobotDescription) -> Path:
    if desc.urdf is None:
        raise DescriptionError(f"robot {desc.name!r} is described by an SDF, not a URDF file")
    path = _share_dir() / desc.urdf.package / desc.urdf.path
    if not path.exists():
        raise DescriptionError(f"robot {desc.name!r}: URDF not found at {path} (field urdf.path)")
    return path


@functools.lru_cache(maxsize=8)
def _sdf_tree(path: Path, cut: tuple[str, ...], efforts: tuple[tuple[str, float], ...], name: str) -> SdfTree:
    return sdf_to_tree(path.read_text(), cut, name, dict(efforts))


def robot_source(desc: RobotDescription) -> tuple[str, tuple[LoopClosureSpec, ...]]:
    """The robot's URDF text (mesh URIs made absolute) and its loop closures: the description's,
    and for an SDF robot those of the joints its `sdf.cut` opens (`robot/sdf.py`)."""
    if desc.sdf is None:
        return _urdf_text_absolute(urdf_path(desc)), tuple(desc.loop_closures)
    src = desc.sdf
    path = _share_dir() / src.package / src.path
    if not path.exists():
        raise DescriptionError(f"robot {desc.name!r}: SDF not found at {path} (field sdf.path)")
    try:
        tree = _sdf_tree(path, tuple(src.cut), tuple(sorted(src.efforts.items())), desc.name)
    except SdfError as e:
        raise DescriptionError(f"robot {desc.name!r}: {path.name}: {e}") from e
    return tree.urdf, (*desc.loop_closures, *tree.loop_closures)


@functools.lru_cache(maxsize=8)
def _urdf_text_absolute(path: Path) -> str:
    """URDF text with `package://` mesh URIs turned into absolute paths."""
    return path.read_text().replace("package://", str(_share_dir()) + "/")


@dataclass(frozen=True)
class PinocchioRobot:
    model: pin.Model
    contact_frame_ids: tuple[int, ...]


def build_pinocchio(desc: RobotDescription) -> PinocchioRobot:
    """Free-flyer Pinocchio model with one operational frame per contact of the description."""
    if desc.urdf is not None:
        model = pin.buildModelFromUrdf(str(urdf_path(desc)), pin.JointModelFreeFlyer())
    else:
        model = pin.buildModelFromXML(robot_source(desc)[0], pin.JointModelFreeFlyer())
    joint_names = set(model.names)
    for j in desc.actuated_joints:
        if j not in joint_names:
            raise DescriptionError(f"robot {desc.name!r}: actuated joint {j!r} is not in the URDF")
    for f in [desc.torso_frame, *desc.hand_frames.values()]:
        if not model.existFrame(f):
            raise DescriptionError(f"robot {desc.name!r}: frame {f!r} is not in the URDF")
    for j, a in desc.armature().items():  # the drives' reflected inertia (crba adds it to M)
        model.armature[model.joints[model.getJointId(j)].idx_v] = a
    ids = []
    for c in desc.contacts:
        if not model.existFrame(c.parent_link):
            raise DescriptionError(
                f"robot {desc.name!r}: contact {c.name!r} parent_link {c.parent_link!r} is not in the URDF"
            )
        parent = model.frames[model.getFrameId(c.parent_link)]
        placement = parent.placement * pin.SE3(pin.rpy.rpyToMatrix(*c.rpy), np.asarray(c.offset, dtype=float))
        ids.append(
            model.addFrame(
                pin.Frame(
                    c.name,
                    parent.parentJoint,
                    model.getFrameId(c.parent_link),
                    placement,
                    pin.FrameType.OP_FRAME,
                )
            )
        )
    return PinocchioRobot(model=model, contact_frame_ids=tuple(ids))


def build_mujoco_spec(
    desc: RobotDescription, timestep: float = 1e-3, floor_friction: float = 1.0
) -> mujoco.MjSpec:
    """MuJoCo spec generated from the URDF: free joint, floor, torque motors, sole sites.

    Collisions: every robot geom collides with the floor (contype 0 / conaffinity 1 on the robot,
    contype 1 / conaffinity 0 on the floor); geoms of the description's two `collision_groups`
    (the legs) also collide with the other group (contype 2 | 4).
    """
    import mujoco

    text, loop_closures = robot_source(desc)
    ext = (
        '<mujoco><compiler fusestatic="false" strippath="false" discardvisual="true" '
        'balanceinertia="false"/></mujoco>'
    )
    text = text.replace("</robot>", ext + "</robot>", 1)
    spec = mujoco.MjSpec.from_string(text)
    spec.option.timestep = timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    base = spec.body(desc.base_link)
    if base is None:
        raise DescriptionError(f"robot {desc.name!r}: base_link {desc.base_link!r} is not in the URDF")
    base.add_freejoint(name="root")
    for g in spec.geoms:
        g.contype, g.conaffinity = 0, 1
    # two collision groups (e.g. the legs) also collide with each other, never within a group
    for bit, other, links in (
        (2, 4, desc.collision_groups[0] if desc.collision_groups else []),
        (4, 2, desc.collision_groups[1] if desc.collision_groups else []),
    ):
        for link in links:
            body = spec.body(link)
            if body is None:
                raise DescriptionError(f"robot {desc.name!r}: collision_groups names unknown link {link!r}")
            for g in body.geoms:
                g.contype, g.conaffinity = bit, 1 | other
    spec.worldbody.add_geom(
        name=FLOOR_GEOM,
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[0, 0, 0.05],
        friction=[floor_friction, 0.005, 0.0001],
        contype=1,
        conaffinity=0,
    )
    for j in desc.actuated_joints:
        spec.add_actuator(name=j, target=j, trntype=mujoco.mjtTrn.mjTRN_JOINT, gear=[1, 0, 0, 0, 0, 0])
    for c in desc.contacts:
        body = spec.body(c.parent_link)
        quat = pin.Quaternion(pin.rpy.rpyToMatrix(*c.rpy))
        body.add_site(
            name=c.name, pos=list(c.offset), quat=[quat.w, quat.x, quat.y, quat.z], size=[0.005, 0, 0]
        )
    add_loop_closures(spec, loop_closures, desc.name)
    for j in desc.rigid_joints:  # held at its reference angle (0), as stiff as the loops
        if spec.joint(j) is None:
            raise DescriptionError(f"robot {desc.name!r}: rigid joint {j!r} is not in the model")
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_JOINT,
            name=f"{j}_rigid",
            name1=j,
            objtype=mujoco.mjtObj.mjOBJ_JOINT,
            **STIFF,
        )
    return spec


# MuJoCo's equalities are soft: the closed chains' and the rigid joints' as stiff as it takes them
STIFF = {"solref": [0.002, 1.0], "solimp": [0.99, 0.9999, 0.001, 0.5, 2]}


def add_loop_closures(spec, loop_closures, robot_name: str) -> None:
    """Closed chains: a stiff <connect> between two sites at each closure's anchors (with body
    names, MuJoCo would compute the second anchor from qpos0, not from the description)."""
    import mujoco

    for lc in loop_closures:
        for b, anchor, tag in ((lc.body_a, lc.anchor_a, "a"), (lc.body_b, lc.anchor_b, "b")):
            if spec.body(b) is None:
                raise DescriptionError(
                    f"robot {robot_name!r}: loop closure {lc.name!r} names unknown body {b!r}"
                )
            spec.body(b).add_site(name=f"{lc.name}_{tag}", pos=list(anchor), size=[0.005, 0, 0])
        spec.add_equality(
            type=mujoco.mjtEq.mjEQ_CONNECT,
            name=lc.name,
            name1=f"{lc.name}_a",
            name2=f"{lc.name}_b",
            objtype=mujoco.mjtObj.mjOBJ_SITE,
            **STIFF,
        )


def build_mujoco(
    desc: RobotDescription, timestep: float = 1e-3, floor_friction: float = 1.0
) -> mujoco.MjModel:
    import mujoco

    spec = build_mujoco_spec(desc, timestep, floor_friction)
    model = spec.compile()
    # Torque limits from the URDF efforts (jnt_actfrcrange) become the motors' control ranges.
    for i, j in enumerate(desc.actuated_joints):
        jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)
        lim = model.jnt_actfrcrange[jid]
        if lim[1] <= lim[0]:
            raise DescriptionError(f"robot {desc.name!r}: joint {j!r} has no effort limit in the URDF")
        model.actuator_ctrlrange[i] = lim
        model.actuator_ctrllimited[i] = 1
    for j, a in desc.armature().items():  # the drives' reflected inertia (as in build_pinocchio)
        model.dof_armature[model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]] = a
    return model
