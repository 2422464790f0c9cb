"""Base state of a legged robot from its IMU and its legs: what a gateway without ground truth sends.

A real robot measures its joints (q_j, q̇_j) and its IMU (attitude quaternion, gyroscope ω_i,
accelerometer f_i, in the IMU's own axes); the floating base is estimated. `BaseStateEstimator`
does it with a contact-aided filter in the spirit of Bloesch et al. (2013), in a constant-gain
(steady-state Kalman) form per world axis, which is cheap and has no tuning beyond two time
constants:

- attitude: R_b = R_i R_biᵀ, the IMU's attitude through its mounting rotation R_bi on the base;
  angular velocity ω_b = R_bi (ω_i − b̂_g), b̂_g the gyro bias averaged while the robot stands
  still (`calibrate`);
- velocity, at the IMU's origin (where the accelerometer measures, so no lever-arm terms):
  predict  v_i ← v_i + Δt (R_i f_i + g)                     (g = (0, 0, −9.81) m/s²)
  correct  v_i ← v_i + (1 − e^{−Δt/τ_v}) (v_i,legs − v_i)      (≈ Δt/τ_v: a steady-state gain)
  where every foot in contact is taken as still: from its Jacobian J_c (LOCAL_WORLD_ALIGNED, the
  base's linear columns are R_b), 0 = R_b v_b + J_c,ω [ω_b; q̇_j] gives v_b, and
  v_i,legs = R_b (v_b + ω_b × p_bi), averaged over the feet in contact;
- position: each foot that touches down is anchored where the estimate puts it, on the floor
  (z = `floor_z`: the flat-floor assumption); while it stays in contact p_b,legs = anchor − (p_c − p_b)
  from the kinematics, averaged over the feet in contact, and
  p_b ← p_b + Δt v_b + (1 − e^{−Δt/τ_p}) (p_b,legs − p_b − Δt v_b).
With no foot in contact (a flight or a fall) velocity and position are integrated from the IMU
alone. The estimate starts with the soles on the floor under the base at x = y = 0 (the robot's
own world: where it stood up), at rest.

Assumptions, stated because a real robot breaks them: feet in contact do not slip; the floor is
flat at `floor_z`; the IMU's attitude (the robot's own attitude filter) is right, so yaw drifts
as that filter's does; the gyro bias is constant after calibration.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from pydantic import BaseModel, ConfigDict, Field

from ..control.rotations import cross
from ..robot.model import RobotModel

GRAVITY = np.array([0.0, 0.0, -9.81])


def gain(dt: float, tau: float) -> float:
    """The correction gain of a first-order filter with time constant `tau` over a step `dt`:
    dt / tau for short steps, never above 1 for long ones (a gap in the state stream)."""
    return 1.0 - math.exp(-dt / tau)


class EstimatorConfig(BaseModel):
    """The filter's two time constants and its assumptions (module doc)."""

    model_config = ConfigDict(extra="forbid")
    velocity_tau_s: float = Field(0.05, gt=0, description="leg-odometry correction of the velocity, s")
    position_tau_s: float = Field(0.2, gt=0, description="leg-odometry correction of the position, s")
    floor_z: float = Field(0.0, description="height of the (flat) floor in the robot's world, m")


@dataclass
class ImuSample:
    """One IMU reading: attitude quaternion (w, x, y, z) in the world, gyroscope (rad/s) and
    accelerometer (m/s², specific force), both in the IMU's axes."""

    quat_wxyz: np.ndarray
    gyro: np.ndarray
    accel: np.ndarray

    def rotation(self) -> np.ndarray:
        w, x, y, z = np.asarray(self.quat_wxyz, float) / np.linalg.norm(self.quat_wxyz)
        return pin.Quaternion(w, x, y, z).toRotationMatrix()


