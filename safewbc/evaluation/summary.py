"""The run summary (`summary.json`) as a typed contract.

Every number is measured in MuJoCo (or recomputed from the logged MuJoCo state), never taken from
the controller's belief. A quantity that could not be measured is `None` (JSON `null`), never a
placeholder: the acceptance checks treat `None` as "not measured" and say so. Other tools read
`summary.json`: fields are added over time, never renamed.

Fields an experiment does not produce (walking metrics on a squat, the distributed loop on a
single-process run) stay `None` and do not appear in the file (`Summary.to_json`).
"""

from __future__ import annotations

import json
from pathlib import Path

from pydantic import BaseModel, ConfigDict, Field


class _Part(BaseModel):
    model_config = ConfigDict(extra="forbid")


class ErrorStats(_Part):
    """Tracking error of one task output: RMSE and max |error| per axis (a list, `None` on an axis
    that was never controlled) or over all entries (a float)."""

    rmse: list[float | None] | float | None = None
    max: list[float | None] | float | None = None


class FloorTracking(ErrorStats):
    """CoM tracking over the samples whose reference stays `reference_above_floor_by_m` above an
    enforced CoM floor (the floor barrier may bend the trajectory below that)."""

    reference_above_floor_by_m: float
    samples: int


class Tasks(_Part):
    com: ErrorStats
    torso: ErrorStats
    arms: ErrorStats
    com_away_from_floor: FloorTracking | None = None


class Percentiles(_Part):
    median: float | None
    p99: float | None


class TickStats(Percentiles):
    """Controller tick (µs) and its split into model, assembly and solve."""

    split: dict[str, Percentiles] = Field(default_factory=dict)


class BarrierSummary(_Part):
    """One barrier over the whole run, h measured in MuJoCo (`safety/measured_barriers.py`)."""

    type: str
    enforced: bool
    mode: str
    h_min: float | None
    t_min_s: float | None
    h_final: float | None
    slack_max: float | None
    slack_ticks: int
    measured_in: str = "mujoco"


class Fall(_Part):
    """When the run ended in a fall, and the rule that said so (`safewbc.physics.fall_reason`)."""

    t_s: float
    reason: str


class SafetyAccount(_Part):
    """What the safety side said during a distributed run (from the log)."""

    status_messages: int
    violations_reported: int
    estops: list[str]
    gateway_modes: list[str]
    damping_reasons: list[str]
    stop_reasons: list[str] | None = None  # why the gateway left torque control (hold or damping)
    first_stop_s: float | None = None  # robot time of the first status out of torque control
    first_stop: str | None = None  # that status's mode and reason
    monitor_states_checked: int | None = None  # None: the monitor was killed before its account
    monitor_states_shed: int | None = None  # logged, not checked: the monitor was behind
    missing_from_log: int | None = None
    checks_on_estimates: list[str] | None = None  # the monitor's checks that read estimated fields


class EstimationAccount(_Part):
    """A run whose gateway estimated its state (a hardware gateway), judged on the robot's ground
    truth (the stand-in's `ground_truth.mcap`): how far the estimates the controller acted on were
    from the truth. `metrics_from` then says the rest of the summary is judged on the truth too."""

    states_judged: int
    states_without_truth: int
    orientation_rms_rad: float
    velocity_rms_mps: list[float]  # world axes
    position_drift_max_m: list[float]  # world axes, |error - error at the first state|
    contact_right_share: float  # contact = normal force above 10 % of the weight, estimate vs truth
    normal_force_rms_n: float
    estimated: list[str]  # the field groups the gateway said were estimates


class Summary(_Part):
    scenario: str
    robot: str
    duration_s: float
    fell: bool
    fall: Fall | None = None
    tasks: Tasks
    zmp_margin_min_m: float | None
    friction_margin_min: float | None
    qp_failures: int
    fallback_ticks: int
    degraded_ticks: int | None = None  # ticks solved only with the hard barriers relaxed
    torque_ratio_max: float | None
    non_foot_floor_contacts: int
    tick_us: TickStats
    barriers: dict[str, BarrierSummary]
    metrics_from: str = "mujoco"
    metrics_start_s: float
    control_hz: float
    sim_dt: float
    formulation: str
    config: dict
    # single-process runs
    barrier_events: list[str] | None = None
    pushes: list[dict] | None = None
    # distributed runs (rebuilt from the log)
    mode: str | None = None
    source: str | None = None
    loop: dict | None = None
    messages: dict[str, int] | None = None
    safety: SafetyAccount | None = None
    estimation: EstimationAccount | None = None
    service_events: list[str] | None = None
    # walking experiments (walk, push)
    leg_collisions: int | None = None
    speed_mean_mps: float | None = None
    speed_window_s: list[float | None] | None = None
    yaw_rate_mean_rps: float | None = None
    lateral_drift_m: float | None = None
    steps: int | None = None
    touchdowns_by_contact: int | None = None
    speed_after_last_change_mps: float | None = None
    swing_reference_clearance_min_m: float | None = None
    swing_reference_clearance_t_min_s: float | None = None

    def to_json(self) -> str:
        """JSON without the sections this run did not produce (strict JSON: no NaN)."""
        data = self.model_dump(mode="json")
        for name in _SECTIONS:
            if data[name] is None:
                del data[name]
        if data["tasks"]["com_away_from_floor"] is None:
            del data["tasks"]["com_away_from_floor"]
        return json.dumps(data, indent=2, allow_nan=False)

    def write(self, out_dir: str | Path) -> Path:
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        path = out / "summary.json"
        path.write_text(self.to_json())
        return path

    @classmethod
    def read(cls, path: str | Path) -> "Summary":
        return cls.model_validate_json(Path(path).read_text())

    def barrier_h_min(self, name: str) -> float | None:
        """The smallest measured h of barrier `name`; None when the run has no such barrier."""
        b = self.barriers.get(name)
        return None if b is None else b.h_min

    def end_reason(self) -> str | None:
        """One line on why the run failed physically (a fall), or None."""
        if not self.fell:
            return None
        if self.fall is None:
            return "fell"
        return f"fell at {self.fall.t_s:.2f} s: {self.fall.reason}"


# optional sections: absent from summary.json when the run did not produce them
_SECTIONS = [name for name, f in Summary.model_fields.items() if not f.is_required() and f.default is None]
