"""The stand-in robot's body: MuJoCo driven by its drives (`MotorBus`), read by its sensors.

One physics step at a time: the drives turn the last command they took into torques from the
joints' measured positions and velocities, MuJoCo integrates, the sensors read the result. What
leaves it is what a G1 sends (`lowstate`: IMU and motor readings, CRC sealed) and, apart, the
ground truth for judging estimates (`ground_truth`): nothing of the latter reaches a controller.
"""

from __future__ import annotations

import mujoco
import numpy as np

from ..control.rotations import euler_zyx
from ..gateway.unitree_hg import LOW_CMD, LOW_STATE, seal
from ..robot.description import RobotDescription
from ..robot.model import RobotModel
from ..safety.safe_stop import StandingGravity
from ..sim.mujoco_sim import MujocoSimulator
from .imu import Imu
from .motors import MotorBus
from .noise import ImuNoise


class StandIn:
    """A described robot (with `motors` and `imu_link`) in MuJoCo behind its drives and sensors."""

    def __init__(
        self,
        desc: RobotDescription,
        robot: RobotModel,
        sim_dt: float = 1e-3,
        mode_machine: int = 5,
        imu_noise: ImuNoise | None = None,
        perturbation=None,
    ):
        if desc.imu_link is None:
            raise ValueError(f"robot {desc.name!r} describes no IMU (`imu_link`)")
        self.sim = MujocoSimulator(desc, robot.model, sim_dt, perturbation=perturbation)
        self.sim.reset(robot.standing_configuration())
        self.joint_q = robot.joint_q_indices(desc.actuated_joints)
        self.joint_v = robot.actuated_v_index
        self.bus = MotorBus(desc.motor_slots(), robot.torque_limit, mode_machine)
        self.imu = Imu(self.sim.model, desc.imu_link, imu_noise)
        self.applied = np.zeros(robot.nu)  # the drives' torques of the last step
        self.steps = 0
        self.leg_contacts = 0  # contacts between the legs so far (counted per physics step)

    def step(self) -> None:
        q, v = self.sim.state()
        self.applied = self.bus.torque(q[self.joint_q], v[self.joint_v])
        self.sim.set_torque(self.applied)
        self.sim.step(1)
        self.leg_contacts += self.sim.leg_contacts()
        self.steps += 1

    def lowstate(self) -> np.ndarray:
        """The `LOW_STATE` record a G1 would send now (tick: milliseconds of robot time)."""
        # after mj_step, MuJoCo's derived quantities (xquat, xmat, cvel) are those of the step's
        # start, one physics step behind qpos/qvel: the sensors read the state as it is now
        mujoco.mj_forward(self.sim.model, self.sim.data)
        q, v = self.sim.state()
        st = np.zeros((), LOW_STATE)
        st["tick"] = int(round(self.sim.time * 1e3)) & 0xFFFFFFFF
        quat, gyro, accel = self.imu.read(self.sim.data)
        imu = st["imu_state"]
        imu["quaternion"], imu["gyroscope"], imu["accelerometer"] = quat, gyro, accel
        imu["rpy"] = euler_zyx(self.sim.data.xmat[self.imu.body].reshape(3, 3))[::-1]  # roll, pitch, yaw
        self.bus.fill_state(st, q[self.joint_q], v[self.joint_v], self.applied)
        return st

    def ground_truth(self) -> dict:
        """Base pose and velocity (q, v, Pinocchio convention) and the contact wrenches: for judging
        estimates only."""
        q, v = self.sim.state()
        wrenches, others = self.sim.foot_contacts()
        return {"t": self.sim.time, "q": q, "v": v, "wrenches": wrenches, "other_contacts": others}


def hold_command(standin: StandIn, desc: RobotDescription, robot: RobotModel) -> np.ndarray:
    """A sealed LowCmd_ holding the standing posture: the description's stop gains around it and
    its static gravity torques on both feet as feed-forward (a robot's own stand mode)."""
    kp, kd, _ = desc.safe_stop_arrays()
    q0 = robot.standing_configuration()
    cmd = np.zeros((), LOW_CMD)
    cmd["mode_machine"] = standin.bus.mode_machine
    mc, slots = cmd["motor_cmd"], desc.motor_slots()
    mc["mode"][slots], mc["kp"][slots], mc["kd"][slots] = 1, kp, kd
    mc["q"][slots] = q0[standin.joint_q]
    mc["tau"][slots] = StandingGravity(robot)(q0)
    return seal(cmd)


class StandInLink:
    """The stand-in behind the gateway's `RobotLink` in this process, in lockstep: each command the
    drives take steps the stand-in by one state period and yields its next `lowstate`; a command
    they refuse steps nothing (so the next `receive` finds no state, as from a robot that went
    silent). For tests and offline runs; `safewbc robot-sim` is the same over DDS."""

    def __init__(self, standin: StandIn, state_period_s: float):
        self.standin = standin
        self.every = int(round(state_period_s / standin.sim.timestep))
        if self.every < 1 or abs(self.every * standin.sim.timestep - state_period_s) > 1e-9:
            raise ValueError(
                f"state period {state_period_s} s is not a whole number of {standin.sim.timestep} s steps"
            )
        self.pending: np.ndarray | None = standin.lowstate()

    def send(self, cmd: np.ndarray) -> None:
        if self.standin.bus.take(cmd):
            for _ in range(self.every):
                self.standin.step()
            self.pending = self.standin.lowstate()

    def receive(self, timeout_s: float) -> list[np.ndarray]:
        st, self.pending = self.pending, None
        return [] if st is None else [st]
