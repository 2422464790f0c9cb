"""Messages exchanged over Zenoh. Encoding: JSON (pydantic `model_dump_json`), UTF-8.

Why JSON: validation dominates either way (~5 µs per message with pydantic, against 250-500 µs
of Zenoh latency on loopback), the bytes logged to MCAP are exactly what crossed the wire, and
Foxglove reads `json` messages with the `jsonschema` schemas generated from these models.
Non-finite floats are not valid JSON and are rejected on both ends (a NaN is a bad message).

Every message carries a `header`: schema version, the sender's monotonic sequence number, the
sender's wall-clock send time and the simulated/robot time it refers to.

Conventions (gateway contract): q = [base position (world, m), base quaternion (x, y, z, w),
joint angles (rad) in the robot description's Pinocchio order]; v = [base linear velocity (base
frame, m/s), base angular velocity (base frame, rad/s), joint velocities (rad/s)]; torques in N m
in the description's `actuated_joints` order; wrenches [fx, fy, fz, mx, my, mz] in the world
frame, moments about the contact (sole) frame origin, on the robot.
"""

from __future__ import annotations

from enum import StrEnum
from typing import Annotated, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator

SCHEMA_VERSION = 1

# generic caps on every list and string (the robot-specific sizes are checked by the receivers:
# `safewbc.runtime.wire`); with the transport's cap on a sample's bytes, no message is unbounded
MAX_ITEMS = 1024
Name = Annotated[str, Field(min_length=1, max_length=64)]  # frames, contacts, joints, services
Text = Annotated[str, Field(max_length=2000)]  # reasons, details, statuses
FloatList = Annotated[list[float], Field(max_length=MAX_ITEMS)]


class RunMode(StrEnum):
    """How the loop is timed: lockstep (each tick waits for its answers; deterministic) or
    realtime (the physics follows the wall clock, the watchdog is armed)."""

    LOCKSTEP = "lockstep"
    REALTIME = "realtime"


class ActuationMode(StrEnum):
    """The gateway's actuation: the wbc's torques, or a safe stop: joint PD hold (controlled stop,
    then a crouch) or joint damping."""

    TORQUE = "torque"
    HOLD = "hold"
    DAMPING = "damping"


class _Msg(BaseModel):
    # every float field, lists and dicts included, must be finite: NaN/inf fail validation
    model_config = ConfigDict(extra="forbid", ser_json_inf_nan="null", allow_inf_nan=False)


class Header(_Msg):
    schema_version: Literal[1] = SCHEMA_VERSION
    seq: int = Field(ge=0, le=2**32 - 1, description="sender's monotonic sequence number (MCAP's uint32)")
    stamp_ns: int = Field(ge=0, description="sender wall clock at send, ns since epoch")
    t: float = Field(ge=0, description="robot/simulation time the content refers to, s")
    source: str = Field(min_length=1, max_length=64)


EstimatedField = Literal["base_pose", "base_velocity", "wrenches"]


class RobotState(_Msg):
    """sim/gateway -> all, every control period."""

    header: Header
    tick: int = Field(ge=0, description="control tick index")
    q: FloatList
    v: FloatList
    wrenches: dict[Name, FloatList] = Field(
        max_length=16,
        description="measured contact wrench per contact frame (world frame, about the sole origin)",
    )
    other_contacts: int = Field(0, ge=0, description="floor contacts on bodies other than the feet")
    leg_contacts: int = Field(
        0, ge=0, description="cumulative count of contacts between the legs (collision groups) so far"
    )
    mode: ActuationMode = ActuationMode.TORQUE
    estimated: list[EstimatedField] = Field(
        default_factory=list,
        max_length=3,
        description="field groups that are estimates (a hardware gateway) rather than measurements",
    )
    command_delay_s: float | None = Field(
        None,
        ge=0.0,
        le=1.0,
        description="the gateway's measured command delay: median over its last commands of the time "
        "from the state a command answered to the command acting (None until a command acted)",
    )

    @field_validator("wrenches")
    @classmethod
    def _w(cls, v):
        for k, w in v.items():
            if len(w) != 6:
                raise ValueError(f"wrench {k!r} must have 6 entries")
        return v


