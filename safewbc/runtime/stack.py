"""Configuration of one distributed run, shared by the launcher and the four services.

The launcher writes it as JSON (`run.json`); every service reads the same file. A service started
by hand on another machine gets the same file and its own Zenoh config.
"""

from __future__ import annotations

import json
import math
from enum import StrEnum
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from schemas import RunMode

from ..experiments import ConfigError, RunConfig, make_config, parse_value
from ..robot_sim.noise import ImuNoise
from ..safety.safe_stop import StopKind
from ..sim.perturbation import SimPerturbation


class GatewayKind(StrEnum):
    """Which robot the gateway drives (`safewbc.gateway.BACKENDS`)."""

    MUJOCO = "mujoco"
    UNITREE_G1 = "unitree-g1"


class UnitreeLinkConfig(BaseModel):
    """The `unitree-g1` gateway's link to the robot (`safewbc.gateway.unitree_backend`)."""

    model_config = ConfigDict(extra="forbid")
    domain: int = Field(0, ge=0, le=232, description="DDS domain of rt/lowstate and rt/lowcmd (G1: 0)")
    loopback: bool = Field(False, description="DDS on the loopback interface only (the stand-in)")
    state_timeout_s: float = Field(
        0.5, gt=0, description="the robot is lost when no genuine state comes within this time (realtime)"
    )
    observer_bandwidth: float = Field(200.0, gt=0, description="contact-wrench observer, 1/s")
    robot_sim: bool = Field(False, description="the launcher also starts the stand-in (`safewbc robot-sim`)")
    standin_imu: ImuNoise = Field(default_factory=ImuNoise, description="the stand-in's IMU noise and biases")
    standin_perturbation: SimPerturbation | None = Field(
        None, description="the stand-in's MuJoCo model against the description (masses, friction, ...)"
    )


class WbcWait(StrEnum):
    """How the realtime wbc waits for the next state."""

    BLOCK = "block"
    SPIN = "spin"


SERVICES = ("safety_monitor", "sim", "planner", "wbc")  # the launcher starts them in this order


class MonitorConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    status_hz: float = Field(50.0, gt=0, le=1000)
    drain_hz: float = Field(
        200.0,
        gt=0,
        le=5000,
        description="how often the monitor checks and logs what arrived (bounds its e-stop latency)",
    )
    inbox_capacity: int | None = Field(
        None,
        ge=256,
        description=(
            "samples buffered between two drains; when full the oldest are dropped "
            "(counted as missing_from_log), publishers never block. None: what the stack sends "
            "in the longest lag the gateway lets the monitor have (`StackConfig.monitor_inbox`)"
        ),
    )
    viz_hz: float = Field(
        30.0,
        ge=0,
        le=1000,
        description="link transforms and joint states logged for Foxglove (robot time; 0: none), Hz",
    )
    barrier_tolerance: float = Field(0.002, ge=0, description="h below -tolerance is a violation")
    zmp_tolerance: float = Field(0.005, ge=0, description="m outside the measured support polygon")
    friction_tolerance: float = Field(0.05, ge=0, description="friction margin below -tolerance")
    estop_after_ms: float = Field(
        40.0, ge=0, description="a violation persisting this long (robot time) triggers the e-stop"
    )
    shed_after_ms: float = Field(
        20.0,
        gt=0,
        description="a drain finding more states than arrive in this long means the monitor is behind: it "
        "then checks only states shed_spacing_ms apart and the newest (all are still logged)",
    )
    shed_spacing_ms: float = Field(
        10.0,
        gt=0,
        description="robot time between the states checked while behind (delays the e-stop by at most this)",
    )
    mcap_chunk_bytes: int = Field(
        64 * 1024,
        ge=1024,
        description="chunk size before compression: small chunks bound what a killed logger can lose; each "
        "keeps an index entry in memory until its file is finished (larger ones stalled a realtime monitor)",
    )
    mcap_rotate_bytes: int | None = Field(
        128 * 1024 * 1024,
        ge=1024 * 1024,
        description="start the next log file (run-0001.mcap, ...) at this size; None: one file",
    )


