"""What the gateway core needs from a robot, and nothing else.

The gateway (`services/sim/gateway.py`) owns everything a deployment's safety depends on: the
topics, input validation, the watchdog, the safe stop and its ramp, the e-stop latch, the re-arm
rules and torque clipping. A backend owns the robot: it measures and it actuates. Today's backend
is MuJoCo (`MujocoBackend`); a hardware backend speaks the robot's own protocol behind the same
few methods, so the safety behaviour above is the same code for both.

Conventions (as the `state` message, docs/gateway-contract.md): q, v in Pinocchio's convention
of the robot description; torques in the description's actuated-joint order, already clipped to
the limits by the core; contact wrenches in the world frame about each sole site.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import numpy as np

from ..safety.safe_stop import DrivePD


class RobotSilent(RuntimeError):
    """A hardware robot sent no genuine state within its timeout: the gateway cannot act on it."""


class GatewayBackend(ABC):
    """A robot the gateway core drives, one physics step (`step_s`) at a time."""

    step_s: float  # the period of one `step` (s); the control period is a whole number of them
    paced_by_robot = False  # True: `step` lasts until the robot's next state (the gateway never sleeps)
    estimated: tuple[str, ...] = ()  # `RobotState.estimated`: the field groups that are estimates
    # s from a torque handed to `step` to it acting that the gateway cannot see (a simulated
    # command delay; a robot's own bus and driver latency where it is known)
    added_command_delay_s: float = 0.0

    @property
    @abstractmethod
    def time(self) -> float:
        """Robot time (s) of the newest measurement."""

    @abstractmethod
    def state(self) -> tuple[np.ndarray, np.ndarray]:
        """(q, v) of the newest measurement."""

    @abstractmethod
    def foot_contacts(self) -> tuple[dict[str, np.ndarray], int]:
        """(contact wrench per contact frame of the description, floor contacts on other bodies)."""

    @abstractmethod
    def step(self, torque: np.ndarray, pd: DrivePD | None = None) -> None:
        """Apply `torque` (held) for one step; return with the measurements of the step's end.

        `pd`, when given, is the joint PD law `torque` contains at the newest measurement (a safe
        stop's). A robot whose drives run PD loops of their own gives it to them, with the rest as
        feed-forward: the drives then react to the motion within the step, and keep doing so if
        the gateway falls silent. A backend stepped at the physics rate may ignore it (the core
        recomputes the torque every step)."""

    def park(self, torque: np.ndarray, pd: DrivePD) -> None:
        """The run is over: leave the robot with this stop command (`torque` at the newest
        measurement with the PD law it contains). A robot whose drives keep their last command
        keeps this one; a simulation ends with the run (the default does nothing)."""

    def leg_contacts(self) -> int:
        """Contacts between the legs during the last step (0 for a robot that cannot sense them)."""
        return 0

    def report(self) -> dict:
        """What the backend adds to the run's `LoopReport` (its fields), at the end of the run."""
        return {}
