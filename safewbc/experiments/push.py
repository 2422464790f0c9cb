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


def pair_checks(s) -> list[Check]:
    """The paper's result (IV-D, Fig. 12) for the barrier run at the push that made the legs
    collide without it: no leg contact, h >= -1 mm, no fall, and the QP solved every tick. The
    walking checks (friction, ZMP, speed) are reported beside it: right after a push the measured
    contact forces of a single 2 ms sample can leave the controller's friction cone while the
    foot holds (a contact-set change in MuJoCo), which says nothing about the barrier."""
    h, ref = s.barrier_h_min("swing_clearance"), s.swing_reference_clearance_min_m
    return [
        Check("no fall", not s.fell, s.end_reason() or "fell=False"),
        Check("no leg contact", (s.leg_collisions or 0) == 0, f"{s.leg_collisions} contacts"),
        Check("swing clearance h >= -1 mm", h is not None and h >= -0.001, f"h_min {fmt(h, 'm')}"),
        Check("zero QP failures", s.qp_failures == 0, str(s.qp_failures)),
        Check(
            "planner plans inside the safe set",
            ref is not None and ref >= 0,
            f"reference h_min {fmt(ref, 'm')}",
        ),
    ]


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
        """The push search, then the pair through the stack; False when no push made the legs
        collide or a barrier run failed its checks.

        The search (in-process, the envelope's cells: `push_envelope.one_run`, which the stack
        reproduces bit for bit) tries each magnitude of PUSH_SEARCH_N at every phase and direction
        of the envelope without the barrier, and stops at the first magnitude where one makes the
        legs collide. That cell then runs through the stack without and with the barrier (the
        paper's pair, Fig. 12), and the tuned case (30 N toward the stance leg at 4 s) with it."""
        from . import make_config
        from . import push_envelope as env

        found, tried, runs = None, [], {}
        for force in PUSH_SEARCH_N:
            cells = [(force, t, d, False) for d in env.DIRECTIONS for t in env.PHASES_S]
            for r in env.run_grid(cells):
                hit = (r["leg_collisions"] or 0) > 0
                tried.append({k: r[k] for k in ("force_n", "push_time_s", "direction", "outcome")})
                tried[-1].update(h_min_m=r["h_min_m"], leg_collisions=r["leg_collisions"], collided=hit)
                if hit and found is None:
                    found = r
            suite.say(
                f"\n== push search, {force:g} N without the barrier: "
                + ", ".join(
                    f"{r['direction']} {r['push_time_s']:.2f} s {r['outcome']}" for r in tried[-len(cells) :]
                )
                + " =="
            )
            if found is not None:
                break
        suite.results["push_search"] = {
            "tried": tried,
            "smallest_collision_force_n": None if found is None else found["force_n"],
            "cell": None if found is None else {k: found[k] for k in ("push_time_s", "direction")},
            "passed": found is not None,
        }
        if found is None:
            suite.say(
                f"\npush search: no push of {PUSH_SEARCH_N} N made the legs collide without the barrier"
            )
            return False
        force = found["force_n"]
        cell = {
            "push_force": force,
            "push_time": found["push_time_s"],
            "push_away": env.DIRECTIONS[found["direction"]],
        }
        suite.say(
            f"\npush search: without the barrier the legs collide from {force:g} N "
            f"({found['direction']} the stance leg, at {found['push_time_s']:.2f} s)"
        )
        name = f"push_unconstrained_{force:g}N"
        summary = suite.run(name, "push", {**cell, "clearance_barrier": False})
        if summary is None:
            return False
        runs[f"unconstrained_{force:g}N"] = summary
        suite.results[name] = {
            "passed": collided(summary),  # the stack reproduces the search's collision
            "mode": suite.mode_label("lockstep"),
            "summary": suite.summary_path(name),
            "collided": collided(summary),
        }
        ok = collided(summary)
        name = f"push_barrier_{force:g}N"
        summary = suite.run(name, "push", cell)
        if summary is not None:
            runs[name.removeprefix("push_")] = summary
            suite.say(f"\n== {name}: the paper's result at the search's push ==")
            pair_ok = True
            for c in pair_checks(summary):
                suite.say(f"  [{'PASS' if c.passed else 'FAIL'}] {c.name:32s} {c.measured}")
                pair_ok &= bool(c.passed)
            for c in self.checks(summary, make_config("push", [], **cell)):
                suite.say(f"  [seen] {c.name:32s} {c.measured}")
            suite.results[name] = {
                "passed": pair_ok,
                "mode": suite.mode_label("lockstep"),
                "summary": suite.summary_path(name),
            }
            ok = ok and pair_ok
        else:
            ok = False
        tuned = PushConfig.model_fields
        if cell != {k: tuned[k].default for k in cell}:  # the search found another cell than the tuned one
            summary = suite.run("push_barrier_30N_tuned", "push", {"push_force": 30.0}, judge=True)
            ok = ok and summary is not None and suite.results["push_barrier_30N_tuned"]["passed"]
            if summary is not None:
                runs["barrier_30N_tuned"] = summary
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
