"""Scenario configurations: pydantic models with `--set key=value` overrides.

Every scenario has common run settings (robot, duration, simulation and control rates, settling
time) plus its own parameters. Unknown keys and out-of-range values are errors naming the field.
"""

from __future__ import annotations

from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from ..barrier_specs import BarrierSpec


class ConfigError(ValueError):
    """A scenario name, key or value is invalid."""


class PushSpec(BaseModel):
    """An external force on a body during [t0, t0 + duration) (scenario event applied by the simulator).

    With `toward_stance`, t0 is the first moment at or after `t` when exactly one foot carries
    load, and the force is `magnitude` N along world y from the unloaded (swing) foot toward the
    loaded (stance) foot — the push that drives the swing foot toward the stance leg (IV-D)."""

    model_config = ConfigDict(extra="forbid", frozen=True)
    t: float = Field(ge=0)
    duration: float = Field(gt=0, le=5)
    force: tuple[float, float, float] = Field((0.0, 0.0, 0.0), description="N, world frame")
    toward_stance: bool = False
    magnitude: float = Field(0.0, ge=0)
    body: str = "torso_link"


class RunConfig(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)

    scenario: str
    robot: str = "g1"
    duration: float = Field(20.0, gt=0, le=3600, description="simulated seconds")
    sim_dt: float = Field(1e-3, gt=0, le=1e-3, description="MuJoCo time step, s (1 kHz or finer)")
    control_hz: float = Field(
        500.0, gt=0, le=2000, description="controller rate; must divide the physics rate"
    )
    settle_s: float = Field(1.0, ge=0, description="settling time: references blend in, metrics start after")
    floor_friction: float = Field(
        1.0, gt=0, description="MuJoCo floor friction (the controller uses the robot's mu)"
    )
    formulation: Literal["reduced", "full"] = Field(
        "reduced", description="QP formulation (same solution; reduced is faster)"
    )
    barriers: list[BarrierSpec] | None = Field(None, description="safe sets; None = the scenario's defaults")
    disabled_barriers: list[str] = Field(default_factory=list, description="names of barriers to leave out")
    pushes: list[PushSpec] = Field(
        default_factory=list, description="external pushes applied by the simulator"
    )

    def default_barriers(self, standing_com_z: float) -> list:
        """The scenario's safe sets; `standing_com_z` is the robot's standing CoM height (m)."""
        return []

    def effective_barriers(self, standing_com_z: float = 0.0) -> list:
        """The barriers of this run: explicit list or the scenario's defaults, minus disabled ones."""
        specs = self.default_barriers(standing_com_z) if self.barriers is None else list(self.barriers)
        names = {b.name for b in specs}
        if unknown := [n for n in self.disabled_barriers if n not in names]:
            raise ValueError(
                f"disabled_barriers names unknown barriers {unknown}; configured: {sorted(names)}"
            )
        return [b for b in specs if b.name not in self.disabled_barriers]

    @model_validator(mode="after")
    def _barrier_names(self):
        specs = self.effective_barriers()
        names = [b.name for b in specs]
        if len(set(names)) != len(names):
            raise ValueError(f"barrier names must be unique, got {names}")
        return self

    @model_validator(mode="after")
    def _rates(self):
        ratio = 1.0 / (self.sim_dt * self.control_hz)
        if ratio < 1 - 1e-9 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError(
                f"control_hz ({self.control_hz}) must divide the physics rate 1/sim_dt ({1 / self.sim_dt:g} Hz)"
            )
        return self

    @property
    def decimation(self) -> int:
        return int(round(1.0 / (self.sim_dt * self.control_hz)))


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


