"""Arms under a fist-height barrier (paper IV-B, eqs. 33-34)."""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import Field

from ..barrier_specs import FramePositionSpec
from ..robot.model import RobotModel
from .base import (
    Check,
    Experiment,
    RunConfig,
    ScenarioPlanner,
    TaskReference,
    at_least,
    at_most,
    common_checks,
    fmt,
    tracking_checks,
)


class ArmsConfig(RunConfig):
    """Arm motion with a fist-height limit (paper IV-B, eq. 33) on G1.

    Both arms get the same sinusoid (period 10 s as in the paper) on shoulder pitch and elbow; on
    G1 these joints have mirror-symmetric axes, so equal angles are the mirrored motion. Only the
    left fist carries the barrier h = fist_limit - p_z^L >= 0 (p_z in the torso frame); the right
    fist's h is observed (measured, not enforced).
    """

    scenario: Literal["arms"] = "arms"
    duration: float = Field(30.0, gt=0, le=3600)
    period: float = Field(10.0, gt=0, description="s; paper sin(pi tau / 5)")
    shoulder_pitch_amplitude: float = Field(
        -0.6, ge=-1.5, le=1.5, description="rad (negative raises the arm forward)"
    )
    elbow_amplitude: float = Field(-0.4, ge=-1.0, le=1.0, description="rad")
    fist_frame_left: str = "left_rubber_hand"
    fist_frame_right: str = "right_rubber_hand"
    base_frame: str = "torso_link"
    barrier_margin: float = Field(
        0.008, ge=0, le=0.05, description="m the controller keeps below the fist limit (room for model error)"
    )
    fist_limit: float = Field(0.07, description="m: p_z^L <= fist_limit in the base frame (the paper's -c)")

    def default_barriers(self, standing_com_z: float) -> list:
        return [
            FramePositionSpec(
                name="left_fist_height",
                frame=self.fist_frame_left,
                relative_to=self.base_frame,
                axis="z",
                max=self.fist_limit,
                margin=self.barrier_margin,
            ),
            FramePositionSpec(
                name="right_fist_height",
                frame=self.fist_frame_right,
                relative_to=self.base_frame,
                axis="z",
                max=self.fist_limit,
                enforce=False,
            ),
        ]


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


class Arms(Experiment):
    name = "arms"
    config = ArmsConfig
    planner = ArmsPlanner
    suite_overrides = {"duration": 30.0}

    def checks(self, s, cfg) -> list[Check]:
        h_left, h_right = s.barrier_h_min("left_fist_height"), s.barrier_h_min("right_fist_height")
        return (
            common_checks(s, cfg)
            + [
                Check(
                    "left fist h >= -1 mm (enforced)", at_least(h_left, -0.001), f"h_min {fmt(h_left, 'm')}"
                ),
                Check(
                    "right fist crosses by >= 2 cm (observed)",
                    at_most(h_right, -0.02),
                    f"h_min {fmt(h_right, 'm')}",
                ),
            ]
            + tracking_checks(s)
        )