class TaskRef(_Msg):
    pos: FloatList
    vel: FloatList
    acc: FloatList


class SwingFootRef(_Msg):
    frame: Name
    ref: TaskRef
    rotation: FloatList = Field(min_length=9, max_length=9, description="row-major 3x3 desired orientation")


class GaitMsg(_Msg):
    """A walking planner's step in progress (`WalkPlanner.gait_state`): what the gateway's balance
    stop needs to finish that step if the planner or the wbc is lost."""

    phase: Literal["start", "ss", "ds", "stand"]
    stance: Name
    previous_stance: Name
    phase_t0: float = Field(ge=0, description="robot time the phase began, s")
    x: float = Field(ge=0, le=10, description="progress through the single support (1 = its planned end)")
    step_T: float = Field(gt=0, le=5, description="planned single-support time, s")
    x_anchor: list[float] = Field(min_length=2, max_length=2, description="(x, t) where step_T last changed")
    swing_start: list[float] = Field(min_length=3, max_length=3)
    target: list[float] = Field(min_length=3, max_length=3, description="swing sole touchdown point, world")
    stance_pos: list[float] = Field(min_length=3, max_length=3, description="stance pivot, world")
    ground_z: float
    yaw: float


class TaskReferences(_Msg):
    """planner -> wbc, one per state (lockstep) or per control period."""

    header: Header
    tick: int = Field(ge=0)
    contacts: list[Name] = Field(min_length=1, max_length=16)
    com: TaskRef
    torso: TaskRef
    arms: TaskRef | None = None
    swing_feet: list[SwingFootRef] = Field(default_factory=list, max_length=16)
    com_axes: list[bool] = Field(default_factory=lambda: [True, True, True], min_length=3, max_length=3)
    contact_force_max: dict[Name, float] = Field(
        default_factory=dict, description="N, normal-force upper bounds (contact blending)"
    )
    torque_fraction: dict[Name, Annotated[float, Field(ge=0, le=1)]] = Field(
        default_factory=dict,
        description="joint -> share of its motor limit this tick; 0 = passive (ALIP's stance ankle)",
    )
    touchdown: Literal["contact", "time"] | None = Field(
        None, description="walking: a touchdown was detected at this state, and how"
    )
    gait: GaitMsg | None = Field(None, description="walking: the step in progress (for the safe stop)")


class TorqueCommand(_Msg):
    """wbc -> sim/gateway, one per state."""

    header: Header
    tick: int = Field(ge=0, description="tick of the state this command answers")
    torque: FloatList
    ok: bool
    fallback: bool


class BarrierDiag(_Msg):
    h: float | None
    hdot: float | None
    margin: float | None
    slack: float | None


class WbcDiagnostics(_Msg):
    """wbc -> log/monitor, one per tick: what the controller believed and how long it took."""

    header: Header
    tick: int = Field(ge=0)
    status: Text
    ok: bool
    fallback: bool
    iterations: int
    dynamics_residual: float | None
    timings_us: dict[Name, float]
    pipeline_us: dict[Name, float] = Field(
        default_factory=dict,
        description=(
            "where this tick's state waited before the QP, µs: state_transit (state stamp -> the wbc has it: "
            "its Zenoh callback, or its polling loop when it spins; two wall clocks, so meaningful on one "
            "host), "
            "hand_off (callback -> the control loop picked it up; ~0 when spinning), references (waiting for "
            "fresh references)"
        ),
    )
    barriers: dict[Name, BarrierDiag] = Field(default_factory=dict)
    binding: list[Name] = Field(default_factory=list, max_length=MAX_ITEMS)
    degraded: Literal["nominal", "barrier_slack", "damping"] = Field(
        "nominal", description="nominal QP, hard barriers relaxed by their slack, or the damping fallback"
    )
    wrenches: FloatList = Field(default_factory=list, description="QP contact wrenches λ (contact frames)")
    zmp: FloatList = Field(
        default_factory=list, description="ZMP of the QP wrenches (world xy); empty if undefined"
    )
    task_errors: dict[Name, FloatList] = Field(default_factory=dict)
    rejected: dict[Name, int] = Field(default_factory=dict, description="inputs dropped so far, by reason")


