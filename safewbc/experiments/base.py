"""What every experiment shares: the run configuration, the base planner, the acceptance-check
type, the common checks and the setup of a run (description -> model -> safe sets).

An experiment (`Experiment`) is one unit: its configuration class, its planner, its acceptance
checks, its extra metrics and how the suite runs it. The registry is `safewbc.experiments`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable, Literal, NamedTuple

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, model_validator

from ..barrier_specs import BarrierSpec
from ..control.references import GaitState, References, TaskReference
from ..robot.description import RobotDescription, load_description
from ..robot.model import RobotModel
from ..sim.perturbation import SimPerturbation

if TYPE_CHECKING:
    from ..evaluation.summary import Summary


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
    away: bool = Field(
        False, description="with toward_stance: the opposite direction (toward the swing side)"
    )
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
    qp_active_set: bool = Field(
        True,
        description="solve each QP exactly on the last tick's active set first, ProxSuite only when "
        "that is not the optimum (control/active_set.py); false: ProxSuite every tick",
    )
    barriers: list[BarrierSpec] | None = Field(None, description="safe sets; None = the scenario's defaults")
    disabled_barriers: list[str] = Field(default_factory=list, description="names of barriers to leave out")
    pushes: list[PushSpec] = Field(
        default_factory=list, description="external pushes applied by the simulator"
    )
    sim_perturbation: SimPerturbation | None = Field(
        None, description="a simulated robot that is not its model (seeded; the controller stays nominal)"
    )
    command_delay_steps: int = Field(
        0,
        ge=0,
        le=50,
        description="the simulator applies each torque command this many physics steps after it "
        "arrives (a gateway's measure-to-apply latency, deterministic)",
    )
    delay_compensation: bool = Field(
        True,
        description="the controllers solve at the state their command will meet, command_delay_steps "
        "physics steps after the measurement (safewbc/control/prediction.py); in the stack the wbc "
        "follows the delay the gateway measures (RobotState.command_delay_s) instead",
    )

    @property
    def compensated_delay_s(self) -> float:
        """The measure-to-apply delay the controllers compensate (0 without compensation)."""
        return self.command_delay_steps * self.sim_dt if self.delay_compensation else 0.0

    def controller_options(self) -> dict:
        """The run's `WholeBodyController` keyword arguments beside the description, model and
        barriers, so the wbc, the gateway's balance stop and the in-process runner agree."""
        return {
            "formulation": self.formulation,
            "control_dt": 1.0 / self.control_hz,
            "command_delay_s": self.compensated_delay_s,
            "qp_active_set": self.qp_active_set,
        }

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
                f"control_hz ({self.control_hz}) must divide the physics rate 1/sim_dt "
                f"({1 / self.sim_dt:g} Hz)"
            )
        return self

    @property
    def decimation(self) -> int:
        return int(round(1.0 / (self.sim_dt * self.control_hz)))

    @property
    def zmp_enforced(self) -> bool:
        """Whether the controller keeps the ZMP in the support polygon (so the monitor and the
        checks judge it); a passive stance ankle leaves the CoP where the ankle puts it."""
        return True


def smoothstep5(x: float) -> tuple[float, float, float]:
    """Quintic 0 -> 1 on [0, 1] with zero end velocities/accelerations: (s, ds/dx, d2s/dx2)."""
    if x <= 0:
        return 0.0, 0.0, 0.0
    if x >= 1:
        return 1.0, 0.0, 0.0
    return (
        10 * x**3 - 15 * x**4 + 6 * x**5,
        30 * x**2 - 60 * x**3 + 30 * x**4,
        60 * x - 180 * x**2 + 120 * x**3,
    )


class ScenarioPlanner:
    """Base planner: standing posture, support centre and the blend-in from standing.

    A reactive planner (walking) reads the measured state in `references` and may take velocity
    commands (`accepts_velocity_commands`, `set_velocity`); `touchdowns` lists the steps it
    detected, (t, foot, "contact" | "time")."""

    accepts_velocity_commands = False

    def __init__(self, cfg: RunConfig, robot: RobotModel):
        self.cfg = cfg
        self.robot = robot
        self.q0 = robot.standing_configuration()
        robot.update(self.q0, np.zeros(robot.nv))
        self.com0 = robot.com().copy()
        soles = [robot.placement(f).translation for f in robot.contact_frame_ids.values()]
        self.support_center = np.mean(soles, axis=0)
        self.contacts = tuple(robot.contact_frame_ids)
        self.height0 = float(self.com0[2] - self.support_center[2])
        arm_idx = robot.joint_q_indices(robot.desc.arm_joints) if robot.desc.arm_joints else np.zeros(0, int)
        self.arms0 = self.q0[arm_idx]
        self.touchdowns: list[tuple[float, str, str]] = []

    def set_velocity(self, vx: float, vy: float, yaw_rate: float) -> str | None:
        """Apply a velocity command: None, or the reason it was rejected."""
        return f"scenario {self.cfg.scenario!r} takes no velocity commands"

    def _blend(self, t: float, start: np.ndarray, goal: np.ndarray) -> TaskReference:
        T = self.cfg.settle_s
        if T <= 0 or t >= T:
            return TaskReference(goal.copy(), np.zeros(3), np.zeros(3))
        s, ds, dds = smoothstep5(t / T)
        d = goal - start
        return TaskReference(start + s * d, ds / T * d, dds / T**2 * d)

    def com_reference(self, t: float) -> TaskReference:
        raise NotImplementedError

    def torso_reference(self, t: float) -> TaskReference:
        return TaskReference(np.zeros(3), np.zeros(3), np.zeros(3))

    def arms_reference(self, t: float) -> TaskReference:
        return TaskReference(self.arms0, np.zeros_like(self.arms0), np.zeros_like(self.arms0))

    def references(self, t: float, q=None, v=None, wrenches=None) -> References:
        """References at time t; reactive planners (walking) also use the measured state."""
        return References(
            contacts=self.contacts,
            com=self.com_reference(t),
            torso=self.torso_reference(t),
            arms=self.arms_reference(t),
        )

    def gait_state(self) -> GaitState | None:
        """The step in progress, for planners that step (None: both feet stay on the floor)."""
        return None