class DashboardConfig(BaseModel):
    """The live dashboard (`services.dashboard`, `safewbc launch --live`): a Foxglove WebSocket
    server (read-only: clients cannot publish) fed from Zenoh like any other service."""

    model_config = ConfigDict(extra="forbid")
    enabled: bool = False
    host: str = Field("127.0.0.1", description="interface the server binds (0.0.0.0: every one)")
    port: int = Field(8765, ge=1, le=65535)
    viz_hz: float = Field(30.0, gt=0, le=200, description="3D view (transforms, joints, overlay), robot time")
    plot_hz: float = Field(50.0, gt=0, le=1000, description="the controller's diagnostics, robot time")
    drain_hz: float = Field(50.0, gt=0, le=1000, description="how often the dashboard reads what arrived")
    idle: bool = Field(
        True, description="run under SCHED_IDLE: only on CPU time the loop's services leave unused"
    )
    tls_cert: str | None = Field(
        None, description="PEM certificate: serve wss:// only (with tls_key; a viewer must trust it)"
    )
    tls_key: str | None = Field(None, description="PEM PKCS#8 private key of tls_cert")

    @model_validator(mode="after")
    def _tls_pair(self) -> "DashboardConfig":
        if (self.tls_cert is None) != (self.tls_key is None):
            raise ValueError("dashboard: tls_cert and tls_key go together (both or neither)")
        return self


class StackConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    scenario: str
    run: dict = Field(description="the scenario configuration (RunConfig fields)")
    mode: RunMode = RunMode.LOCKSTEP
    robot: str = "g1"
    gateway: GatewayKind = Field(
        GatewayKind.MUJOCO, description="the robot behind the gateway (`safewbc.gateway` backends)"
    )
    unitree: UnitreeLinkConfig = Field(default_factory=UnitreeLinkConfig)
    command_wait_fraction: float = Field(
        0.8,
        gt=0,
        lt=1,
        description="realtime, a robot that paces the loop (unitree-g1): how long the gateway waits "
        "for a state's command before it sends the newest one, as a share of the control period",
    )
    start_timeout_s: float = Field(60.0, gt=0)
    command_timeout_s: float = Field(
        5.0, gt=0, description="lockstep: longest wait for the command of a tick"
    )
    stale_command_periods: float = Field(
        10.0, gt=0, description="realtime watchdog: command older than this many control periods"
    )
    monitor_max_lag_s: float = Field(
        0.5,
        gt=0,
        description="the gateway's safe stop when the newest safety/status has checked no state for this "
        "long (robot time: a hung, stalled or silent monitor)",
    )
    damping_ramp_s: float = Field(
        0.02, gt=0, description="torque ramp from the last command into the safe stop (no torque spikes)"
    )
    safe_stop: StopKind = Field(
        StopKind.HOLD,
        description="the gateway's stop on a fault: hold (joint PD on the posture, then a crouch; the robot "
        "stays up where it stood on both feet) or damping (tau = -D qdot; a humanoid collapses)",
    )
    realtime_warmup_ticks: int = Field(
        50, ge=1, description="realtime: the first ticks run in lockstep before the wall clock starts"
    )
    realtime_priority: dict[str, int] = Field(
        default_factory=lambda: {"sim": 80, "wbc": 70},
        description=(
            "realtime: SCHED_FIFO priority (1-99) per service (and a router the launcher starts: it "
            "carries every state and command); services not listed keep the default scheduler"
        ),
    )
    wbc_wait: WbcWait = Field(
        WbcWait.BLOCK,
        description=(
            "realtime: how the wbc waits for the next state. block: sleeps until it arrives. spin: polls "
            "without sleeping, keeping its CPU out of idle (for a core of its own; on a shared machine "
            "the host may take a spinning CPU away long enough to trip the watchdog). Lockstep always "
            "blocks, and so does a wbc allowed only one CPU (logged; its stop event names the wait used)."
        ),
    )
    planner_hz: float | None = Field(
        None,
        gt=0,
        description=(
            "realtime: the planner answers the newest state at most this often (robot time); the wbc "
            "holds the newest references to second order in between. None: every state it can. "
            "Lockstep: every state, always"
        ),
    )
    mcap_path: str = "run.mcap"
    monitor: MonitorConfig = MonitorConfig()
    dashboard: DashboardConfig = DashboardConfig()
    wbc_disabled_barriers: list[str] = Field(
        default_factory=list, description="fault injection: barriers the wbc leaves out"
    )
    sim_hidden_command_delay_steps: int = Field(
        0,
        ge=0,
        le=50,
        description="the MuJoCo gateway applies each command this many physics steps later than the "
        "run's command_delay_steps says: a delay no configuration tells the wbc, which it compensates "
        "only through the delay the gateway measures (RobotState.command_delay_s)",
    )

    def services(self) -> list[str]:
        """The services of this run, in start order: the four, and the dashboard when it is on."""
        return [*SERVICES, *(["dashboard"] if self.dashboard.enabled else [])]

    def monitor_inbox(self) -> int:
        """The monitor's ring buffer, in samples: `monitor.inbox_capacity`, or what arrives in
        `monitor_max_lag_s` of robot time (four messages per control tick: state, references,
        command, diagnostics; the status; 100/s for the rest), at least 1024. A monitor further
        behind is stopped for (realtime; lockstep waits for it at half that lag), so a larger ring
        only costs memory: Zenoh touches every slot as the ring wraps, whatever its occupancy."""
        if self.monitor.inbox_capacity is not None:
            return self.monitor.inbox_capacity
        per_s = 4 * float(self.run.get("control_hz", 500.0)) + self.monitor.status_hz + 100.0
        return max(1024, int(math.ceil(per_s * self.monitor_max_lag_s)))

    @model_validator(mode="after")
    def _planner_rate(self) -> "StackConfig":
        """The wbc refuses references older than 2 `stale_command_periods` control periods: the
        planner must answer at least twice within that age."""
        if self.planner_hz is not None:
            control_hz = float(self.run.get("control_hz", 500.0))
            low = control_hz / self.stale_command_periods
            if self.planner_hz < low:
                raise ValueError(
                    f"planner_hz {self.planner_hz:g} is below {low:g} (control_hz / stale_command_periods): "
                    "the wbc would find its references stale between two of the planner's answers"
                )
        return self

    @field_validator("realtime_priority")
    @classmethod
    def _priorities(cls, v: dict[str, int]) -> dict[str, int]:
        for name, prio in v.items():
            if name not in (*SERVICES, "router"):
                raise ValueError(
                    f"realtime_priority: unknown service {name!r} (services: {', '.join(SERVICES)}, router)"
                )
            if not 1 <= prio <= 99:
                raise ValueError(f"realtime_priority: {name} priority {prio} outside 1-99")
        return v

    @classmethod
    def for_run(cls, cfg: RunConfig, mode: str = RunMode.LOCKSTEP, **fields) -> "StackConfig":
        """The stack configuration of one scenario run (the scenario config embedded as JSON)."""
        return cls(
            scenario=cfg.scenario,
            run=cfg.model_dump(mode="json", exclude={"scenario"}),
            mode=mode,
            robot=cfg.robot,
            **fields,
        )

    def run_config(self) -> RunConfig:
        return make_config(self.scenario, [], **self.run)


