"""What the planner decides for one control tick: the task references and the contact schedule.

Plain data, no solver: the planner process and the wire codec (`runtime/wire.py`) import it
without loading ProxSuite or the QP.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


@dataclass
class TaskReference:
    """Desired output y_d and its derivatives ẏ_d, ÿ_d (eq. 15); None derivatives are zero."""

    pos: np.ndarray
    vel: np.ndarray | None = None
    acc: np.ndarray | None = None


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
