"""The gateway's balance stop: finish the step in progress and stand, when a walking robot loses
its planner, its wbc or its monitor.

A joint-PD hold (`safe_stop.SafeStop`) keeps a robot up only on both feet: in single support the
held posture is an inverted pendulum on one sole and falls within a second. So while the robot
steps, the gateway's safe stop starts here (IEC 60204-1 stop category 2: drives powered):

1. a planner and a whole-body controller of the gateway's own (the library's `WalkPlanner` and
   `WholeBodyController`, the same QP, barriers and limits as the wbc's) take over from the last
   gait the planner published (`TaskReferences.gait`; or, without one, from the measured contact
   forces: `WalkPlanner.take_over`);
2. the step in progress lands at the stop placement (the capture point midway between the feet,
   within reach of the planned target), and the touchdown begins STAND: both feet, the CoM brought
   to rest over their middle in `stand_s`;
3. once the CoM has been at rest (speed < `REST_SPEED`) for `REST_S` in STAND, the gateway hands
   over to the hold stop (joint PD on the posture it stands in, no crouch: the feet are not where
   the crouch posture puts them). A tick whose QP does not solve hands over at once (the hold is
   the better last resort than the QP's damping fallback).

Nothing here depends on the simulator or on Zenoh: the gateway calls `begin`, then `torque` once
per control period, and `done` to know when to hand over.
"""

from __future__ import annotations

import numpy as np

from ..control.controller import WholeBodyController
from ..control.references import GaitState
from ..experiments.alip import Phase, WalkPlanner
from ..robot.model import RobotModel

REST_SPEED = 0.05  # m/s: CoM speed below which the robot counts as at rest
REST_S = 0.3  # s at rest in STAND before the hold takes over


class BalanceStop:
    """Finish the step and stand, with a planner and a controller of its own (see module doc)."""

    def __init__(self, cfg, desc, specs):
        """`cfg`: the run's walking configuration (`WalkConfig`); `specs`: the run's barriers."""
        self.robot = RobotModel(desc)
        self.cfg, self.desc, self.specs = cfg, desc, specs
        self.ctrl = WholeBodyController(desc, robot=self.robot, barriers=specs, **cfg.controller_options())
        self.planner: WalkPlanner | None = None
        self.rest_since: float | None = None
        self.failed: str | None = None  # why it handed over early (a QP that did not solve)

    def warm_up(self, q: np.ndarray) -> None:
        """One solve on the standing robot at start-up, so the first real one is not the slowest."""
        planner = WalkPlanner(self.cfg, self.robot)
        zero = np.zeros(self.robot.nv)
        self.ctrl.compute(q, zero, planner.references(0.0, q, zero, None))

    def begin(self, t: float, q, v, wrenches: dict, gait: GaitState | None) -> str:
        """Take over at time t; returns what it does (for the gateway's status reason)."""
        self.planner = WalkPlanner(self.cfg, self.robot)
        self.planner.take_over(t, q, v, wrenches, gait)
        self.rest_since, self.failed = None, None
        p = self.planner
        if p.phase == Phase.SINGLE:
            return f"finishing the step on {p.stance} ({'planned' if gait is not None else 'from contacts'})"
        return "standing on both feet"

    def torque(self, t: float, q, v, wrenches: dict) -> np.ndarray | None:
        """This control period's torque, or None when the QP failed (hand over to the hold)."""
        refs = self.planner.references(t, q, v, wrenches)
        out = self.ctrl.compute(q, v, refs)
        if not out.ok:
            self.failed = f"balance QP failed at t={t:.3f} s ({out.status})"
            return None
        p = self.planner
        standing = p.phase == Phase.STAND and t - p.phase_t0 >= self.cfg.stand_s
        if standing and np.linalg.norm(self.robot.com_velocity()) < REST_SPEED:
            self.rest_since = t if self.rest_since is None else self.rest_since
        else:
            self.rest_since = None
        return out.torque

    def done(self, t: float) -> bool:
        """At rest on both feet long enough for the hold stop to take over."""
        return self.rest_since is not None and t - self.rest_since >= REST_S
