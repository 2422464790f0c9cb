"""Safe sets as configuration: what a user writes in a scenario to declare a barrier.

Pure data (pydantic), shared by the controller (which enforces them through A-ECBF rows) and by
the safety monitor (which evaluates h independently from measurements). Each spec has a `type`:

| type              | h(x) >= 0                                                      | r_b |
|-------------------|----------------------------------------------------------------|-----|
| frame_position    | bound on frame's position along an axis of `relative_to` (or world) | 2 |
| frame_distance    | side·(position of `frame` along `axis` of `from_frame`) >= min | 2   |
| swing_clearance   | swing sole stays `min` to its side of the stance sole (y)      | 2   |
| com_height        | CoM height above `min` / below `max`                           | 2   |
| torso_tilt        | tilt of the frame's z axis from vertical <= max_tilt           | 2   |
| joint_limits      | q_min + margin <= q <= q_max - margin for each listed joint    | 2   |
| angular_momentum  | |k_G| <= max_norm, centroidal angular momentum                 | 1   |
| self_collision    | distance between two spheres on two frames >= r_a + r_b + margin | 2 |
"""

from __future__ import annotations

from typing import Annotated, ClassVar, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, model_validator

from .physics import Domain


class _BarrierBase(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)

    name: str = Field(min_length=1)
    poles: list[float] | None = Field(None, description="p_1..p_r (> 0); default 10 for each")
    auto_poles: bool = Field(
        False, description="raise poles that violate Theorem 1 to their bound instead of failing"
    )
    mode: Literal["hard", "soft"] = "hard"
    slack_weight: float = Field(
        1e4,
        gt=0,
        description=(
            "soft mode: cost weight of the slack squared (slack in units of h^(r); "
            "larger values stall the solver)"
        ),
    )
    enforce: bool = Field(True, description="False: only observed (measured and reported), not in the QP")
    margin: float = Field(
        0.0,
        ge=0,
        description="the controller keeps h >= margin (units of h): room for a robot that is not its model; "
        "the monitor and the summary still judge h >= 0",
    )
    domains: list[Domain] = Field(default_factory=lambda: [Domain.DOUBLE, Domain.SINGLE])

    # mirrors the built barrier class's r (the source of truth; build_barriers checks), needs no robot
    relative_degree: ClassVar[int] = 2

    def default_poles(self) -> list[float]:
        return self.poles if self.poles is not None else [10.0] * self.relative_degree

    @model_validator(mode="after")
    def _poles_len(self):
        if self.poles is not None and len(self.poles) != self.relative_degree:
            raise ValueError(
                f"barrier {self.name!r}: relative degree {self.relative_degree} needs "
                f"{self.relative_degree} poles, got {len(self.poles)}"
            )
        return self


class _OneSided(_BarrierBase):
    min: float | None = None
    max: float | None = None

    @model_validator(mode="after")
    def _exactly_one(self):
        if (self.min is None) == (self.max is None):
            raise ValueError(f"barrier {self.name!r}: give exactly one of min or max")
        return self


class FramePositionSpec(_OneSided):
    type: Literal["frame_position"] = "frame_position"
    frame: str
    relative_to: str | None = Field(
        None, description="frame whose axes and origin the position is taken in; None = world"
    )
    axis: Literal["x", "y", "z"] = "z"


class FrameDistanceSpec(_BarrierBase):
    type: Literal["frame_distance"] = "frame_distance"
    frame: str
    from_frame: str
    axis: Literal["x", "y", "z"] = "y"
    side: Literal[1, -1] = 1
    min: float


class SwingClearanceSpec(_BarrierBase):
    """Single support: the swing sole stays at least `min` to its own side of the stance sole,
    h = side · (p_swing - p_stance) · e_y(stance) - min  (paper IV-D, h = y_sw - d >= 0);
    the frames follow the contact schedule."""

    type: Literal["swing_clearance"] = "swing_clearance"
    min: float = Field(ge=0)


class ComHeightSpec(_OneSided):
    type: Literal["com_height"] = "com_height"


class TorsoTiltSpec(_BarrierBase):
    type: Literal["torso_tilt"] = "torso_tilt"
    frame: str | None = Field(None, description="default: the robot's torso frame")
    max_tilt: float = Field(gt=0, lt=3.1)


class JointLimitsSpec(_BarrierBase):
    type: Literal["joint_limits"] = "joint_limits"
    joints: list[str] | Literal["all"] = "all"
    margin: float = Field(0.02, ge=0, description="rad inside the URDF limits")


class AngularMomentumSpec(_BarrierBase):
    type: Literal["angular_momentum"] = "angular_momentum"
    relative_degree: ClassVar[int] = 1  # = AngularMomentumBarrier.relative_degree
    max_norm: float = Field(gt=0, description="kg m^2/s")


class SelfCollisionSpec(_BarrierBase):
    type: Literal["self_collision"] = "self_collision"
    frame_a: str
    frame_b: str
    radius_a: float = Field(gt=0)
    radius_b: float = Field(gt=0)
    margin: float = Field(0.0, ge=0)


BarrierSpec = Annotated[
    Union[
        FramePositionSpec,
        FrameDistanceSpec,
        SwingClearanceSpec,
        ComHeightSpec,
        TorsoTiltSpec,
        JointLimitsSpec,
        AngularMomentumSpec,
        SelfCollisionSpec,
    ],
    Field(discriminator="type"),
]
BARRIER_TYPES = [
    "frame_position",
    "frame_distance",
    "swing_clearance",
    "com_height",
    "torso_tilt",
    "joint_limits",
    "angular_momentum",
    "self_collision",
]
