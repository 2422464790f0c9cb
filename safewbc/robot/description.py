"""Robot description: everything the controller needs that differs from robot to robot.

A description is plain data (YAML validated by pydantic). Adding a robot means writing a YAML
file, not code: the URDF source, the actuated joints, the contact frames with their sole
rectangles, the torso and hand frames, the nominal posture, friction coefficients and gains.
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

DESCRIPTION_DIR = Path(__file__).parent / "descriptions"


class DescriptionError(ValueError):
    """A robot description could not be found, parsed or validated."""


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class UrdfSource(_Strict):
    """Where the URDF lives. `package` resources are resolved inside installed data packages."""

    package: Literal["example-robot-data"] = "example-robot-data"
    path: str = Field(description="path relative to the package's share directory")


class SdfSource(_Strict):
    """A robot given as SDF (Cassie's legs are closed chains): the loader writes its spanning tree
    as URDF with the joints in `cut` opened, each becoming a loop closure (`robot/sdf.py`)."""

    package: Literal["example-robot-data"] = "example-robot-data"
    path: str = Field(description="path relative to the package's share directory")
    cut: list[str] = Field(min_length=1, description="joints cut open, one per loop (point constraints)")
    efforts: dict[str, float] = Field(
        default_factory=dict, description="joint -> torque limit, N m (an SDF has no motor limits)"
    )


class Sole(_Strict):
    """Sole rectangle in the contact frame (x forward, y left), metres."""

    x_min: float
    x_max: float
    y_min: float
    y_max: float

    @model_validator(mode="after")
    def _ordered(self) -> "Sole":
        if not (self.x_min < 0 < self.x_max and self.y_min < 0 < self.y_max):
            raise ValueError(
                "sole rectangle must contain the contact frame origin (x_min < 0 < x_max, y_min < 0 < y_max)"
            )
        return self

    def corners(self) -> list[tuple[float, float]]:
        """Counter-clockwise corners in the contact frame."""
        return [
            (self.x_max, self.y_min),
            (self.x_max, self.y_max),
            (self.x_min, self.y_max),
            (self.x_min, self.y_min),
        ]


class ContactFrame(_Strict):
    """A planar foot contact: a frame rigidly attached to `parent_link` at `offset`, turned by
    `rpy` (roll, pitch, yaw about the link's fixed axes, URDF's convention) so that its z axis is
    the sole's normal (a link whose axes are not the sole's, e.g. Cassie's foot)."""

    name: str
    parent_link: str
    offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    sole: Sole
    cop_margin: float = Field(
        0.0,
        ge=0,
        description="m: the controller keeps the centre of pressure this far inside the sole (at the "
        "edge the foot starts to roll about it; the monitor judges the whole sole)",
    )

    @model_validator(mode="after")
    def _margin_fits(self) -> "ContactFrame":
        s = self.sole
        if self.cop_margin >= min(-s.x_min, s.x_max, -s.y_min, s.y_max):
            raise ValueError(f"cop_margin {self.cop_margin} m leaves no sole around the contact frame origin")
        return self

    @property
    def cop_region(self) -> Sole:
        """The sole rectangle the controller lets the centre of pressure use (eqs. 9-10): the sole
        inset by `cop_margin`."""
        m, s = self.cop_margin, self.sole
        return Sole(x_min=s.x_min + m, x_max=s.x_max - m, y_min=s.y_min + m, y_max=s.y_max - m)


class LoopClosureSpec(_Strict):
    """A closed kinematic chain cut open at a point: `anchor_a` on `body_a` and `anchor_b` on
    `body_b` (each in its body's frame) must coincide (paper II-A, eq. 2; an MJCF <connect>)."""

    name: str
    body_a: str
    anchor_a: tuple[float, float, float]
    body_b: str
    anchor_b: tuple[float, float, float]


class TaskGains(_Strict):
    """PD output dynamics (paper eq. 15) and the task's weight in the cost (eq. 16)."""

    kp: float = Field(gt=0)
    kd: float = Field(ge=0)
    weight: float = Field(gt=0)
    ki: float = Field(0.0, ge=0, description="integral gain (CoM and torso tasks; 0: none)")
    integral_limit: float = Field(0.01, gt=0, description="anti-windup bound of the error integral")


class JointFeedbackGains(_Strict):
    """Joint PD around the QP's integrated accelerations on the swing legs
    (`safewbc.control.joint_feedback`): what overcomes the drives' dry friction the model lacks."""

    kp: float = Field(gt=0, description="N m/rad")
    kd: float = Field(ge=0, description="N m s/rad")
    torque_limit: float = Field(gt=0, description="bound of the correction per joint, N m")
    tau_q: float = Field(0.1, gt=0, description="s: the position target relaxes to the measurement")
    tau_v: float = Field(0.02, gt=0, description="s: the velocity target relaxes to the measurement")


class Gains(_Strict):
    com: TaskGains = TaskGains(kp=100.0, kd=20.0, weight=10.0)
    torso: TaskGains = TaskGains(kp=100.0, kd=20.0, weight=5.0)
    arms: TaskGains = TaskGains(kp=100.0, kd=20.0, weight=1.0)
    swing_foot: TaskGains = TaskGains(kp=400.0, kd=40.0, weight=10.0)
    posture: TaskGains = TaskGains(kp=25.0, kd=10.0, weight=0.001)
    waist: TaskGains = TaskGains(kp=100.0, kd=20.0, weight=1.0)
    swing_joints: JointFeedbackGains | None = Field(
        None, description="joint feedback on the swing legs (needs the control period); None: off"
    )


class Regularization(_Strict):
    """Diagonal of Gamma in X^T Gamma X (paper eq. 16), per block of X = [qdd, u, lambda]."""

    qdd: float = Field(1e-6, gt=0)
    torque: float = Field(1e-6, gt=0)
    wrench: float = Field(1e-6, gt=0)


class Friction(_Strict):
    mu: float = Field(
        0.7, gt=0, description="Coulomb friction coefficient (pyramid uses mu/sqrt(2), eqs. 4-5)"
    )
    gamma: float = Field(0.02, ge=0, description="torsional friction coefficient in metres (eq. 7)")
    fz_min: float = Field(1.0, ge=0, description="minimum normal force per contact, N (eq. 6)")


class JointGains(_Strict):
    joints: list[str] = Field(min_length=1)
    kp: float = Field(gt=0, description="N m/rad")
    kd: float = Field(ge=0, description="N m s/rad")


class JointArmature(_Strict):
    joints: list[str] = Field(min_length=1)
    armature: float = Field(ge=0, description="reflected rotor inertia of the drive, kg m^2")


def _per_joint(groups: list[JointArmature]) -> dict[str, float]:
    return {j: g.armature for g in groups for j in g.joints}


class SafeStopSpec(_Strict):
    """The gateway's controlled stop (`safewbc.safety.safe_stop`): joint PD holding the posture at
    the fault, then moving to `crouch_posture`."""

    gains: list[JointGains] = Field(min_length=1, description="every actuated joint exactly once")
    crouch_posture: dict[str, float] = Field(
        default_factory=dict, description="joint -> angle (rad) of the crouch; others: nominal posture"
    )
    hold_s: float = Field(0.5, ge=0, description="s holding the fault posture before the crouch")
    crouch_s: float = Field(2.0, gt=0, description="s of the minimum-jerk move to the crouch")


class MotorInterface(_Strict):
    """How the robot's low-level interface addresses its motors: the slot of each actuated joint in
    the motor arrays of its command and state messages (a hardware gateway's mapping, stated here
    rather than assumed from the order of `actuated_joints`)."""

    protocol: str = Field(min_length=1, description="the low-level protocol, e.g. unitree_hg (G1's LowCmd_)")
    slots: int = Field(gt=0, le=256, description="motor slots in each command and state message")
    index: dict[str, int] = Field(min_length=1, description="actuated joint -> motor slot (0-based)")


class RobotDescription(_Strict):
    name: str
    urdf: UrdfSource | None = Field(None, description="the robot's URDF (this or `sdf`)")
    sdf: SdfSource | None = Field(None, description="the robot's SDF, its loops cut open (this or `urdf`)")
    base_link: str
    actuated_joints: list[str] = Field(min_length=1)
    contacts: list[ContactFrame] = Field(min_length=1)
    torso_frame: str
    hand_frames: dict[str, str] = Field(
        default_factory=dict, description="side -> frame, e.g. left: left_rubber_hand"
    )
    arm_joints: list[str] = Field(default_factory=list)
    waist_joints: list[str] = Field(
        default_factory=list,
        description="held at the nominal posture by the waist task (G1: yaw and roll, "
        "so the pelvis cannot swing under an upright torso)",
    )
    nominal_posture: dict[str, float] = Field(
        default_factory=dict, description="joint -> angle (rad); others 0"
    )
    friction: Friction = Friction()
    gains: Gains = Gains()
    regularization: Regularization = Regularization()
    damping_gain: float = Field(2.0, gt=0, description="N m s/rad of the safe fallback command tau = -D qdot")
    safe_stop: SafeStopSpec | None = Field(None, description="PD gains and crouch of the controlled stop")
    drive_armature: list[JointArmature] = Field(
        default_factory=list,
        description="drives' reflected inertia per joint (both the simulator and the controller's model "
        "carry it); joints not listed: 0",
    )
    unmodeled_drive_armature: list[JointArmature] = Field(
        default_factory=list,
        description="drives' reflected inertia the robot has and its model leaves out (G1: the URDF "
        "has none); only a perturbed simulator adds it (`SimPerturbation.unmodeled_armature`)",
    )
    loop_closures: list[LoopClosureSpec] = Field(
        default_factory=list, description="closed kinematic chains (rows of J, eq. 2)"
    )
    rigid_joints: list[str] = Field(
        default_factory=list,
        description="joints the controller holds rigid, q̈_j = 0 with its holding torque in λ (the "
        "paper's springs in n_kc); the simulator holds them with a stiff joint equality",
    )
    motors: MotorInterface | None = Field(None, description="motor slots of the low-level interface")
    imu_link: str | None = Field(None, description="the link of the IMU the low-level state reports")
    collision_groups: list[list[str]] = Field(
        default_factory=list,
        description=(
            "link groups whose geoms collide with the other groups in MuJoCo (e.g. left leg, right leg); "
            "at most 2"
        ),
    )

    @field_validator("collision_groups")
    @classmethod
    def _two_groups(cls, v):
        if len(v) not in (0, 2):
            raise ValueError("collision_groups takes exactly two groups (or none)")
        return v

    @field_validator("actuated_joints", "arm_joints", "waist_joints")
    @classmethod
    def _unique(cls, v: list[str]) -> list[str]:
        if len(set(v)) != len(v):
            raise ValueError("joint names must be unique")
        return v

    @model_validator(mode="after")
    def _consistent(self) -> "RobotDescription":
        if (self.urdf is None) == (self.sdf is None):
            raise ValueError("give the robot's model as exactly one of urdf and sdf")
        act = set(self.actuated_joints)
        if missing := [j for j in self.arm_joints if j not in act]:
            raise ValueError(f"arm_joints not in actuated_joints: {missing}")
        if missing := [j for j in self.waist_joints if j not in act]:
            raise ValueError(f"waist_joints not in actuated_joints: {missing}")
        if both := sorted(set(self.waist_joints) & set(self.arm_joints)):
            raise ValueError(f"joints both in arm_joints and waist_joints: {both}")
        if held := [j for j in self.rigid_joints if j in act]:
            raise ValueError(f"rigid_joints are actuated (a motor holds those): {held}")
        if missing := [j for j in self.nominal_posture if j not in act]:
            raise ValueError(f"nominal_posture names joints not in actuated_joints: {missing}")
        names = [c.name for c in self.contacts]
        if len(set(names)) != len(names):
            raise ValueError("contact names must be unique")
        for field in ("drive_armature", "unmodeled_drive_armature"):
            arm = [j for g in getattr(self, field) for j in g.joints]
            if twice := sorted({j for j in arm if arm.count(j) > 1}):
                raise ValueError(f"{field} lists joints more than once: {twice}")
            if unknown := sorted(set(arm) - act):
                raise ValueError(f"{field} names joints not in actuated_joints: {unknown}")
        if self.motors is not None:
            m = self.motors
            if unknown := sorted(set(m.index) - act):
                raise ValueError(f"motors.index names joints not in actuated_joints: {unknown}")
            if missing := [j for j in self.actuated_joints if j not in m.index]:
                raise ValueError(f"motors.index has no slot for {missing}")
            if bad := sorted(j for j, k in m.index.items() if not 0 <= k < m.slots):
                raise ValueError(f"motors.index: slots outside 0..{m.slots - 1} for {bad}")
            slots = list(m.index.values())
            if shared := sorted({k for k in slots if slots.count(k) > 1}):
                raise ValueError(f"motors.index: slots {shared} given to more than one joint")
        if self.safe_stop is not None:
            listed = [j for g in self.safe_stop.gains for j in g.joints]
            if twice := sorted({j for j in listed if listed.count(j) > 1}):
                raise ValueError(f"safe_stop.gains lists joints more than once: {twice}")
            if unknown := sorted(set(listed) - act):
                raise ValueError(f"safe_stop.gains names joints not in actuated_joints: {unknown}")
            if missing := [j for j in self.actuated_joints if j not in set(listed)]:
                raise ValueError(f"safe_stop.gains has no gains for {missing}")
            if unknown := sorted(set(self.safe_stop.crouch_posture) - act):
                raise ValueError(f"safe_stop.crouch_posture names joints not in actuated_joints: {unknown}")
        return self

    def motor_slots(self) -> list[int]:
        """The motor slot of each actuated joint, in `actuated_joints` order (ValueError without
        `motors`)."""
        if self.motors is None:
            raise ValueError(f"robot {self.name!r} describes no motor interface (`motors`)")
        return [self.motors.index[j] for j in self.actuated_joints]

    def armature(self) -> dict[str, float]:
        """joint -> drive armature (kg m^2), the joints the description lists."""
        return _per_joint(self.drive_armature)

    def unmodeled_armature(self) -> dict[str, float]:
        """joint -> unmodeled drive armature (kg m^2), the joints the description lists."""
        return _per_joint(self.unmodeled_drive_armature)

    def safe_stop_arrays(self):
        """(kp, kd, crouch posture) per actuated joint, in description order; None without safe_stop."""
        if self.safe_stop is None:
            return None
        kp, kd = {}, {}
        for g in self.safe_stop.gains:
            for j in g.joints:
                kp[j], kd[j] = g.kp, g.kd
        crouch = {**self.nominal_posture, **self.safe_stop.crouch_posture}
        joints = self.actuated_joints
        return [kp[j] for j in joints], [kd[j] for j in joints], [crouch.get(j, 0.0) for j in joints]

    def contact(self, name: str) -> ContactFrame:
        for c in self.contacts:
            if c.name == name:
                return c
        raise KeyError(
            f"robot {self.name!r} has no contact {name!r}; known: {[c.name for c in self.contacts]}"
        )


def _format_validation(err: ValidationError, source: str) -> str:
    lines = [f"invalid robot description {source}:"]
    for e in err.errors():
        loc = ".".join(str(p) for p in e["loc"]) or "<root>"
        lines.append(f"  {loc}: {e['msg']}")
    return "\n".join(lines)


def available_robots() -> list[str]:
    return sorted(p.stem for p in DESCRIPTION_DIR.glob("*.yaml"))


def load_description(name_or_path: str | Path) -> RobotDescription:
    """Load a robot description by bundled name (e.g. "g1") or from a YAML file path."""
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = DESCRIPTION_DIR / f"{name_or_path}.yaml"
        if not path.exists():
            raise DescriptionError(
                f"unknown robot {str(name_or_path)!r}; available: {available_robots()} (or pass a YAML path)"
            )
    if not path.exists():
        raise DescriptionError(f"robot description file not found: {path}")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise DescriptionError(f"malformed YAML in {path}: {e}") from e
    if not isinstance(raw, dict):
        raise DescriptionError(f"robot description {path} must be a mapping, got {type(raw).__name__}")
    try:
        return RobotDescription.model_validate(raw)
    except ValidationError as e:
        raise DescriptionError(_format_validation(e, str(path))) from e
