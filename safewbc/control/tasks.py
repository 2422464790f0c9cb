"""Task-space outputs with PD output dynamics (paper eqs. 11, 12, 15).

Every task turns the current model state and its reference into one `TaskTerm`: the cost

    weight * || J_y q̈ + J̇_y q̇ - y* ||^2,   y* = -Kp y - Kd ẏ + ÿ_d          (15, 16)

with y = y_a(q) - y_d(t). Joint-space tasks use a selection of q̈ (`indices`) instead of a dense
Jacobian, which the QP assembly exploits.

The arithmetic from the model's quantities to (y, ẏ, y*) has a compiled twin (`_tasks.cpp`, one
call per task; `compiled.py` selects it, `BACKEND` says which runs); each task's `_compute_python`
is its reference, tests/test_tasks.py holds the two to the same numbers.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..robot.model import WORLD_ALIGNED, RobotModel
from . import compiled
from .rotations import euler_zyx_kinematics, wrap_angle_float

try:
    from ._kernels import tasks as _compiled_tasks
except ImportError:  # not built (no C++ compiler at install time): the Python arithmetic below
    _compiled_tasks = None
_fast = compiled.use(_compiled_tasks)  # the outputs' arithmetic in C++ (`_tasks.cpp`), or None
BACKEND = compiled.backend(_compiled_tasks)


def as_index(idx: np.ndarray) -> slice | np.ndarray:
    """A slice when the indices are contiguous and increasing (slicing makes views, no copies)."""
    idx = np.asarray(idx, dtype=int)
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


class TaskTerm(NamedTuple):
    """weight * ||J q̈ + drift - target||^2; `J` is None when `indices` selects q̈ entries."""

    J: np.ndarray | None
    indices: np.ndarray | None
    drift: np.ndarray
    target: np.ndarray
    weight: float


class IntegralAction:
    """The integral of a task error, I = ∫ y dt, clamped to ±limit per axis (anti-windup): the
    output dynamics (15) become y* = −Kp y − Kd ẏ − Ki I + ÿ_d, which removes the steady error a
    model mismatch leaves (masses, CoM offsets, friction the controller does not know). An axis
    that is not a task this tick starts again from zero."""

    def __init__(self, dim: int, ki: float, limit: float, dt: float):
        if ki <= 0 or limit <= 0 or dt <= 0:
            raise ValueError(f"integral action needs ki, limit and dt > 0 (got {ki}, {limit}, {dt})")
        self.ki, self.limit, self.dt = float(ki), float(limit), float(dt)
        self.value = np.zeros(dim)
        self._step = np.zeros(dim)

    def update(self, y: np.ndarray, active=None) -> np.ndarray:
        """Integrate one tick of the error `y`; returns −Ki I (the term added to y*)."""
        v = self.value
        np.multiply(y, self.dt, out=self._step)
        v += self._step
        # = np.clip(v, -limit, limit): ~3 us a call here against ~1 us for each of these two
        np.maximum(v, -self.limit, out=v)
        np.minimum(v, self.limit, out=v)
        if active is not None and not all(active):
            self.value[~np.asarray(active, bool)] = 0.0
        return -self.ki * self.value


class Task:
    """Base class: a reference (position, velocity, acceleration) and PD gains.

    `compute` replaces `error` and `error_rate` by new arrays (never writes into them), so the
    controller reports them without copying."""

    name: str = "task"
    dim: int = 0

    def __init__(self, kp: float, kd: float, weight: float):
        if kp <= 0 or kd < 0 or weight <= 0:
            raise ValueError(
                f"task {self.name!r}: need kp > 0, kd >= 0, weight > 0 (got {kp}, {kd}, {weight})"
            )
        self.kp, self.kd, self.weight = kp, kd, weight
        self._zeros = np.zeros(self.dim)
        self._zeros.flags.writeable = False  # shared default for omitted vel/acc references
        self.pos_ref = np.zeros(self.dim)
        self.vel_ref = self._zeros
        self.acc_ref = self._zeros
        self.error = np.zeros(self.dim)
        self.error_rate = np.zeros(self.dim)
        self.integral: IntegralAction | None = None  # optional, set by the controller

    def set_reference(self, pos, vel=None, acc=None) -> None:
        pos = np.asarray(pos, dtype=float)
        if pos.shape != (self.dim,) or not np.isfinite(pos).all():
            raise ValueError(f"task {self.name!r}: reference must be {self.dim} finite numbers, got {pos!r}")
        self.pos_ref = pos
        self.vel_ref = self._zeros if vel is None else np.asarray(vel, dtype=float)
        self.acc_ref = self._zeros if acc is None else np.asarray(acc, dtype=float)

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
    _sel_axes: tuple[bool, ...] | None = None  # the `axes` that `_sel` was made for

    def compute(self, robot: RobotModel) -> TaskTerm:
        if _fast is None:
            y = robot.com() - self.pos_ref
            yd = robot.com_velocity() - self.vel_ref
            target = self._target(y, yd)
        else:
            y, yd, target = _fast.pd(
                robot.com(), robot.com_velocity(), self.pos_ref, self.vel_ref, self.acc_ref, self.kp, self.kd
            )
            self.error, self.error_rate = y, yd
        if self.integral is not None:
            target = target + self.integral.update(y, self.axes)
        if all(self.axes):
            return TaskTerm(robot.com_jacobian(), None, robot.com_drift(), target, self.weight)
        sel = self._selection()
        return TaskTerm(robot.com_jacobian()[sel], None, robot.com_drift()[sel], target[sel], self.weight)

    def _selection(self) -> slice | np.ndarray:
        """The controlled axes as an index (a slice when contiguous: views, no copies), cached per
        value of `axes`."""
        axes = tuple(bool(a) for a in self.axes)
        if self._sel_axes != axes:
            self._sel_axes, self._sel = axes, as_index(np.flatnonzero(axes))
        return self._sel


class EulerZYXTask(Task):
    """Orientation of a frame as world Euler ZYX angles (yaw, pitch, roll), paper eq. (31).

    J_theta = E^-1 J_omega and J̇_theta q̇ = E^-1 (J̇_omega q̇ - Ė θ̇), see `rotations`. The 3-D
    quantities are computed in plain floats (`euler_zyx_kinematics`); only J_theta is a product.
    """

    dim = 3

    def __init__(self, frame_id: int, kp: float, kd: float, weight: float, name: str = "torso"):
        self.name = name
        super().__init__(kp, kd, weight)
        self.frame_id = frame_id

    def compute(self, robot: RobotModel) -> TaskTerm:
        if _fast is None:
            return self._compute_python(robot)
        J_theta, drift, target, self.error, self.error_rate = _fast.euler_zyx(
            robot.placement(self.frame_id).rotation,
            robot.frame_jacobian(self.frame_id, WORLD_ALIGNED),
            robot.v,
            robot.frame_drift(self.frame_id, WORLD_ALIGNED),
            self.pos_ref,
            self.vel_ref,
            self.acc_ref,
            self.kp,
            self.kd,
        )
        if self.integral is not None:
            target += self.integral.update(self.error)
        return TaskTerm(J_theta, None, drift, target, self.weight)

    def _compute_python(self, robot: RobotModel) -> TaskTerm:
        R = robot.placement(self.frame_id).rotation
        J_omega = robot.frame_jacobian(self.frame_id, WORLD_ALIGNED)[3:]
        omega = (J_omega @ robot.v).tolist()
        omega_dot_drift = robot.frame_drift(self.frame_id, WORLD_ALIGNED)[3:].tolist()
        theta, theta_dot, drift, E_inv = euler_zyx_kinematics(R.tolist(), omega, omega_dot_drift)
        # y = wrap(theta - theta_d), ẏ = theta_dot - theta_dot_d, y* of eq. (15), per component
        kp, kd = self.kp, self.kd
        y, yd, target = [], [], []
        for a, a_dot, ref, vel, acc in zip(
            theta, theta_dot, self.pos_ref.tolist(), self.vel_ref.tolist(), self.acc_ref.tolist()
        ):
            e, e_dot = wrap_angle_float(a - ref), a_dot - vel
            y.append(e)
            yd.append(e_dot)
            target.append(-kp * e - kd * e_dot + acc)
        self.error, self.error_rate = np.array(y), np.array(yd)
        target = np.array(target)
        if self.integral is not None:
            target += self.integral.update(self.error)
        return TaskTerm(np.array(E_inv) @ J_omega, None, np.array(drift), target, self.weight)


class JointTask(Task):
    """A group of joint positions (arms, posture)."""

    def __init__(self, robot: RobotModel, joints: list[str], kp: float, kd: float, weight: float, name: str):
        self.name, self.dim = name, len(joints)
        super().__init__(kp, kd, weight)
        self.joints = list(joints)
        self.v_idx = robot.joint_v_indices(joints)
        self.q_idx = robot.joint_q_indices(joints)
        self._q_sel, self._v_sel = as_index(self.q_idx), as_index(self.v_idx)  # slices when contiguous

    def compute(self, robot: RobotModel) -> TaskTerm:
        if _fast is None:
            y = robot.q[self._q_sel] - self.pos_ref
            yd = robot.v[self._v_sel] - self.vel_ref
            return TaskTerm(None, self.v_idx, self._zeros, self._target(y, yd), self.weight)
        self.error, self.error_rate, target = _fast.pd(
            robot.q[self._q_sel],
            robot.v[self._v_sel],
            self.pos_ref,
            self.vel_ref,
            self.acc_ref,
            self.kp,
            self.kd,
        )
        return TaskTerm(None, self.v_idx, self._zeros, target, self.weight)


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
        drift = robot.frame_drift(self.frame_id, WORLD_ALIGNED)
        if _fast is None:
            y = np.concatenate([oMf.translation - self.pos_ref[:3], pin.log3(oMf.rotation @ self.rot_ref.T)])
            yd = J @ robot.v - self.vel_ref
            return TaskTerm(J, None, drift, self._target(y, yd), self.weight)
        self.error, self.error_rate, target = _fast.frame_pose(
            oMf.translation,
            oMf.rotation,
            J,
            robot.v,
            self.pos_ref,
            self.rot_ref,
            self.vel_ref,
            self.acc_ref,
            self.kp,
            self.kd,
        )
        return TaskTerm(J, None, drift, target, self.weight)
