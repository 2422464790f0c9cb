"""Task-space outputs with PD output dynamics (paper eqs. 11, 12, 15).

Every task turns the current model state and its reference into one `TaskTerm`: the cost

    weight * || J_y q̈ + J̇_y q̇ - y* ||^2,   y* = -Kp y - Kd ẏ + ÿ_d          (15, 16)

with y = y_a(q) - y_d(t). Joint-space tasks use a selection of q̈ (`indices`) instead of a dense
Jacobian, which the QP assembly exploits.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..robot.model import WORLD_ALIGNED, RobotModel
from .rotations import euler_rate_matrix_dot, euler_rate_matrix_inv, euler_zyx, wrap_angle


class TaskTerm(NamedTuple):
    """weight * ||J q̈ + drift - target||^2; `J` is None when `indices` selects q̈ entries."""

    J: np.ndarray | None
    indices: np.ndarray | None
    drift: np.ndarray
    target: np.ndarray
    weight: float


class Task:
    """Base class: a reference (position, velocity, acceleration) and PD gains."""

    name: str = "task"
    dim: int = 0

    def __init__(self, kp: float, kd: float, weight: float):
        if kp <= 0 or kd < 0 or weight <= 0:
            raise ValueError(f"task {self.name!r}: need kp > 0, kd >= 0, weight > 0 (got {kp}, {kd}, {weight})")
        self.kp, self.kd, self.weight = kp, kd, weight
        self.pos_ref = np.zeros(self.dim)
        self.vel_ref = np.zeros(self.dim)
        self.acc_ref = np.zeros(self.dim)
        self.error = np.zeros(self.dim)
        self.error_rate = np.zeros(self.dim)

    def set_reference(self, pos, vel=None, acc=None) -> None:
        pos = np.asarray(pos, dtype=float)
        if pos.shape != (self.dim,) or not np.all(np.isfinite(pos)):
            raise ValueError(f"task {self.name!r}: reference must be {self.dim} finite numbers, got {pos!r}")
        self.pos_ref = pos
        self.vel_ref = np.zeros(self.dim) if vel is None else np.asarray(vel, dtype=float)
        self.acc_ref = np.zeros(self.dim) if acc is None else np.asarray(acc, dtype=float)

    def _target(self, y: np.ndarray, yd: np.ndarray) -> np.ndarray:
        self.error, self.error_rate = y, yd
        return -self.kp * y - self.kd * yd + self.acc_ref  # y* of eq. (15)

    def compute(self, robot: RobotModel) -> TaskTerm:
        raise NotImplementedError


class ComTask(Task):
    """Centre-of-mass position in the world frame; `axes` selects the controlled coordinates
    (walking controls only the height: the horizontal CoM is the ALIP's zero dynamics)."""

    name, dim = "com", 3
    axes: tuple[bool, bool, bool] = (True, True, True)

    def compute(self, robot: RobotModel) -> TaskTerm:
        y = robot.com() - self.pos_ref
        yd = robot.com_velocity() - self.vel_ref
        target = self._target(y, yd)
        if all(self.axes):
            return TaskTerm(robot.com_jacobian(), None, robot.com_drift(), target, self.weight)
        sel = np.flatnonzero(self.axes)
        return TaskTerm(robot.com_jacobian()[sel], None, robot.com_drift()[sel], target[sel], self.weight)


class EulerZYXTask(Task):
    """Orientation of a frame as world Euler ZYX angles (yaw, pitch, roll), paper eq. (31).

    J_theta = E^-1 J_omega and J̇_theta q̇ = E^-1 (J̇_omega q̇ - Ė θ̇), see `rotations`.
    """

    dim = 3

    def __init__(self, frame_id: int, kp: float, kd: float, weight: float, name: str = "torso"):
        self.name = name
        super().__init__(kp, kd, weight)
        self.frame_id = frame_id
        self.angles = np.zeros(3)

    def compute(self, robot: RobotModel) -> TaskTerm:
        R = robot.placement(self.frame_id).rotation
        theta = euler_zyx(R)
        self.angles = theta
        E_inv = euler_rate_matrix_inv(theta)
        J_omega = robot.frame_jacobian(self.frame_id, WORLD_ALIGNED)[3:]
        omega = J_omega @ robot.v
        theta_dot = E_inv @ omega
        drift = E_inv @ (robot.frame_drift(self.frame_id, WORLD_ALIGNED)[3:] - euler_rate_matrix_dot(theta, theta_dot) @ theta_dot)
        y = wrap_angle(theta - self.pos_ref)
        return TaskTerm(E_inv @ J_omega, None, drift, self._target(y, theta_dot - self.vel_ref), self.weight)


class JointTask(Task):
    """A group of joint positions (arms, posture)."""

    def __init__(self, robot: RobotModel, joints: list[str], kp: float, kd: float, weight: float, name: str):
        self.name, self.dim = name, len(joints)
        super().__init__(kp, kd, weight)
        self.joints = list(joints)
        self.v_idx = robot.joint_v_indices(joints)
        self.q_idx = self.v_idx + 1
        self._zeros = np.zeros(self.dim)

    def compute(self, robot: RobotModel) -> TaskTerm:
        y = robot.q[self.q_idx] - self.pos_ref
        yd = robot.v[self.v_idx] - self.vel_ref
        return TaskTerm(None, self.v_idx, self._zeros, self._target(y, yd), self.weight)


class FramePoseTask(Task):
    """Position and orientation of a frame (the swing foot), world-aligned.

    Orientation error is log3(R R_d^T) (world axes); the reference orientation is a rotation
    matrix held in `rot_ref`, its angular velocity and acceleration in vel_ref/acc_ref[3:].
    """

    dim = 6

    def __init__(self, frame_id: int, kp: float, kd: float, weight: float, name: str = "swing_foot"):
        self.name = name
        super().__init__(kp, kd, weight)
        self.frame_id = frame_id
        self.rot_ref = np.eye(3)

    def set_pose_reference(self, position, rotation, vel=None, acc=None) -> None:
        """Position, rotation matrix, and linear (3) or spatial (6) velocity/acceleration."""
        def six(x):
            x = np.zeros(6) if x is None else np.asarray(x, float)
            return np.concatenate([x, np.zeros(3)]) if x.shape == (3,) else x
        self.set_reference(np.concatenate([np.asarray(position, float), np.zeros(3)]), six(vel), six(acc))
        self.rot_ref = np.asarray(rotation, dtype=float)

    def compute(self, robot: RobotModel) -> TaskTerm:
        oMf = robot.placement(self.frame_id)
        J = robot.frame_jacobian(self.frame_id, WORLD_ALIGNED)
        y = np.concatenate([oMf.translation - self.pos_ref[:3], pin.log3(oMf.rotation @ self.rot_ref.T)])
        yd = J @ robot.v - self.vel_ref
        return TaskTerm(J, None, robot.frame_drift(self.frame_id, WORLD_ALIGNED), self._target(y, yd), self.weight)
