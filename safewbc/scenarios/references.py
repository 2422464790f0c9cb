"""Task references of the double-support experiments (paper IV-A), as functions of time.

A planner owns the scenario's reference trajectories and the contact schedule; the controller only
sees `References`. During the first `settle_s` seconds the references blend (quintic) from the
standing posture to the scenario's start point, so no reference step hits the controller.
"""

from __future__ import annotations

import math

import numpy as np

from ..control.controller import References, TaskReference
from ..robot.model import RobotModel
from .config import ArmsConfig, BowConfig, RunConfig, SquatConfig


def smoothstep5(x: float) -> tuple[float, float, float]:
    """Quintic 0 -> 1 on [0, 1] with zero end velocities/accelerations: (s, ds/dx, d2s/dx2)."""
    if x <= 0:
        return 0.0, 0.0, 0.0
    if x >= 1:
        return 1.0, 0.0, 0.0
    return (
        10 * x**3 - 15 * x**4 + 6 * x**5,
        30 * x**2 - 60 * x**3 + 30 * x**4,
        60 * x - 180 * x**2 + 120 * x**3,
    )


class ScenarioPlanner:
    """Base planner: standing posture, support centre and the blend-in from standing."""

    def __init__(self, cfg: RunConfig, robot: RobotModel):
        self.cfg = cfg
        self.robot = robot
        self.q0 = robot.standing_configuration()
        robot.update(self.q0, np.zeros(robot.nv))
        self.com0 = robot.com().copy()
        soles = [robot.placement(f).translation for f in robot.contact_frame_ids.values()]
        self.support_center = np.mean(soles, axis=0)
        self.contacts = tuple(robot.contact_frame_ids)
        self.height0 = float(self.com0[2] - self.support_center[2])
        arm_idx = robot.joint_q_indices(robot.desc.arm_joints) if robot.desc.arm_joints else np.zeros(0, int)
        self.arms0 = self.q0[arm_idx]

    def _blend(self, t: float, start: np.ndarray, goal: np.ndarray) -> TaskReference:
        T = self.cfg.settle_s
        if T <= 0 or t >= T:
            return TaskReference(goal.copy(), np.zeros(3), np.zeros(3))
        s, ds, dds = smoothstep5(t / T)
        d = goal - start
        return TaskReference(start + s * d, ds / T * d, dds / T**2 * d)

    def com_reference(self, t: float) -> TaskReference:
        raise NotImplementedError

    def torso_reference(self, t: float) -> TaskReference:
        return TaskReference(np.zeros(3), np.zeros(3), np.zeros(3))

    def arms_reference(self, t: float) -> TaskReference:
        return TaskReference(self.arms0, np.zeros_like(self.arms0), np.zeros_like(self.arms0))

    def references(self, t: float, q=None, v=None, wrenches=None) -> References:
        """References at time t; reactive planners (walking) also use the measured state."""
        return References(
            contacts=self.contacts,
            com=self.com_reference(t),
            torso=self.torso_reference(t),
            arms=self.arms_reference(t),
        )


class SquatPlanner(ScenarioPlanner):
    """CoM reference of eq. (32), scaled by s = H0 / nominal_height (see SquatConfig)."""

    cfg: SquatConfig

    def __init__(self, cfg: SquatConfig, robot: RobotModel):
        super().__init__(cfg, robot)
        self.scale = self.height0 / cfg.nominal_height
        c = self.support_center
        self.start = np.array([c[0] + self.scale * cfg.x_offset, c[1], self.com0[2]])

    def com_reference(self, t: float) -> TaskReference:
        cfg, s = self.cfg, self.scale
        if t < cfg.settle_s:
            return self._blend(t, self.com0, self.start)
        tau = t - cfg.settle_s
        e = math.exp(-tau)
        w = cfg.omega
        z = -s * cfg.depth * (1 - e) + s * cfg.amplitude * math.sin(w * tau)
        zd = -s * cfg.depth * e + s * cfg.amplitude * w * math.cos(w * tau)
        zdd = s * cfg.depth * e - s * cfg.amplitude * w * w * math.sin(w * tau)
        return TaskReference(self.start + np.array([0, 0, z]), np.array([0, 0, zd]), np.array([0, 0, zdd]))


class BowPlanner(ScenarioPlanner):
    """Torso pitch triangle 0 -> peak -> 0 with the CoM held over the support centre."""

    cfg: BowConfig

    def __init__(self, cfg: BowConfig, robot: RobotModel):
        super().__init__(cfg, robot)
        c = self.support_center
        self.com_goal = np.array([c[0], c[1], c[2] + cfg.com_height_ratio * self.height0])

    def com_reference(self, t: float) -> TaskReference:
        return self._blend(t, self.com0, self.com_goal)

    def torso_reference(self, t: float) -> TaskReference:
        cfg = self.cfg
        tau = t - cfg.settle_s
        T = cfg.ramp_s
        rate = cfg.peak_pitch / T
        if tau <= 0 or tau >= 2 * T:
            pitch, pitch_d = 0.0, 0.0
        elif tau < T:
            pitch, pitch_d = rate * tau, rate
        else:
            pitch, pitch_d = rate * (2 * T - tau), -rate
        return TaskReference(np.array([0.0, pitch, 0.0]), np.array([0.0, pitch_d, 0.0]), np.zeros(3))


class ArmsPlanner(ScenarioPlanner):
    """Paper IV-B on G1: shoulder pitch and elbow of both arms follow q0 + A sin(2 pi tau / period);
    CoM held over the support centre, torso upright."""

    cfg: ArmsConfig

    def __init__(self, cfg: ArmsConfig, robot: RobotModel):
        super().__init__(cfg, robot)
        c = self.support_center
        self.com_goal = np.array([c[0], c[1], self.com0[2]])
        arm = robot.desc.arm_joints
        self.amplitude = np.zeros(len(arm))
        for i, j in enumerate(arm):
            if j.endswith("shoulder_pitch_joint"):
                self.amplitude[i] = cfg.shoulder_pitch_amplitude
            elif j.endswith("elbow_joint"):
                self.amplitude[i] = cfg.elbow_amplitude

    def com_reference(self, t: float) -> TaskReference:
        return self._blend(t, self.com0, self.com_goal)

    def arms_reference(self, t: float) -> TaskReference:
        tau = max(0.0, t - self.cfg.settle_s)
        w = 2 * math.pi / self.cfg.period
        s, c = math.sin(w * tau), math.cos(w * tau)
        return TaskReference(
            self.arms0 + self.amplitude * s, self.amplitude * w * c, -self.amplitude * w * w * s
        )


PLANNERS = {"squat": SquatPlanner, "bow": BowPlanner, "squat_com_floor": SquatPlanner, "arms": ArmsPlanner}


def make_planner(cfg: RunConfig, robot: RobotModel) -> ScenarioPlanner:
    if cfg.scenario in ("walk", "push"):
        from .walking import WalkPlanner

        return WalkPlanner(cfg, robot)
    return PLANNERS[cfg.scenario](cfg, robot)