def parse_value(text: str):
    """A `--set` value: YAML scalar or flow collection, else the text itself."""
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


@dataclass
class RunSetup:
    """Description -> Pinocchio model -> the run's safe sets (defaults refer to the standing CoM).

    Every process that needs the robot and its barriers builds them here, so the controller, the
    monitor, the report and the runner cannot disagree on them."""

    cfg: RunConfig
    desc: RobotDescription
    robot: RobotModel
    specs: list

    @classmethod
    def of(cls, cfg: RunConfig) -> "RunSetup":
        desc = load_description(cfg.robot)
        robot = RobotModel(desc)
        return cls(cfg, desc, robot, cfg.effective_barriers(float(robot.standing_com()[2])))


# --- acceptance checks ------------------------------------------------------------------------


class Check(NamedTuple):
    """One acceptance criterion: passed is True/False, or None for a reported (not judged) value."""

    name: str
    passed: bool | None
    measured: str


def fmt(x, unit: str = "", scale: float = 1.0, nd: int = 6) -> str:
    """A measured value for a check line ('not measured' for None; lists entry by entry, 'n/a'
    for an axis that was not controlled)."""
    if x is None:
        text = "not measured"
    elif isinstance(x, (list, tuple)):
        text = "[" + ", ".join("n/a" if v is None else str(round(v * scale, nd)) for v in x) + "]"
    elif isinstance(x, int) and scale == 1.0:
        text = str(x)
    else:
        text = str(round(x * scale, nd))
    return f"{text} {unit}" if unit and x is not None else text


def at_least(x, bound: float) -> bool:
    """x >= bound; False when x was not measured (never a silent pass)."""
    return x is not None and x >= bound


def at_most(x, bound: float) -> bool:
    return x is not None and x <= bound


def axes_at_most(values, bound: float, axes=None) -> bool:
    """Every measured entry (of `axes`, default all) <= bound; False when none was measured."""
    if values is None:
        return False
    picked = [values[i] for i in (axes if axes is not None else range(len(values)))]
    measured = [v for v in picked if v is not None]
    return bool(measured) and max(measured) <= bound


def common_checks(s: "Summary", cfg: RunConfig) -> list[Check]:
    """No fall, no QP failure, ZMP (when the controller enforces it), friction, torque limits."""
    fall = s.end_reason() or "fell=False"
    zmp = s.zmp_margin_min_m
    checks = [
        Check("no fall", not s.fell, fall),
        Check("zero QP failures", s.qp_failures == 0, str(s.qp_failures)),
    ]
    if cfg.zmp_enforced:
        checks.append(
            Check("ZMP inside support polygon", zmp is not None and zmp > 0, f"min margin {fmt(zmp, 'm')}")
        )
    else:
        checks.append(Check("ZMP margin (passive ankle: reported)", None, f"min margin {fmt(zmp, 'm')}"))
    if s.degraded_ticks:  # reported: the hard barriers gave way to keep the balance constraints
        checks.append(Check("ticks with barriers relaxed (slack)", None, str(s.degraded_ticks)))
    fric = s.friction_margin_min
    checks.append(Check("friction satisfied", fric is not None and fric > 0, f"min margin {fmt(fric)}"))
    tr = s.torque_ratio_max
    checks.append(Check("torques within limits", at_most(tr, 1.0), f"max |u|/limit {fmt(tr)}"))
    return checks


def tracking_checks(s: "Summary", com_mm: float = 5.0, torso_rad: float = 0.02) -> list[Check]:
    """CoM RMSE per controlled axis and torso RMSE (squat, arms)."""
    com, torso = s.tasks.com.rmse, s.tasks.torso.rmse
    return [
        Check(
            f"CoM RMSE <= {com_mm:g} mm per axis", axes_at_most(com, com_mm * 1e-3), fmt(com, "mm", 1e3, 2)
        ),
        Check(f"torso RMSE <= {torso_rad:g} rad", axes_at_most(torso, torso_rad), fmt(torso, "rad")),
    ]


# --- experiments ------------------------------------------------------------------------------


class Experiment:
    """One experiment: configuration, planner, acceptance checks, extra metrics, suite procedure.

    Subclasses set the class attributes and override what differs; nothing outside the experiment
    branches on its name."""

    name: str
    config: type[RunConfig]
    planner: Callable[[RunConfig, RobotModel], ScenarioPlanner]
    # the suite's runs: None = not in the suite; else the overrides of its one run
    suite_overrides: dict | None = None

    def checks(self, summary: "Summary", cfg: RunConfig) -> list[Check]:
        """The acceptance criteria of this experiment for a measured summary."""
        return common_checks(summary, cfg)

    def metrics(self, record) -> dict:
        """Extra summary fields from a finished run (`evaluation.metrics.RunRecord`)."""
        return {}

    def run_suite(self, suite) -> bool:
        """Run this experiment in the suite (`evaluation.suite.Suite`); True when it passed."""
        if self.suite_overrides is None:
            return True
        return suite.run_checked(self.name, self.name, self.suite_overrides)
