"""An IMU as a real one measures: orientation, body rates with bias and noise, specific force.

Readings in the IMU's frame (a body of the model, e.g. G1's `imu_in_pelvis`):
- quaternion (w, x, y, z) of the IMU frame in the world (the robot's attitude filter), with an
  optional white rotation error,
- gyroscope ω_b + b_g + n_g: the frame's angular velocity in its own axes, a constant bias per axis
  and white noise,
- accelerometer R_bᵀ (a − g) + b_a + n_a: the specific force, i.e. the acceleration of the IMU's
  origin minus gravity, in its own axes (at rest on the floor +9.81 m/s² along the up axis; in
  free fall zero), with bias and noise.
The acceleration is the mean over the interval since the previous reading: the change of the IMU
origin's world velocity divided by the interval, as a real IMU's filtered sample and as the state
the physics actually reached (MuJoCo's `qacc` is the explicit acceleration at the step's start,
which the implicit integrator does not follow exactly: integrating it drifts by ~1 m/s² through
contacts). The first reading (or one after a reset) takes MuJoCo's instantaneous acceleration
(`mj_rnePostConstraint`).
"""

from __future__ import annotations

import mujoco
import numpy as np

from .noise import ImuNoise

# the body's own frame (mjOBJ_BODY would be its inertial frame: another origin and other axes)
XBODY = mujoco.mjtObj.mjOBJ_XBODY


class Imu:
    """Readings of the IMU mounted on `body` (module doc)."""

    def __init__(self, model: mujoco.MjModel, body: str, noise: ImuNoise | None = None):
        self.model = model
        self.body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, body)
        if self.body < 0:
            raise ValueError(f"no body {body!r} for the IMU")
        self.noise = noise or ImuNoise()
        self.rng = np.random.default_rng(self.noise.seed)
        self.gyro_bias = (
            self.rng.normal(0.0, self.noise.gyro_bias, 3) if self.noise.gyro_bias else np.zeros(3)
        )
        self.accel_bias = (
            self.rng.normal(0.0, self.noise.accel_bias, 3) if self.noise.accel_bias else np.zeros(3)
        )
        self._v6 = np.empty(6)
        self._a6 = np.empty(6)
        self._last: tuple[float, np.ndarray] | None = None  # time and IMU world velocity at the last read

    def read(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(quaternion w x y z, gyroscope rad/s, accelerometer m/s²) for the state in `data`
        (positions, velocities and the step's accelerations computed)."""
        m, n = self.model, self.noise
        mujoco.mj_objectVelocity(m, data, XBODY, self.body, self._v6, 0)  # world axes
        R = data.xmat[self.body].reshape(3, 3)
        v_world = self._v6[3:].copy()
        gyro = R.T @ self._v6[:3] + self.gyro_bias
        last, t = self._last, float(data.time)
        if last is not None and t > last[0]:
            # the mean acceleration since the last read, minus gravity, in the IMU's axes
            accel = R.T @ ((v_world - last[1]) / (t - last[0]) - m.opt.gravity)
        else:
            mujoco.mj_rnePostConstraint(m, data)  # body accelerations (cacc) of this step's dynamics
            mujoco.mj_objectAcceleration(m, data, XBODY, self.body, self._a6, 1)
            accel = self._a6[3:].copy()  # MuJoCo's cacc already holds -g (the world's)
        self._last = (t, v_world)
        accel = accel + self.accel_bias
        if n.gyro_noise:
            gyro = gyro + self.rng.normal(0.0, n.gyro_noise, 3)
        if n.accel_noise:
            accel = accel + self.rng.normal(0.0, n.accel_noise, 3)
        quat = data.xquat[self.body].copy()
        if n.attitude_noise:  # the robot's attitude filter is not exact: a small rotation in its axes
            err = np.empty(4)
            mujoco.mju_axisAngle2Quat(err, *_axis_angle(self.rng.normal(0.0, n.attitude_noise, 3)))
            out = np.empty(4)
            mujoco.mju_mulQuat(out, quat, err)
            quat = out
        return quat, gyro, accel


def _axis_angle(rotvec: np.ndarray) -> tuple[np.ndarray, float]:
    angle = float(np.linalg.norm(rotvec))
    return (rotvec / angle if angle > 0 else np.array([1.0, 0.0, 0.0])), angle
