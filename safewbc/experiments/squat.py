"""Squat (paper IV-A, eq. 32) and the squat under a CoM-height floor barrier."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from ..barrier_specs import ComHeightSpec
from ..robot.model import RobotModel
from .base import (
    Check,
    Experiment,
    RunConfig,
    ScenarioPlanner,
    TaskReference,
    at_least,
    axes_at_most,
    common_checks,
    fmt,
    tracking_checks,
)


class SquatConfig(RunConfig):
    """Paper eq. (32) scaled by s = H0 / 1 m (H0: the robot's standing CoM height).

    p_d(tau) = [x_c + s x_off, y_c, H0 - s depth (1 - e^-tau) + s amplitude sin(omega tau)],
    (x_c, y_c) the centre between the soles, tau = t - start.
    """

    scenario: Literal["squat"] = "squat"
    depth: float = Field(0.12, ge=0, le=0.3, description="paper 0.12 m for a 1 m CoM height")
    amplitude: float = Field(0.03, ge=0, le=0.1, description="paper 0.03 m")
    omega: float = Field(3.141592653589793, gt=0, le=20, description="rad/s; paper pi")
    x_offset: float = Field(-0.02, ge=-0.1, le=0.1, description="paper -0.02 m")
    nominal_height: float = Field(1.0, gt=0, description="CoM height the paper's numbers refer to (Digit), m")


class SquatComFloorConfig(SquatConfig):
    """The squat with a CoM-height floor (barrier) set above the reference's lowest point."""

    scenario: Literal["squat_com_floor"] = "squat_com_floor"
    barrier_margin: float = Field(
        0.008, ge=0, le=0.05, description="m the controller keeps above the CoM floor (room for model error)"
    )
    floor_drop: float = Field(
        0.085, gt=0, le=0.3, description="CoM floor this far below the standing CoM height, m"
    )

    def default_barriers(self, standing_com_z: float) -> list:
        return [
            ComHeightSpec(name="com_floor", min=standing_com_z - self.floor_drop, margin=self.barrier_margin)
        ]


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


class Squat(Experiment):
    name = "squat"
    config = SquatConfig
    planner = SquatPlanner
    suite_overrides = {"duration": 20.0}

    def checks(self, s, cfg) -> list[Check]:
        return common_checks(s, cfg) + tracking_checks(s)


class SquatComFloor(Experiment):
    name = "squat_com_floor"
    config = SquatComFloorConfig
    planner = SquatPlanner
    suite_overrides = {"duration": 20.0}

    def checks(self, s, cfg) -> list[Check]:
        h = s.barrier_h_min("com_floor")
        away = s.tasks.com_away_from_floor
        rmse = away.rmse if away is not None else None
        return common_checks(s, cfg) + [
            Check("CoM floor h >= -1 mm", at_least(h, -0.001), f"h_min {fmt(h, 'm')}"),
            Check("CoM RMSE <= 5 mm away from the floor", axes_at_most(rmse, 0.005), fmt(rmse, "mm", 1e3, 2)),
        ]
