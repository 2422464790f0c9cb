"""ALIP walking (paper IV-C): configuration, acceptance checks and the walking metrics.

The planner is `alip.WalkPlanner` (shared with the push experiment).

The swing-clearance barrier h = y_sw − d (paper IV-D) is a relative-degree-2 A-ECBF,
ḧ + (p_1 + p_2) ḣ + p_1 p_2 h ≥ 0 (eqs. 21, 30; Theorem 1 checked at activation). With a double
pole p, the fastest approach it allows from rest is h(t) = h_0 (1 + p t) e^{−p t}: after a 0.2 s step (the
shortest the planner retimes to) p = 10 leaves 41 % of the initial margin, p = 30 leaves 1.7 %.
After a push the recovery step lands at the band's edge (the allowed region's inner bound), so the
poles default to 30: with 10 the barrier itself held the foot short of where the planner placed
it, and the next step started with that error (benchmarks/results/robustness-history.md).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from ..barrier_specs import SwingClearanceSpec
from ..evaluation.metrics import lateral_from_stance
from ..evaluation.metrics import num as _num
from .alip import WalkPlanner
from .base import Check, Experiment, RunConfig, at_least, at_most, common_checks, fmt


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
    touchdown_light_ratio: float = Field(
        0.05, gt=0, lt=1, description="... once the step's time is up, with the sole at the ground"
    )
    touchdown_height: float = Field(
        0.02, gt=0, le=0.1, description="the sole at the ground: within this height of it, m"
    )
    touchdown_timeout: float = Field(0.1, gt=0, description="time-based touchdown fallback after T, s")
    touchdown_speed: float = Field(
        0.15, gt=0, le=1.0, description="downward speed of the swing-foot reference at T and after, m/s"
    )
    start_shift_s: float = Field(1.0, ge=0.2, description="initial double support: CoM shift duration, s")
    start_shift: float = Field(
        0.7, ge=0.0, le=0.9, description="fraction of the way toward the first stance foot"
    )
    stand_s: float = Field(
        0.8, gt=0, le=5, description="a stop: time to bring the CoM to rest over the feet after touchdown, s"
    )
    stop_swing_speed: float = Field(
        1.0, gt=0, le=5, description="a stop: mean horizontal speed of the swing foot it may ask for, m/s"
    )
    first_stance: Literal["left", "right"] = "right"
    clearance: float = Field(
        0.10, ge=0.0, le=0.3, description="swing-clearance barrier d, m (paper 0.07 on Digit)"
    )
    clearance_poles: list[float] = Field(
        [30.0, 30.0],
        min_length=2,
        max_length=2,
        description="the swing-clearance barrier's A-ECBF poles p_1, p_2 (> 0): fast enough for the "
        "swing foot to reach the band within one short step (module docstring)",
    )
    plan_in_safe_set: bool = Field(
        True, description="with the clearance barrier enforced, never plan a step inside it (d + 1 cm)"
    )
    min_step_period: float = Field(
        0.2,
        ge=0.15,
        le=1.0,
        description="shortest single support the planner may switch to when the placement it needs is out "
        "of reach (= step_period: fixed step timing)",
    )
    max_step_period: float | None = Field(
        None,
        ge=0.2,
        le=1.0,
        description="longest single support the planner may switch to when the swing cannot reach the "
        "placement it needs in time (None: step_period, never longer)",
    )
    max_swing_speed: float = Field(
        1.0, gt=0, le=5, description="mean horizontal speed of the swing foot the step timing counts on, m/s"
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
    ankle_assist: bool = Field(
        True,
        description="passive ankle: while the placement asked for lies ankle_assist_margin inside the "
        "forbidden region, the ankle strategy (the CoP at the stance sole's outer edge)",
    )
    ankle_assist_margin: float = Field(
        0.05,
        ge=0,
        le=0.3,
        description="ankle_assist: engaged when the placement asked for is this far inside, m",
    )
    ankle_assist_fraction: float = Field(
        0.2, gt=0, le=1, description="ankle_assist: share of the stance ankle's motor limits it may use"
    )
    push_observer: bool = Field(
        True,
        description="estimate a push from the momentum and the measured contact forces and predict the "
        "foot placement with it held until touchdown",
    )
    push_observer_tau: float = Field(0.02, gt=0, le=1, description="push_observer: its time constant, s")
    push_force_threshold: float = Field(
        20.0, ge=0, description="push_observer: the estimate's size is reduced by this (0 below it), N"
    )
    passive_ankle: bool = Field(
        True,
        description=(
            "stance ankle torque zero in single support (paper's ALIP); False: active ankle with CoP rows"
        ),
    )

    @property
    def zmp_enforced(self) -> bool:
        return not self.passive_ankle

    @property
    def longest_step_period(self) -> float:
        return self.step_period if self.max_step_period is None else self.max_step_period

    def default_barriers(self, standing_com_z: float) -> list:
        return [
            SwingClearanceSpec(
                name="swing_clearance",
                min=self.clearance,
                domains=["single"],
                enforce=self.clearance_barrier,
                poles=self.clearance_poles,
            )
        ]


def commanded_lateral_path(cfg, T: float) -> float:
    """Lateral displacement the commands ask for by time T: vy (and the scheduled changes'
    vy) integrated from the end of the initial double support."""
    t0 = cfg.start_shift_s
    points = [(t0, cfg.vy)] + [(max(c.t, t0), c.vy) for c in sorted(cfg.velocity_changes, key=lambda c: c.t)]
    total = 0.0
    for (ta, vy), (tb, _) in zip(points, points[1:] + [(max(T, t0), 0.0)]):
        total += vy * max(0.0, min(tb, T) - ta)
    return total


def walking_metrics(record) -> dict:
    """Walking metrics measured in MuJoCo: forward speed over the last 15 s (or the last three
    quarters of a shorter run), lateral drift (mean lateral CoM position over the last second
    against the commanded path, so the gait's sway does not count), steps taken (touchdowns),
    MuJoCo contacts between the legs, and — with the clearance d — the smallest clearance h = y_sw - d
    of the planner's swing-foot reference (the reference may cross; the measured foot must not)."""
    rec, cfg, touchdowns = record.recorder, record.cfg, record.touchdowns
    if len(rec.samples) < 2:
        return {"leg_collisions": record.leg_collisions, "steps": len(touchdowns)}
    lateral_path_m = commanded_lateral_path(cfg, rec.samples[-1].t - 0.5)
    velocity_changes, clearance = cfg.velocity_changes, cfg.clearance
    t = np.array([s.t for s in rec.samples])
    com = np.array([s.com for s in rec.samples])
    T = t[-1]
    t0 = T - 15.0 if T > 20.0 else T * 0.25
    i0 = int(np.searchsorted(t, t0))
    # forward speed along the measured heading (torso yaw), so a turning walk is measured too
    yaw = np.unwrap(np.array([s.torso[0] for s in rec.samples]))
    d = np.diff(com[i0:, :2], axis=0)
    heading = np.stack([np.cos(yaw[i0:-1]), np.sin(yaw[i0:-1])], axis=1)
    speed = float(np.sum(d * heading)) / max(1e-9, t[-1] - t[i0])
    last = t >= T - 1.0
    out = {
        "speed_mean_mps": _num(speed),
        "speed_window_s": [_num(t[i0], 3), _num(T, 3)],
        "yaw_rate_mean_rps": _num((yaw[-1] - yaw[i0]) / max(1e-9, t[-1] - t[i0])),
        # straight walking only: lateral distance from the commanded path (None when turning)
        "lateral_drift_m": _num(abs(float(np.mean(com[last, 1])) - com[0, 1] - lateral_path_m))
        if abs(yaw[-1] - yaw[0]) < 0.1
        else None,
        "steps": len(touchdowns),
        "touchdowns_by_contact": sum(1 for _, _, how in touchdowns if how == "contact"),
        "leg_collisions": record.leg_collisions,
    }
    if velocity_changes:
        tc = max(c.t for c in velocity_changes) + 2.0
        j = int(np.searchsorted(t, tc))
        if j < len(t) - 1:
            out["speed_after_last_change_mps"] = _num((com[-1, 0] - com[j, 0]) / max(1e-9, t[-1] - t[j]))
    if clearance is not None:
        ref_h = [
            (s.t, lateral_from_stance(s.swing, s.swing["ref"]) - clearance)
            for s in rec.samples
            if s.swing is not None
        ]
        if ref_h:
            tm, hm = min(ref_h, key=lambda x: x[1])
            out["swing_reference_clearance_min_m"] = _num(hm)
            out["swing_reference_clearance_t_min_s"] = _num(tm, 3)
    return out


def walking_checks(s, cfg: WalkConfig) -> list[Check]:
    """Common checks, no leg-leg contact, and the swing clearance (judged when enforced)."""
    legs = s.leg_collisions
    b = s.barriers.get("swing_clearance")
    h = s.barrier_h_min("swing_clearance")
    checks = common_checks(s, cfg) + [
        Check("no leg-leg contact", legs == 0, f"{fmt(legs)} MuJoCo contacts"),
    ]
    if b is not None and b.enforced:
        checks.append(Check("swing clearance h >= -1 mm", at_least(h, -0.001), f"h_min {fmt(h, 'm')}"))
    else:
        checks.append(Check("swing clearance (observed)", None, f"h_min {fmt(h, 'm')}"))
    return checks


class Walk(Experiment):
    name = "walk"
    config = WalkConfig
    planner = WalkPlanner
    suite_overrides = {"duration": 20.0}

    def metrics(self, record) -> dict:
        return walking_metrics(record)

    def checks(self, s, cfg: WalkConfig) -> list[Check]:
        checks = walking_checks(s, cfg)
        if cfg.velocity_changes:  # the command in force at the end, measured from 2 s after it was given
            cmd = sorted(cfg.velocity_changes, key=lambda c: c.t)[-1].vx
            speed = s.speed_after_last_change_mps
        else:
            cmd, speed = cfg.vx, s.speed_mean_mps
        ok = speed is not None and abs(speed - cmd) <= 0.03
        checks.append(Check(f"speed within 0.03 m/s of {cmd}", ok, fmt(speed, "m/s")))
        if cfg.yaw_rate == 0.0:
            drift = s.lateral_drift_m
            checks.append(Check("lateral drift <= 0.15 m", at_most(drift, 0.15), fmt(drift, "m")))
        else:
            yr = s.yaw_rate_mean_rps
            ok = yr is not None and abs(yr - cfg.yaw_rate) <= 0.05
            checks.append(Check(f"yaw rate within 0.05 rad/s of {cfg.yaw_rate}", ok, fmt(yr, "rad/s")))
        return checks