class SafetyStatus(_Msg):
    """safety_monitor -> all, at a steady rate: safety judged from measurements only."""

    header: Header
    ok: bool
    violations: list[Text] = Field(max_length=64)
    barriers: dict[Name, float] = Field(
        description="h evaluated from the measured state (monitor's own kinematics)"
    )
    zmp_margin: float | None = Field(
        description="m, > 0 inside the measured support polygon; None if unloaded or not checked"
    )
    zmp_enforced: bool = True
    cop_margins: dict[Name, float] = Field(default_factory=dict)
    friction_margin: float | None
    torque_ratio: float | None = Field(description="max |u| / limit of the latest command")
    last_state_age_ms: float | None
    rejected: dict[Name, int] = Field(default_factory=dict)
    states_shed: int = Field(
        0, ge=0, description="states logged but not checked while the monitor was behind (run total)"
    )
    log_error: str | None = Field(None, max_length=1000, description="why the MCAP logging stopped")
    peers_alive: list[Name] = Field(
        default_factory=list,
        max_length=64,
        description="services whose liveliness tokens the monitor sees (the gateway starts when all are)",
    )
    on_estimates: list[Name] = Field(
        default_factory=list,
        max_length=16,
        description="checks that ran on estimates (the newest state's `estimated` field groups)",
    )
    limits: dict[Name, float] = Field(
        default_factory=dict,
        description="the thresholds the checks use: a barrier h, zmp_margin or friction_margin below "
        "its entry (barrier, zmp_margin, friction_margin) is a violation (plotted beside the values)",
    )


class EStop(_Msg):
    """safety_monitor -> sim/gateway: damp now; latched until re-armed."""

    header: Header
    reason: Text


class GatewayStatus(_Msg):
    """sim/gateway -> all: actuation mode and why it changed; loop timing counters."""

    header: Header
    mode: ActuationMode
    reason: Text
    late_commands: int = 0
    commands_applied: int = 0
    rejected: dict[Name, int] = Field(default_factory=dict)


class Rearm(_Msg):
    """operator -> sim/gateway: leave the safe stop and accept torque commands again. A latched
    e-stop is cleared only when the operator says so (`clear_estop`), never by a plain re-arm."""

    header: Header
    reason: Text = "operator"
    clear_estop: bool = Field(False, description="also clear a latched e-stop (the operator checked why)")


class Latency(_Msg):
    """Percentiles of a latency, µs."""

    median: float
    p99: float
    max: float | None = None


class PushRecord(_Msg):
    """A push the simulator applied: when it started, on which body, the force (N, world)."""

    t: float
    body: Name
    force: list[float] = Field(min_length=3, max_length=3)


class ServiceStart(_Msg):
    """Data of a `start` event: the scheduling class the service obtained."""

    kind: Literal["start"] = "start"
    scheduling: Text


class ServiceStop(_Msg):
    """Data of a service's last `stop` event: exit code, inputs dropped by reason, the scheduling
    classes of its threads, CPU time, and what the service counted itself (`stats`, e.g. the
    wbc's wait mode or the planner's accepted velocity commands)."""

    kind: Literal["stop"] = "stop"
    exit_code: int
    rejected: dict[Name, int] = Field(default_factory=dict)
    thread_policies: dict[Name, int] = Field(default_factory=dict)
    cpu_s: float
    loop_cpu_s: float | None = Field(
        None, description="CPU time of the loop alone (from the end of start-up: models, solver set-up)"
    )
    stats: dict[Name, int | float | str | list[float]] = Field(default_factory=dict)
    rss_kb: int | None = Field(None, description="resident memory at the stop (None: not on this OS)")
    rss_growth_kb: int | None = Field(
        None, description="resident memory at the stop minus after start-up, both with the free heap returned"
    )
    rss_cached_kb: int | None = Field(
        None, description="resident memory at the stop before the free heap is returned"
    )


