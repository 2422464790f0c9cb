"""MuJoCo as the gateway's robot: ground-truth measurements, the scenario's pushes, leg contacts."""

from __future__ import annotations

import numpy as np

from ..sim.mujoco_sim import MujocoSimulator
from ..sim.pushes import PushInjector
from .backend import DrivePD, GatewayBackend


class MujocoBackend(GatewayBackend):
    """`MujocoSimulator` stepped one physics step per `step`, with the scenario's pushes applied
    before each step and the contacts between the legs read after it."""

    def __init__(self, sim: MujocoSimulator, pushes: PushInjector):
        self.sim, self.pushes = sim, pushes
        self.step_s = sim.timestep
        self.added_command_delay_s = sim.command_delay_steps * sim.timestep
        self._leg_contacts = 0

    @classmethod
    def for_run(cls, stack, cfg, desc, robot) -> "MujocoBackend":
        """The simulator of a run configuration (`RunConfig`), reset to the standing pose; the
        stack's (`StackConfig`, may be None) hidden delay added to the configured one."""
        hidden = stack.sim_hidden_command_delay_steps if stack is not None else 0
        sim = MujocoSimulator(
            desc,
            robot.model,
            cfg.sim_dt,
            cfg.floor_friction,
            cfg.sim_perturbation,
            cfg.command_delay_steps + hidden,
        )
        sim.reset(robot.standing_configuration())
        return cls(sim, PushInjector(cfg.pushes))

    @property
    def time(self) -> float:
        return self.sim.time

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.sim.state()

    def foot_contacts(self) -> tuple[dict[str, np.ndarray], int]:
        return self.sim.foot_contacts()

    def step(self, torque: np.ndarray, pd: DrivePD | None = None) -> None:
        # stepped at the physics rate: the core's torque is recomputed every step (pd not needed)
        self.sim.set_torque(torque)
        self.pushes(self.sim, self.sim.time)
        self.sim.step(1)
        self._leg_contacts = self.sim.leg_contacts()

    def leg_contacts(self) -> int:
        return self._leg_contacts

    def report(self) -> dict:
        return {"pushes": self.pushes.log}