# set by the launcher itself, not by --stack-set
_NOT_SETTABLE = {"scenario", "run", "mode", "robot", "mcap_path", "wbc_disabled_barriers"}


def apply_overrides(stack: StackConfig, overrides: list[str]) -> StackConfig:
    """`key=value` overrides of stack fields (`stale_command_periods=5`, `monitor.drain_hz=100`,
    `realtime_priority={}`; values parsed as YAML scalars or flow collections). Unknown keys and
    invalid values raise ConfigError naming the known keys."""
    data = stack.model_dump(mode="json")
    settable = sorted(
        [k for k in StackConfig.model_fields if k not in _NOT_SETTABLE and k not in ("monitor", "unitree")]
        + [f"monitor.{k}" for k in MonitorConfig.model_fields]
        + [f"unitree.{k}" for k in UnitreeLinkConfig.model_fields]
    )
    for item in overrides:
        if "=" not in item:
            raise ConfigError(f"--stack-set expects key=value, got {item!r}")
        key, text = (x.strip() for x in item.split("=", 1))
        if key not in settable:
            raise ConfigError(f"unknown stack key {key!r}; known: {settable}")
        value = parse_value(text)
        if key.startswith(("monitor.", "unitree.")):
            group, field = key.split(".", 1)
            data[group][field] = value
        else:
            data[key] = value
    try:
        return StackConfig.model_validate(data)
    except ValidationError as e:
        msgs = [f"{'.'.join(map(str, err['loc']))}: {err['msg']}" for err in e.errors()]
        raise ConfigError("invalid stack configuration: " + "; ".join(msgs)) from e


def load_stack(path: str | Path) -> StackConfig:
    try:
        stack = StackConfig.model_validate_json(Path(path).read_text())
        stack.run_config()
        return stack
    except (OSError, ValidationError, ConfigError) as e:
        raise ConfigError(f"invalid stack configuration {path}: {e}") from e


def write_stack(stack: StackConfig, path: str | Path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(stack.model_dump(mode="json"), indent=2))
    return path
