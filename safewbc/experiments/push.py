"""The lateral push (paper IV-D): walking, a push toward the stance leg, and the swing-clearance
barrier h = y_sw - d that keeps the swing foot from crossing it.

In the suite (the paper's result, Fig. 12): the smallest magnitude (from 30 N up) at which the
unconstrained controller makes the legs really collide (MuJoCo contacts between the legs), then
the barrier at that magnitude and at 30 N (no leg contact, h >= -1 mm, no fall), side by side.
"""

from __future__ import annotations

from typing import Literal

from pydantic import Field, model_validator

from .alip import WalkPlanner
from .base import Check, Experiment, PushSpec, fmt
from .walk import WalkConfig, walking_checks, walking_metrics

# magnitudes tried on the unconstrained controller (clearance barrier observed only), N
PUSH_SEARCH_N = [30.0, 40.0, 50.0, 60.0, 80.0, 100.0]


class PushConfig(WalkConfig):
    """Walking with a lateral push at the torso (paper IV-D)."""

    scenario: Literal["push"] = "push"
    duration: float = Field(8.0, gt=0, le=3600)
    push_force: float = Field(30.0, ge=0, le=500, description="N, toward the stance leg of the step it hits")
    push_away: bool = Field(
        False, description="push away from the stance leg instead (toward the swing side)"
    )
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
                        away=self.push_away,
                        magnitude=self.push_force,
                    )
                ],
            )
        return self


def collided(s) -> bool:
    """The legs touched: MuJoCo contacts between the two legs' collision groups."""
    return (s.leg_collisions or 0) > 0


class Push(Experiment):
    name = "push"
    config = PushConfig
    planner = WalkPlanner

    def metrics(self, record) -> dict:
        return walking_metrics(record)

    def checks(self, s, cfg: PushConfig) -> list[Check]:
        checks = walking_checks(s, cfg)
        b = s.barriers.get("swing_clearance")
        ref = s.swing_reference_clearance_min_m
        if b is not None and b.enforced and cfg.plan_in_safe_set:  # the planner knows the safe set
            ok = ref is not None and ref >= 0
            checks.append(Check("planner plans inside the safe set", ok, f"reference h_min {fmt(ref, 'm')}"))
        else:
            checks.append(Check("planner reference (observed)", None, f"reference h_min {fmt(ref, 'm')}"))
        return checks

    def run_suite(self, suite) -> bool:
        """The push search, then the barrier runs; False when no magnitude made the legs collide
        or a barrier run failed its checks."""
        found, tried, runs = None, [], {}
        for force in PUSH_SEARCH_N:
            name = f"push_unconstrained_{force:g}N"
            summary = suite.run(name, "push", {"push_force": force, "clearance_barrier": False})
            if summary is None:
                return False
            runs[f"unconstrained_{force:g}N"] = summary
            hit = collided(summary)
            h = summary.barriers["swing_clearance"].h_min
            tried.append(
                {
                    "force_n": force,
                    "h_min_m": h,
                    "leg_collisions": summary.leg_collisions,
                    "fell": summary.fell,
                    "collided": hit,
                }
            )
            suite.say(
                f"\n== {name}: swing clearance h_min {h} m, leg contacts {summary.leg_collisions}, "
                f"fell={summary.fell} -> {'LEGS COLLIDED' if hit else 'no collision'} =="
            )
            suite.results[name] = {
                "passed": True,
                "mode": suite.mode_label("lockstep"),
                "summary": suite.summary_path(name),
                "collided": hit,
            }
            if hit:
                found = force
                break
        suite.results["push_search"] = {
            "tried": tried,
            "smallest_collision_force_n": found,
            "passed": found is not None,
        }
        if found is None:
            suite.say(
                f"\npush search: no magnitude in {PUSH_SEARCH_N} N made the legs collide without the barrier"
            )
            return False
        suite.say(f"\npush search: without the barrier the legs collide from {found:g} N")
        ok = True
        for force in sorted({30.0, found}):
            name = f"push_barrier_{force:g}N"
            summary = suite.run(name, "push", {"push_force": force}, judge=True)
            ok = ok and summary is not None and suite.results[name]["passed"]
            if summary is not None:
                runs[f"barrier_{force:g}N"] = summary
        side = {
            name: {
                "fell": s.fell,
                "leg_collisions": s.leg_collisions,
                "steps": s.steps,
                "swing_reference_clearance_min_m": s.swing_reference_clearance_min_m,
                "swing_clearance_h_min_m": s.barriers["swing_clearance"].h_min,
            }
            for name, s in sorted(runs.items())
        }
        suite.results["push_side_by_side"] = side
        suite.say("\npush, side by side:")
        for k, v in side.items():
            suite.say(
                f"  {k:26s} h_min {v['swing_clearance_h_min_m']} m, "
                f"reference h_min {v['swing_reference_clearance_min_m']} m, "
                f"leg contacts {v['leg_collisions']}, fell={v['fell']}"
            )
        return ok
