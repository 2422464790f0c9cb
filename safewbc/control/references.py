"""What the planner decides for one control tick: the task references and the contact schedule.

Plain data, no solver: the planner process and the wire codec (`runtime/wire.py`) import it
without loading ProxSuite or the QP.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np


@dataclass
class TaskReference:
    """Desired output y_d and its derivatives ẏ_d, ÿ_d (eq. 15); None derivatives are zero."""

    pos: np.ndarray
    vel: np.ndarray | None = None
    acc: np.ndarray | None = None

    def advanced(self, dt: float) -> "TaskReference":
        """The reference `dt` seconds later, held to second order: y_d + ẏ_d dt + ÿ_d dt²/2,
        ẏ_d + ÿ_d dt, ÿ_d (exact for a trajectory of constant ÿ_d over dt)."""
        if dt == 0.0 or (self.vel is None and self.acc is None):
            return self
        pos = np.asarray(self.pos, float)
        vel = np.zeros_like(pos) if self.vel is None else np.asarray(self.vel, float)
        if self.acc is None:
            return TaskReference(pos + vel * dt, vel, None)
        acc = np.asarray(self.acc, float)
        return TaskReference(pos + (vel + 0.5 * dt * acc) * dt, vel + dt * acc, acc)


@dataclass
class References:
    """Everything the planner decides for one tick."""

    contacts: tuple[str, ...]
    com: TaskReference
    torso: TaskReference
    arms: TaskReference | None = None
    # swing foot frame -> (position reference, desired rotation matrix)
    swing_foot: dict[str, tuple[TaskReference, np.ndarray]] = field(default_factory=dict)
    com_axes: tuple[bool, bool, bool] = (True, True, True)  # walking: only the height is a task
    # N: upper bounds on the normal forces, blending (un)loading at contact switches
    contact_force_max: dict[str, float] = field(default_factory=dict)
    # joint -> share of its motor limit this tick (else 1); 0 = passive (ALIP's stance ankle)
    torque_fraction: dict[str, float] = field(default_factory=dict)

    def advanced(self, dt: float) -> "References":
        """These references `dt` seconds later: every task reference held to second order
        (`TaskReference.advanced`; a swing foot's rotation as it is), the contact schedule, the
        force bounds and the torque shares as they are. For references older than the state they
        are applied to (realtime: the planner answered an earlier state)."""
        if dt == 0.0:
            return self
        return replace(
            self,
            com=self.com.advanced(dt),
            torso=self.torso.advanced(dt),
            arms=None if self.arms is None else self.arms.advanced(dt),
            swing_foot={f: (r.advanced(dt), rot) for f, (r, rot) in self.swing_foot.items()},
        )


@dataclass
class GaitState:
    """A walking planner's step in progress (`WalkPlanner.gait_state`): what another planner
    needs to finish it (`WalkPlanner.take_over`, the gateway's balance stop). Phases as `Phase`."""

    phase: str
    stance: str
    previous_stance: str
    phase_t0: float
    x: float
    step_T: float
    x_anchor: tuple[float, float]
    swing_start: list[float]
    target: list[float]
    stance_pos: list[float]
    ground_z: float
    yaw: float