class BowConfig(RunConfig):
    """Torso pitch triangle: 0 -> peak over `ramp_s`, back to 0 over `ramp_s` (paper IV-A)."""

    scenario: Literal["bow"] = "bow"
    duration: float = Field(8.0, gt=0, le=3600)
    peak_pitch: float = Field(0.45, gt=-0.8, lt=0.8, description="rad")
    ramp_s: float = Field(3.0, gt=0, description="seconds up (and down)")
    com_height_ratio: float = Field(0.95, gt=0.7, le=1.05, description="paper z = 0.95 for a 1 m robot")


class SquatComFloorConfig(SquatConfig):
    """The squat with a CoM-height floor (barrier) set above the reference's lowest point."""

    scenario: Literal["squat_com_floor"] = "squat_com_floor"
    floor_drop: float = Field(
        0.085, gt=0, le=0.3, description="CoM floor this far below the standing CoM height, m"
    )

    def default_barriers(self, standing_com_z: float) -> list:
        from ..barrier_specs import ComHeightSpec

        return [ComHeightSpec(name="com_floor", min=standing_com_z - self.floor_drop)]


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
    fist_limit: float = Field(0.07, description="m: p_z^L <= fist_limit in the base frame (the paper's -c)")

    def default_barriers(self, standing_com_z: float) -> list:
        from ..barrier_specs import FramePositionSpec

        return [
            FramePositionSpec(
                name="left_fist_height",
                frame=self.fist_frame_left,
                relative_to=self.base_frame,
                axis="z",
                max=self.fist_limit,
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


class VelocityChange(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    t: float = Field(ge=0)
    vx: float
    vy: float = 0.0
    yaw_rate: float = 0.0


class WalkConfig(RunConfig):
    """ALIP walking (paper IV-C) scaled to G1. Digit's T = 0.35 s, H = 0.9 m; G1: see defaults."""

    scenario: Literal["walk"] = "walk"
    duration: float = Field(20.0, gt=0, le=3600)
    vx: float = Field(0.2, ge=-0.4, le=0.5, description="forward speed command, m/s")
    vy: float = Field(0.0, ge=-0.2, le=0.2, description="lateral speed command, m/s")
    yaw_rate: float = Field(0.0, ge=-0.5, le=0.5, description="rad/s")
    velocity_changes: list[VelocityChange] = Field(
        default_factory=list, description="scheduled velocity commands"
    )
    max_vx: float = Field(0.5, gt=0, description="limit for velocity commands over cmd_vel")
    max_vy: float = Field(0.2, gt=0)
    max_yaw_rate: float = Field(0.5, gt=0)
    step_period: float = Field(0.4, ge=0.2, le=1.0, description="single-support duration T, s")
    ds_period: float = Field(0.02, ge=0.0, le=0.3, description="double-support force-blending window, s")
    drift_gain: float = Field(
        0.2, ge=0, le=5, description="1/s: lateral velocity correction toward the commanded path"
    )
    step_integral_gain: float = Field(
        0.3, ge=0, le=1, description="per-step integral gain on the measured speed and step width"
    )
    com_height: float = Field(
        0.64, ge=0.45, le=0.75, description="constant CoM height H above the stance sole, m"
    )
    step_width: float = Field(0.22, ge=0.12, le=0.4, description="nominal lateral foot distance W, m")
    min_step_width: float = Field(
        0.05,
        ge=0.05,
        le=0.3,
        description="minimum lateral distance of the sole centres, m (G1's soles are "
        "5 cm wide: they never overlap). Below the clearance d on purpose: after a push the ALIP may ask for "
        "a crossing step, which only the swing-clearance barrier prevents (paper IV-D)",
    )
    max_step_width: float = Field(
        0.5,
        ge=0.15,
        le=0.6,
        description="maximum lateral foot distance, m (G1's hip-roll reach; the 30 N "
        "push recovery uses 0.5 m)",
    )
    max_step_length: float = Field(
        0.3, ge=0.05, le=0.5, description="|forward step| relative to the stance foot, m"
    )
    swing_apex: float = Field(
        0.06, ge=0.02, le=0.15, description="swing apex height, m (paper 0.08 on Digit)"
    )
    touchdown_force_ratio: float = Field(
        0.15, gt=0, lt=1, description="swing normal force / weight that means touchdown"
    )
    touchdown_timeout: float = Field(0.1, gt=0, description="time-based touchdown fallback after T, s")
    touchdown_speed: float = Field(
        0.15, gt=0, le=1.0, description="downward speed of the swing-foot reference at T and after, m/s"
    )
    start_shift_s: float = Field(1.0, ge=0.2, description="initial double support: CoM shift duration, s")
    start_shift: float = Field(
        0.7, ge=0.0, le=0.9, description="fraction of the way toward the first stance foot"
    )
    first_stance: Literal["left", "right"] = "right"
    clearance: float = Field(
        0.10, ge=0.0, le=0.3, description="swing-clearance barrier d, m (paper 0.07 on Digit)"
    )
    clearance_barrier: bool = Field(
        True,
        description="False: the swing-clearance barrier is only observed (the unconstrained run of IV-D)",
    )
    active_ankle_torque_fraction: float = Field(
        0.1,
        gt=0,
        le=1,
        description="passive_ankle=false: share of the stance ankle's motor "
        "limits available in single support (more lets the QP saturate the CoP to absorb the swing leg)",
    )
    passive_ankle: bool = Field(
        True,
        description="stance ankle torque zero in single support (paper's ALIP); False: active ankle with CoP rows",
    )

    def default_barriers(self, standing_com_z: float) -> list:
        from ..barrier_specs import SwingClearanceSpec

        return [
            SwingClearanceSpec(
                name="swing_clearance", min=self.clearance, domains=["single"], enforce=self.clearance_barrier
            )
        ]


class PushConfig(WalkConfig):
    """Walking with a lateral push at the torso (paper IV-D)."""

    scenario: Literal["push"] = "push"
    duration: float = Field(8.0, gt=0, le=3600)
    push_force: float = Field(30.0, ge=0, le=500, description="N, toward the stance leg of the step it hits")
    push_time: float = Field(4.0, ge=0, description="s")
    push_duration: float = Field(0.15, gt=0, le=1.0)

    @model_validator(mode="after")
    def _push(self):
        if self.push_time + self.push_duration > self.duration:
            raise ValueError("push_time + push_duration must be within the run")
        if not self.pushes:
            object.__setattr__(
                self,
                "pushes",
                [
                    PushSpec(
                        t=self.push_time,
                        duration=self.push_duration,
                        toward_stance=True,
                        magnitude=self.push_force,
                    )
                ],
            )
        return self


SCENARIOS: dict[str, type[RunConfig]] = {
    "walk": WalkConfig,
    "push": PushConfig,
    "squat": SquatConfig,
    "bow": BowConfig,
    "squat_com_floor": SquatComFloorConfig,
    "arms": ArmsConfig,
}


def parse_value(text: str):
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def make_config(scenario: str, overrides: list[str] | None = None, **fields) -> RunConfig:
    """Build a scenario config from `key=value` strings (values parsed as YAML scalars)."""
    if scenario not in SCENARIOS:
        raise ConfigError(f"unknown scenario {scenario!r}; available: {sorted(SCENARIOS)}")
    cls = SCENARIOS[scenario]
    values = dict(fields)
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, text = item.split("=", 1)
        key = key.strip()
        if key not in cls.model_fields or key == "scenario":
            raise ConfigError(
                f"unknown key {key!r} for scenario {scenario!r}; known: {sorted(k for k in cls.model_fields if k != 'scenario')}"
            )
        values[key] = parse_value(text)
    try:
        return cls(**values)
    except ValidationError as e:
        msgs = [f"{'.'.join(map(str, err['loc'])) or '<config>'}: {err['msg']}" for err in e.errors()]
        raise ConfigError(f"invalid configuration for scenario {scenario!r}: " + "; ".join(msgs)) from e
