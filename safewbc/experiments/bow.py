"""Bow (paper IV-A): a torso-pitch triangle with the CoM held over the support centre."""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field

from ..robot.model import RobotModel
from .base import (
    Check,
    Experiment,
    RunConfig,
    ScenarioPlanner,
    TaskReference,
    at_most,
    axes_at_most,
    common_checks,
    fmt,
)


class BowConfig(RunConfig):
    """Torso pitch triangle: 0 -> peak over `ramp_s`, back to 0 over `ramp_s` (paper IV-A)."""

    scenario: Literal["bow"] = "bow"
    duration: float = Field(8.0, gt=0, le=3600)
    peak_pitch: float = Field(0.45, gt=-0.8, lt=0.8, description="rad")
    ramp_s: float = Field(3.0, gt=0, description="seconds up (and down)")
    com_height_ratio: float = Field(0.95, gt=0.7, le=1.05, description="paper z = 0.95 for a 1 m robot")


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


class Bow(Experiment):
    name = "bow"
    config = BowConfig
    planner = BowPlanner
    suite_overrides = {"duration": 8.0}

    def checks(self, s, cfg) -> list[Check]:
        torso, com = s.tasks.torso.rmse, s.tasks.com.rmse
        pitch = torso[1] if isinstance(torso, list) else None
        horizontal = com[:2] if isinstance(com, list) else None
        return common_checks(s, cfg) + [
            Check("torso pitch RMSE <= 0.03 rad", at_most(pitch, 0.03), fmt(pitch, "rad")),
            Check(
                "CoM horizontal RMSE <= 1 cm", axes_at_most(horizontal, 0.01), fmt(horizontal, "mm", 1e3, 2)
            ),
        ]
