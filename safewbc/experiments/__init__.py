"""The experiments of the paper, one module each, and their registry.

    squat, squat_com_floor (IV-A, eq. 32)   bow (IV-A)   arms (IV-B, eqs. 33-34)
    walk (IV-C, ALIP)                       push (IV-D, swing-clearance barrier)

`EXPERIMENTS[name]` is an `Experiment`: configuration class, planner, acceptance checks, extra
metrics and its part of the suite. Everything else looks experiments up here by name.
"""

from __future__ import annotations

from pydantic import ValidationError

from .arms import Arms
from .base import Check, ConfigError, Experiment, RunConfig, RunSetup, ScenarioPlanner, fmt, parse_value
from .bow import Bow
from .push import Push
from .squat import Squat, SquatComFloor
from .walk import Walk

EXPERIMENTS: dict[str, Experiment] = {
    e.name: e for e in (Squat(), Bow(), Arms(), SquatComFloor(), Walk(), Push())
}

__all__ = [
    "EXPERIMENTS",
    "Check",
    "ConfigError",
    "Experiment",
    "RunConfig",
    "RunSetup",
    "STOP_CHECK",
    "ScenarioPlanner",
    "acceptance",
    "experiment",
    "make_config",
    "make_planner",
    "parse_value",
]


def experiment(name: str) -> Experiment:
    try:
        return EXPERIMENTS[name]
    except KeyError:
        raise ConfigError(f"unknown scenario {name!r}; available: {sorted(EXPERIMENTS)}") from None


def make_config(scenario: str, overrides: list[str] | None = None, **fields) -> RunConfig:
    """A scenario's configuration from `key=value` strings (values parsed as YAML) and fields;
    unknown keys and invalid values raise ConfigError naming the field."""
    cls = experiment(scenario).config
    known = sorted(k for k in cls.model_fields if k != "scenario")
    values = dict(fields)
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(f"--set expects key=value, got {item!r}")
        key, text = (x.strip() for x in item.split("=", 1))
        if key not in known:
            raise ConfigError(f"unknown key {key!r} for scenario {scenario!r}; known: {known}")
        values[key] = parse_value(text)
    try:
        return cls(**values)
    except ValidationError as e:
        msgs = [f"{'.'.join(map(str, err['loc'])) or '<config>'}: {err['msg']}" for err in e.errors()]
        raise ConfigError(f"invalid configuration for scenario {scenario!r}: " + "; ".join(msgs)) from e


def make_planner(cfg: RunConfig, robot) -> ScenarioPlanner:
    """The planner of the configuration's experiment."""
    return experiment(cfg.scenario).planner(cfg, robot)


def acceptance(summary) -> list[Check]:
    """The acceptance checks of a measured `Summary`, by its experiment."""
    exp = experiment(summary.scenario)
    checks = exp.checks(summary, exp.config.model_validate(summary.config))
    return checks + stack_checks(summary) + estimation_checks(summary)


STOP_CHECK = "torque control to the end"


def stack_checks(summary) -> list[Check]:
    """A distributed run (its log has the gateway's statuses): the experiment ran in torque
    control to its end. A safe stop (hold, damping) fails the run, with when and why, even when
    the robot stayed up: what came after the stop is not the experiment."""
    sa = summary.safety
    if sa is None or not sa.gateway_modes:
        return []
    if sa.first_stop_s is None:
        return [Check("torque control to the end", True, "no safe stop")]
    return [
        Check("torque control to the end", False, f"safe stop at {sa.first_stop_s:.3f} s ({sa.first_stop})")
    ]


def estimation_checks(summary) -> list[Check]:
    """A run on estimates (a hardware gateway judged on a stand-in's truth): the estimator's
    errors against the targets of the unitree-g1 gateway (docs/gateway-contract.md). Position
    drift is judged when the robot stands (the feet anchor it), reported while it walks."""
    e = summary.estimation
    if e is None:
        return []
    walking = summary.steps is not None
    return [
        Check(
            "estimate: attitude <= 0.01 rad RMS",
            e.orientation_rms_rad <= 0.01,
            fmt(e.orientation_rms_rad, "rad"),
        ),
        Check(
            "estimate: velocity <= 0.05 m/s RMS",
            max(e.velocity_rms_mps) <= 0.05,
            fmt(e.velocity_rms_mps, "m/s", nd=4),
        ),
        Check(
            "estimate: drift <= 2 cm",
            None if walking else max(e.position_drift_max_m) <= 0.02,
            fmt(e.position_drift_max_m, "m", nd=4),
        ),
        Check(
            "estimate: contacts right >= 99 %",
            e.contact_right_share >= 0.99,
            f"{100 * e.contact_right_share:.2f} % of {e.states_judged} states",
        ),
    ]
