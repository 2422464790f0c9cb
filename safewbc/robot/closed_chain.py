"""Closed kinematic chains as holonomic loop-closure constraints (paper Section II-A, Fig. 3).

A closed chain is modelled as the open kinematic tree that Pinocchio builds, "virtually
disconnected" at one joint of each loop, plus a holonomic constraint that keeps the two halves
of that joint together. For a point-on-point closure (an MJCF `<connect>` equality) the
constraint is n(q) = p_a(q) - p_b(q) = 0, with p_a, p_b the world positions of the two anchor
points, and its second derivative gives the rows of eq. (2):

    J_chain q̈ + J̇_chain q̇ = 0,   J_chain = J_a[:3] - J_b[:3],   J̇_chain q̇ = a_a - a_b     (2)

where J_a, J_b are the LOCAL_WORLD_ALIGNED Jacobians of the anchor frames and a_a, a_b the
classical accelerations of the anchors at q̈ = 0. The rows enter the QP as the constraint
J of the dynamics (1)/(13) and of the acceleration equality (14); λ is then the world-frame force
applied by the loop on body a (and -λ on body b).

A planar loop gives only two independent rows out of three (its hinges already keep the two
anchors in the loop plane): the QP must accept redundant equality rows. With ProxSuite that
needs care, see tests/test_closed_chain.py (`make_qp`).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

if TYPE_CHECKING:  # only loop_closures_from_mujoco needs MuJoCo (the controller does not load it)
    import mujoco

_LWA = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
_MJ_WORLD = "world"
_PIN_WORLD = "universe"


def _body_frame_id(model: pin.Model, body: str) -> int:
    """Pinocchio frame of a body name; MuJoCo's "world" and Pinocchio's "universe" are frame 0."""
    if body in (_MJ_WORLD, _PIN_WORLD):
        return 0
    if not model.existFrame(body, pin.FrameType.BODY):
        raise ValueError(f"loop closure: the Pinocchio model has no body {body!r}")
    return model.getFrameId(body, pin.FrameType.BODY)


class JointLock:
    """A joint held rigid (the paper's springs in n_kc, Fig. 6): q̈_j = 0, one row of J_chain
    (e_jᵀ, no drift); its λ is the torque that holds the joint (a spring's deflection torque)."""

    rows = 1

    def __init__(self, model: pin.Model, joint: str):
        if not model.existJointName(joint):
            raise ValueError(f"rigid joint: the Pinocchio model has no joint {joint!r}")
        jm = model.joints[model.getJointId(joint)]
        if jm.nv != 1:
            raise ValueError(f"rigid joint {joint!r}: only one-degree-of-freedom joints can be held")
        self.name, self.joint, self.v_index = f"{joint}_rigid", joint, jm.idx_v
        self._J = np.zeros((1, model.nv))
        self._J[0, self.v_index] = 1.0
        self._drift = np.zeros(1)

    def compute(self, model: pin.Model, data: pin.Data) -> tuple[np.ndarray, np.ndarray]:
        """The row e_jᵀ (1 x nv) and its zero drift (1,)."""
        return self._J, self._drift


class LoopClosure:
    """A point-on-point loop closure between two bodies: 3 rows of J_chain in eq. (2).

    `anchor_a` / `anchor_b` are the positions of the two coincident points in the frames of
    `body_a` / `body_b` (Pinocchio BODY frames, i.e. MuJoCo body frames; "world" or "universe"
    for the fixed world). The constructor adds two OP_FRAMEs, "<name>_anchor_a" and
    "<name>_anchor_b", to `model`: call it before `model.createData()`.
    """

    rows = 3

    def __init__(self, model: pin.Model, name: str, body_a: str, anchor_a, body_b: str, anchor_b):
        self.name, self.body_a, self.body_b = name, body_a, body_b
        self.anchor_a = np.asarray(anchor_a, dtype=float).reshape(3)
        self.anchor_b = np.asarray(anchor_b, dtype=float).reshape(3)
        parents = [_body_frame_id(model, body) for body in (body_a, body_b)]  # validate before adding
        frame_names = (f"{name}_anchor_a", f"{name}_anchor_b")
        for frame_name in frame_names:
            if model.existFrame(frame_name):
                raise ValueError(f"loop closure: the Pinocchio model already has a frame {frame_name!r}")
        self.frame_a = self._add_anchor(model, frame_names[0], parents[0], self.anchor_a)
        self.frame_b = self._add_anchor(model, frame_names[1], parents[1], self.anchor_b)

    @staticmethod
    def _add_anchor(model: pin.Model, frame_name: str, parent: int, anchor: np.ndarray) -> int:
        body_frame = model.frames[parent]
        placement = body_frame.placement * pin.SE3(np.eye(3), anchor)  # anchor w.r.t. the parent joint
        return model.addFrame(
            pin.Frame(frame_name, body_frame.parentJoint, parent, placement, pin.FrameType.OP_FRAME)
        )

    def compute(self, model: pin.Model, data: pin.Data) -> tuple[np.ndarray, np.ndarray]:
        """J_chain (3 x nv) and J̇_chain q̇ (3,) of eq. (2), both in world axes.

        Precondition (not checked): for the current (q, v), the caller has already run
            pin.computeJointJacobians(model, data, q)
            pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))   # a = 0  ->  J̇ q̇
            pin.updateFramePlacements(model, data)
        and nothing that overwrites data.v / data.a (rnea, nonLinearEffects, aba, ...) ran after
        that forwardKinematics call. The drift is the classical (not spatial) acceleration of
        anchor a minus that of anchor b at q̈ = 0.
        """
        J = self.jacobian(model, data)
        drift = (
            pin.getFrameClassicalAcceleration(model, data, self.frame_a, _LWA).linear
            - pin.getFrameClassicalAcceleration(model, data, self.frame_b, _LWA).linear
        )
        return J, drift

    def jacobian(self, model: pin.Model, data: pin.Data) -> np.ndarray:
        """J_chain (3 x nv), world axes; needs the joint Jacobians and frame placements of q."""
        return (
            pin.getFrameJacobian(model, data, self.frame_a, _LWA)[:3]
            - pin.getFrameJacobian(model, data, self.frame_b, _LWA)[:3]
        )

    def error(self, data: pin.Data) -> np.ndarray:
        """n(q) = p_a - p_b (world, metres); needs updated frame placements."""
        return data.oMf[self.frame_a].translation - data.oMf[self.frame_b].translation


def _world_point_and_body(
    mj_model: mujoco.MjModel, mj_data: mujoco.MjData, eq: int, side: int
) -> tuple[int, np.ndarray | None]:
    """Body id of one side (0, 1) of a connect equality and, for a site-defined connect, the
    site's world position (None for a body-defined one)."""
    import mujoco

    obj = int(mj_model.eq_obj1id[eq] if side == 0 else mj_model.eq_obj2id[eq])
    if mj_model.eq_objtype[eq] == mujoco.mjtObj.mjOBJ_SITE:
        return int(mj_model.site_bodyid[obj]), mj_data.site_xpos[obj].copy()
    return obj, None


def _body_name(mj_model: mujoco.MjModel, body: int, eq: int) -> str:
    import mujoco

    name = _MJ_WORLD if body == 0 else mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_BODY, body)
    if not name:
        raise ValueError(f"connect equality {eq}: body {body} has no name to match in the Pinocchio model")
    return name


def loop_closures_from_mujoco(mj_model: mujoco.MjModel, pin_model: pin.Model) -> list[LoopClosure]:
    """One `LoopClosure` per active MuJoCo equality of type mjEQ_CONNECT, added to `pin_model`.

    The anchors are recomputed from MuJoCo's kinematics at qpos0 instead of trusting Pinocchio's
    MJCF constraint parser (which does not shift the anchor by a nonzero joint `pos`): the world
    anchor is body1's point eq_data[0:3] (or site1's position), and the anchor on body2 is that
    same world point expressed in body2's frame (or site2's position), which is how MuJoCo itself
    defines the second anchor. Bodies are matched by name: Pinocchio's MJCF parser names body
    frames after MuJoCo bodies. Equalities inactive at start (eq_active0 = 0) are skipped. Call
    before `pin_model.createData()`; raises ValueError if a body is missing from `pin_model`.
    """
    import mujoco

    d = mujoco.MjData(mj_model)
    d.qpos[:] = mj_model.qpos0
    mujoco.mj_kinematics(mj_model, d)  # the body and site poses of mj_forward, nothing more needed
    specs = []
    for eq in range(mj_model.neq):
        if mj_model.eq_type[eq] != mujoco.mjtEq.mjEQ_CONNECT or not mj_model.eq_active0[eq]:
            continue
        (b1, p1), (b2, p2) = (_world_point_and_body(mj_model, d, eq, s) for s in (0, 1))
        n1, n2 = _body_name(mj_model, b1, eq), _body_name(mj_model, b2, eq)
        for n in (n1, n2):
            if n != _MJ_WORLD and not pin_model.existFrame(n, pin.FrameType.BODY):
                raise ValueError(
                    f"connect equality {eq}: body {n!r} is in the MuJoCo model but not in the Pinocchio model"
                )
        R1, x1 = d.xmat[b1].reshape(3, 3), d.xpos[b1]
        R2, x2 = d.xmat[b2].reshape(3, 3), d.xpos[b2]
        if p1 is None:  # body-defined connect: anchor on body1, body2's point coincides at qpos0
            p1 = x1 + R1 @ mj_model.eq_data[eq, 0:3]
            p2 = p1
        name = mujoco.mj_id2name(mj_model, mujoco.mjtObj.mjOBJ_EQUALITY, eq) or f"connect{eq}"
        specs.append((name, n1, R1.T @ (p1 - x1), n2, R2.T @ (p2 - x2)))
    # every equality is checked before the first frame is added, so a failure leaves pin_model intact
    return [LoopClosure(pin_model, *spec) for spec in specs]