class BaseStateEstimator:
    """q, v (Pinocchio convention) of a floating-base robot from joints, IMU and contacts."""

    def __init__(self, robot: RobotModel, imu_frame: str, config: EstimatorConfig | None = None):
        self.robot = robot  # its own model: `update` runs its kinematics (only) with the estimate
        self.cfg = config or EstimatorConfig()
        model = robot.model
        fid = robot.frame_id(imu_frame)
        frame = model.frames[fid]
        if frame.parentJoint != 1:
            raise ValueError(f"the IMU frame {imu_frame!r} is not fixed to the floating base")
        self.R_bi = frame.placement.rotation.copy()  # IMU axes in the base frame
        self.p_bi = frame.placement.translation.copy()  # IMU origin in the base frame
        self.joint_q = robot.joint_q_indices(robot.desc.actuated_joints)
        self.joint_v = robot.actuated_v_index
        self.contact_ids = dict(robot.contact_frame_ids)
        self.gyro_bias = np.zeros(3)
        self.q = robot.standing_configuration()
        self.v = np.zeros(robot.nv)
        self.v_imu = np.zeros(3)  # world velocity of the IMU's origin
        self.anchors: dict[str, np.ndarray] = {}
        self.started = False

    def calibrate(self, gyro_samples: np.ndarray) -> np.ndarray:
        """Take the mean of gyroscope samples (n × 3) recorded while the robot stood still as the
        bias; returns it."""
        g = np.asarray(gyro_samples, float)
        if g.ndim != 2 or g.shape[1] != 3 or len(g) == 0:
            raise ValueError("gyro calibration needs n x 3 samples")
        self.gyro_bias = g.mean(axis=0)
        return self.gyro_bias

    def _set_joints(self, imu: ImuSample, q_j: np.ndarray, dq_j: np.ndarray) -> np.ndarray:
        """Write attitude, joints and angular velocity into the estimate; returns R_b."""
        R_b = imu.rotation() @ self.R_bi.T
        quat = pin.Quaternion(R_b)
        quat.normalize()
        self.q[3:7] = quat.coeffs()  # x, y, z, w
        self.q[self.joint_q] = q_j
        self.v[3:6] = self.R_bi @ (np.asarray(imu.gyro, float) - self.gyro_bias)
        self.v[self.joint_v] = dq_j
        return R_b

    def _start(self, imu: ImuSample, q_j: np.ndarray, dq_j: np.ndarray) -> None:
        """At rest (linear velocity zero), the lowest sole on the floor, base over x = y = 0."""
        self._set_joints(imu, q_j, dq_j)
        self.q[:3] = 0.0
        self.v[:3] = 0.0
        self.robot.update_kinematics(self.q)
        lowest = min(self.robot.placement(fid).translation[2] for fid in self.contact_ids.values())
        self.q[2] = self.cfg.floor_z - lowest
        self.v_imu[:] = 0.0
        self.started = True

    def update(
        self, dt: float, imu: ImuSample, q_j: np.ndarray, dq_j: np.ndarray, contact: dict[str, bool]
    ) -> tuple[np.ndarray, np.ndarray]:
        """One filter step (module doc) with the joint readings, the IMU and which contact frames
        are in contact; returns (q, v), views of the estimate (copy to keep)."""
        if not self.started:
            self._start(imu, q_j, dq_j)
            for name, on in contact.items():
                if on:
                    self._anchor(name)
            return self.q, self.v
        R_b = self._set_joints(imu, q_j, dq_j)
        R_i = R_b @ self.R_bi
        self.v_imu += dt * (R_i @ np.asarray(imu.accel, float) + GRAVITY)
        p_pred = self.q[:3] + dt * (R_b @ self.v[:3])
        self.robot.update_kinematics(self.q)  # at the predicted attitude and joints
        in_contact = [n for n, on in contact.items() if on]
        for name in list(self.anchors):
            if name not in in_contact:
                del self.anchors[name]
        omega_w = R_b @ self.v[3:6]
        lever_w = R_b @ self.p_bi
        if in_contact:
            v_legs, p_legs = np.zeros(3), np.zeros(3)
            for name in in_contact:
                fid = self.contact_ids[name]
                J = self.robot.frame_jacobian(fid)[:3]
                # 0 = R_b v_b + J[:, 3:] [ω; q̇_j]  ->  world base velocity R_b v_b
                v_base_w = -(J[:, 3:] @ self.v[3:])
                v_legs += v_base_w + cross(omega_w, lever_w)
                if name not in self.anchors:
                    self._anchor(name)
                rel = self.robot.placement(fid).translation - self.q[:3]
                p_legs += self.anchors[name] - rel
            v_legs /= len(in_contact)
            p_legs /= len(in_contact)
            self.v_imu += gain(dt, self.cfg.velocity_tau_s) * (v_legs - self.v_imu)
        v_base_w = self.v_imu - cross(omega_w, lever_w)
        self.v[:3] = R_b.T @ v_base_w
        self.q[:3] = p_pred
        if in_contact:
            self.q[:3] += gain(dt, self.cfg.position_tau_s) * (p_legs - p_pred)
        return self.q, self.v

    def _anchor(self, name: str) -> None:
        """A foot that touched down: where the estimate puts it, on the floor."""
        anchor = self.robot.placement(self.contact_ids[name]).translation.copy()
        anchor[2] = self.cfg.floor_z
        self.anchors[name] = anchor