class MonitorAccount(_Msg):
    """Data of the safety monitor's `stop` event, logged before its log closes."""

    kind: Literal["monitor_account"] = "monitor_account"
    states_checked: int
    states_shed: int = 0
    batches_shed: int = 0
    missing_from_log: int
    rejected: dict[Name, int] = Field(default_factory=dict)
    cpu_s: float
    loop_cpu_s: float | None = None  # as ServiceStop's
    rss_kb: int | None = None
    rss_growth_kb: int | None = None
    rss_cached_kb: int | None = None


class LoopReport(_Msg):
    """Data of the sim's `done` event: how the run ended and the loop's timing."""

    kind: Literal["loop"] = "loop"
    mode: RunMode
    ticks: int
    commands_applied: int
    late_commands: int
    realtime_ticks: int = Field(description="ticks run on the wall clock (after the lockstep warm-up)")
    late_share: float | None
    rejected: dict[Name, int] = Field(default_factory=dict)
    state_to_command_us: Latency | None = None
    command_transit_us: Latency | None = None
    command_delay_us: Latency | None = Field(
        None,
        description="from the state a command answered to the command acting (RobotState.command_delay_s)",
    )
    late_ticks: list[int] = Field(
        default_factory=list, max_length=2000, description="late ticks, the first 2000"
    )
    end: Literal["duration reached", "fell", "stopped", "robot lost"]
    fall_reason: Text | None = None
    pushes: list[PushRecord] = Field(default_factory=list, max_length=MAX_ITEMS)
    leg_collisions: int = 0
    robot_tick0_ms: int | None = Field(
        None, description="hardware gateway: the robot's tick (ms) at the run's t = 0 (its clock)"
    )
    robot_states: int | None = Field(
        None, description="hardware gateway: genuine states taken from the robot"
    )
    robot_states_skipped: int | None = Field(
        None, description="genuine states passed over for a newer one (the robot ran ahead)"
    )
    robot_states_rejected: dict[Name, int] = Field(
        default_factory=dict, description="states from the robot dropped, by reason (CRC, machine, ...)"
    )


EventData = Annotated[ServiceStart | ServiceStop | MonitorAccount | LoopReport, Field(discriminator="kind")]


class ServiceEvent(_Msg):
    """any service -> log: lifecycle (start, ready, stop, error, done): a line of text for people
    (`detail`) and, for start, stop and done, typed data."""

    header: Header
    service: Name
    event: Literal["start", "ready", "stop", "error", "done"]
    detail: str = Field("", max_length=2000)
    data: EventData | None = None


class LogLevel(StrEnum):
    """A service's log record level (Python's, as Foxglove's `foxglove.Log` levels name them)."""

    DEBUG = "DEBUG"
    INFO = "INFO"
    WARNING = "WARNING"
    ERROR = "ERROR"
    FATAL = "FATAL"


class LogRecord(_Msg):
    """any service -> log: one record of the service's Python log (the text its log file gets),
    so the MCAP holds every service's log in time order (as `foxglove.Log` on `viz/log`)."""

    header: Header
    service: Name
    level: LogLevel
    logger: str = Field(max_length=200, description="the Python logger's name")
    message: Text
    file: str = Field("", max_length=200)
    line: int = Field(0, ge=0)
    dropped_before: int = Field(0, ge=0, description="records not sent before this one (rate cap)")


class RunConfigMsg(_Msg):
    """launcher -> log: the run configuration (scenario config as JSON)."""

    header: Header
    scenario: Name
    mode: RunMode
    config: dict


class VelocityCommand(_Msg):
    """operator/joystick -> planner: desired walking velocity (walking issue)."""

    header: Header
    vx: float
    vy: float
    yaw_rate: float


__all__ = [
    "SCHEMA_VERSION",
    "RunMode",
    "ActuationMode",
    "LogLevel",
    "LogRecord",
    "Header",
    "RobotState",
    "TaskRef",
    "SwingFootRef",
    "GaitMsg",
    "TaskReferences",
    "TorqueCommand",
    "BarrierDiag",
    "WbcDiagnostics",
    "SafetyStatus",
    "EStop",
    "GatewayStatus",
    "Rearm",
    "ServiceEvent",
    "ServiceStart",
    "ServiceStop",
    "MonitorAccount",
    "LoopReport",
    "Latency",
    "PushRecord",
    "RunConfigMsg",
    "VelocityCommand",
]
