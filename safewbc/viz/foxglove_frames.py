"""The robot as Foxglove draws it: link transforms and joint states from a MuJoCo model's kinematics.

`RobotFrames` turns the kinematics of a loaded state (`data.xpos`, `data.xquat` after
`mj_kinematics`, as the safety monitor has them for its checks) into Foxglove's well-known
messages (foxglove-sdk, protobuf encoding):
- `foxglove.FrameTransforms`: one transform per body, child = the body's name, parent = its parent
  body's (the root's parent is `world`), the pose of the child in the parent's frame:
  p = R_pᵀ (x_c − x_p), q = q_p* ⊗ q_c, so Foxglove's transform tree is the kinematic tree;
- `foxglove.JointStates`: every hinge and slide joint by name, position and velocity.
Pure functions of (model, data, t): no Zenoh, testable alone.
"""

from __future__ import annotations

import mujoco
import numpy as np
from foxglove import messages as fm

WORLD = "world"


def timestamp(t: float) -> fm.Timestamp:
    """Robot time t (s, >= 0) as a Foxglove timestamp."""
    ns = int(round(t * 1e9))
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


def _quat_conj_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a* ⊗ b row by row for unit quaternions (n × 4, w x y z)."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack(
        [
            aw * bw + ax * bx + ay * by + az * bz,
            aw * bx - ax * bw - ay * bz + az * by,
            aw * by + ax * bz - ay * bw - az * bx,
            aw * bz - ax * by + ay * bx - az * bw,
        ],
        axis=1,
    )


class RobotFrames:
    """Foxglove transforms and joint states of one MuJoCo robot model (module doc)."""

    def __init__(self, model: mujoco.MjModel):
        self.bodies = [(b, int(model.body_parentid[b]), model.body(b).name) for b in range(1, model.nbody)]
        names = [n for _, _, n in self.bodies]
        if len(set(names)) != len(names) or "" in names or WORLD in names:
            raise ValueError("every body needs a unique name other than 'world' to be a Foxglove frame")
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        self.joints = [
            (model.joint(j).name, int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]))
            for j in range(model.njnt)
            if int(model.jnt_type[j]) in kinds
        ]
        self._child = np.array([b for b, _, _ in self.bodies])
        self._parent = np.array([p for _, p, _ in self.bodies])
        names = {b: n for b, _, n in self.bodies} | {0: WORLD}
        self._pairs = [(names[p], n) for _, p, n in self.bodies]

    def transforms(self, data: mujoco.MjData, t: float) -> fm.FrameTransforms:
        """Every body's pose in its parent body's frame at robot time t (kinematics already run)."""
        stamp = timestamp(t)
        c, p = self._child, self._parent
        R_p = data.xmat[p].reshape(-1, 3, 3)
        d = np.einsum("nji,nj->ni", R_p, data.xpos[c] - data.xpos[p]).tolist()  # R_pᵀ (x_c − x_p)
        q = _quat_conj_mul(data.xquat[p], data.xquat[c]).tolist()
        return fm.FrameTransforms(
            transforms=[
                fm.FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=parent,
                    child_frame_id=child,
                    translation=fm.Vector3(x=dx, y=dy, z=dz),
                    rotation=fm.Quaternion(x=x, y=y, z=z, w=w),
                )
                for (parent, child), (dx, dy, dz), (w, x, y, z) in zip(self._pairs, d, q)
            ]
        )

    def joint_states(self, data: mujoco.MjData, t: float) -> fm.JointStates:
        """Every hinge/slide joint: name, position, velocity."""
        return fm.JointStates(
            timestamp=timestamp(t),
            joints=[
                fm.JointState(name=n, position=float(data.qpos[a]), velocity=float(data.qvel[v]))
                for n, a, v in self.joints
            ],
        )
