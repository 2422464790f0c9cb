"""Single-process closed loop: planner -> controller -> MuJoCo, in lockstep.

The three pieces meet only through small interfaces — `planner.references(t)`,
`controller.compute(q, v, refs)`, `sim.state()/set_torque()/step()` — the same ones the Zenoh
services wrap. The torque is held (zero-order hold) between control ticks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..control.controller import WholeBodyController
from ..robot.description import load_description
from ..robot.model import RobotModel
from ..safety.measured_barriers import MeasuredBarriers
from ..scenarios.config import RunConfig
from ..scenarios.references import make_planner
from ..sim.mujoco_sim import MujocoSimulator
from .metrics import Recorder, commanded_lateral_path, summarize, walking_summary, write_summary


class PushInjector:
    """Applies the scenario's pushes (see `PushSpec`) to the simulator, one call per physics step."""

    def __init__(self, pushes):
        self.pushes = list(pushes)
        self.started: dict[int, tuple[float, np.ndarray]] = {}
        self.log: list[dict] = []

    def __call__(self, sim: MujocoSimulator, t: float) -> None:
        total: dict[str, np.ndarray] = {p.body: np.zeros(3) for p in self.pushes}
        for i, p in enumerate(self.pushes):
            if i not in self.started and t >= p.t:
                force = self._resolve(sim, p)
                if force is not None:
                    self.started[i] = (t, force)
                    self.log.append({"t": round(t, 4), "body": p.body, "force": force.round(3).tolist()})
            if i in self.started:
                t0, force = self.started[i]
                if t0 <= t < t0 + p.duration:
                    total[p.body] += force
        for body, f in total.items():
            sim.set_external_force(body, f)

    @staticmethod
    def _resolve(sim: MujocoSimulator, p) -> np.ndarray | None:
        if not p.toward_stance:
            return np.asarray(p.force, float)
        wrenches, _ = sim.foot_contacts()
        weight = 9.81 * float(np.sum(sim.model.body_mass))
        loaded = [c for c, w in wrenches.items() if w[2] > 0.05 * weight]
        if len(loaded) != 1:
            return None  # wait for single support
        stance = loaded[0]
        swing = next(c for c in wrenches if c != stance)
        dy = sim.site_pose(stance)[0][1] - sim.site_pose(swing)[0][1]
        return np.array([0.0, np.sign(dy) * p.magnitude, 0.0])


@dataclass
class RunResult:
    summary: dict
    recorder: Recorder
    wall_s: float


def run_scenario(cfg: RunConfig, out_dir: Path | None = None, plots: bool = True, progress=None) -> RunResult:
    desc = load_description(cfg.robot)
    robot = RobotModel(desc)
    planner = make_planner(cfg, robot)
    specs = cfg.effective_barriers(float(robot.standing_com()[2]))
    ctrl = WholeBodyController(desc, robot=robot, formulation=cfg.formulation, barriers=specs)
    sim = MujocoSimulator(desc, robot.model, cfg.sim_dt, cfg.floor_friction)
    sim.reset(planner.q0)
    measured = MeasuredBarriers.for_description(sim.model, specs, desc)
    rec = Recorder(desc, cfg.settle_s, specs=specs, measured=measured)
    n_ticks = int(round(cfg.duration * cfg.control_hz))
    base0 = float(planner.q0[2])
    pushes = PushInjector(cfg.pushes)
    legs = 0
    fell = False
    wall0 = time.perf_counter()
    for k in range(n_ticks):
        t = sim.time
        q, v = sim.state()
        wrenches, others = sim.foot_contacts()  # one measurement per tick: planner and recorder
        refs = planner.references(t, q, v, wrenches)
        out = ctrl.compute(q, v, refs)
        sim.set_torque(out.torque)
        s = rec.record(
            t,
            sim.model,
            sim.data,
            wrenches,
            others,
            refs.contacts,
            refs.com.pos,
            refs.torso.pos,
            refs.arms.pos if refs.arms is not None else None,
            out.torque,
            robot.torque_limit,
            out.ok,
            out.fallback,
            out.timings_us,
            out.barriers,
            swing_refs={f: r.pos for f, (r, _) in refs.swing_foot.items()},
        )
        if s.other_contacts > 0 or s.base_height < 0.5 * base0:
            fell = True
            break
        for _ in range(cfg.decimation):
            pushes(sim, sim.time)
            sim.step(1)
        legs += sim.leg_contacts()
        if progress is not None and k % 100 == 0:
            progress(k / n_ticks)
    summary = summarize(
        rec,
        cfg.scenario,
        desc.name,
        sim.time,
        fell,
        ctrl.failures,
        extra={
            "control_hz": cfg.control_hz,
            "sim_dt": cfg.sim_dt,
            "formulation": cfg.formulation,
            "barrier_events": list(ctrl.barrier_log),
            "pushes": pushes.log,
            "leg_collisions": legs,
            **walking_summary(
                rec,
                getattr(planner, "touchdowns", None),
                legs,
                getattr(cfg, "clearance", None),
                getattr(cfg, "velocity_changes", None),
                commanded_lateral_path(cfg, rec.samples[-1].t - 0.5 if rec.samples else 0.0),
            ),
            "config": cfg.model_dump(mode="json"),
        },
    )
    if out_dir is not None:
        write_summary(summary, out_dir)
        if plots:
            from .plots import write_plots

            write_plots(rec, out_dir, cfg.scenario)
    return RunResult(summary=summary, recorder=rec, wall_s=time.perf_counter() - wall0)
