"""The stand-in's IMU measures what a real one does (safewbc.robot_sim.imu)."""

import mujoco
import numpy as np
import pytest

from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.robot_sim.imu import Imu
from safewbc.robot_sim.noise import ImuNoise
from safewbc.sim.mujoco_sim import MujocoSimulator


@pytest.fixture(scope="module")
def g1():
    desc = load_description("g1")
    robot = RobotModel(desc)
    return robot, MujocoSimulator(desc, robot.model, 1e-3)


def test_held_at_rest_it_reads_gravity_up_and_in_free_fall_nothing(g1):
    robot, sim = g1
    imu = Imu(sim.model, "imu_in_pelvis")
    q = robot.standing_configuration().copy()
    q[2] += 5.0  # in the air, held still by generalized forces that cancel gravity: at rest
    sim.reset(q)
    m, d = sim.model, sim.data
    d.qfrc_applied[:] = d.qfrc_bias  # zero velocity: the bias forces are gravity's
    mujoco.mj_forward(m, d)
    assert np.abs(d.qacc).max() < 1e-6
    quat, gyro, accel = imu.read(d)
    d.qfrc_applied[:] = 0.0
    R = sim.data.xmat[imu.body].reshape(3, 3)
    np.testing.assert_allclose(R @ accel, [0, 0, 9.81], atol=1e-6)  # specific force, world axes
    np.testing.assert_allclose(gyro, 0.0, atol=1e-9)
    R_q = np.empty(9)
    mujoco.mju_quat2Mat(R_q, quat)
    np.testing.assert_allclose(R_q.reshape(3, 3), R, atol=1e-12)
    sim.reset(q)  # let go: falling freely
    for _ in range(20):
        sim.step(1)
    np.testing.assert_allclose(imu.read(sim.data)[2], 0.0, atol=1e-6)


def test_the_gyroscope_reads_the_rate_in_its_own_axes(g1):
    robot, sim = g1
    imu = Imu(sim.model, "imu_in_pelvis")
    q = robot.standing_configuration().copy()
    q[2] += 5.0
    w_world = np.array([0.3, -0.2, 0.5])
    sim.reset(q)
    base = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    sim.data.qvel[3:6] = sim.data.xmat[base].reshape(3, 3).T @ w_world  # MuJoCo: free-joint rate in the body
    mujoco.mj_forward(sim.model, sim.data)
    R = sim.data.xmat[imu.body].reshape(3, 3)
    np.testing.assert_allclose(imu.read(sim.data)[1], R.T @ w_world, atol=1e-9)


def test_bias_and_noise_are_seeded_and_of_the_configured_size(g1):
    robot, sim = g1
    sim.reset(robot.standing_configuration())
    noise = ImuNoise(gyro_noise=0.01, gyro_bias=0.02, accel_noise=0.1, accel_bias=0.05, seed=3)
    a, b = Imu(sim.model, "imu_in_pelvis", noise), Imu(sim.model, "imu_in_pelvis", noise)
    ra = np.array([np.concatenate(a.read(sim.data)[1:]) for _ in range(4000)])
    rb = np.array([np.concatenate(b.read(sim.data)[1:]) for _ in range(4000)])
    np.testing.assert_array_equal(ra, rb)  # same seed, same readings
    exact = np.concatenate(Imu(sim.model, "imu_in_pelvis").read(sim.data)[1:])
    err = ra - exact
    np.testing.assert_allclose(err.mean(0), np.concatenate([a.gyro_bias, a.accel_bias]), atol=0.006)
    np.testing.assert_allclose(err.std(0), [0.01] * 3 + [0.1] * 3, rtol=0.08)
    with pytest.raises(ValueError, match="no body"):
        Imu(sim.model, "imu_in_tail")
