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

from .control.controller import WholeBodyController
from .metrics import Recorder, summarize, write_summary
from .robot.description import load_description
from .scenarios.config import RunConfig
from .scenarios.references import make_planner
from .safety.measured_barriers import MeasuredBarriers
from .sim.mujoco_sim import MujocoSimulator


def apply_pushes(sim: MujocoSimulator, pushes, t: float) -> None:
    """Set the external forces of the scenario's pushes active at time t (zero otherwise)."""
    for p in pushes:
        active = p.t <= t < p.t + p.duration
        sim.set_external_force(p.body, np.asarray(p.force) if active else np.zeros(3))


@dataclass
class RunResult:
    summary: dict
    recorder: Recorder
    wall_s: float


def run_scenario(cfg: RunConfig, out_dir: Path | None = None, plots: bool = True, progress=None) -> RunResult:
    desc = load_description(cfg.robot)
    ctrl = WholeBodyController(desc, formulation=cfg.formulation)
    planner = make_planner(cfg, ctrl.robot)
    specs = cfg.effective_barriers(float(planner.com0[2]))
    ctrl = WholeBodyController(desc, robot=ctrl.robot, formulation=cfg.formulation, barriers=specs)
    robot = ctrl.robot
    sim = MujocoSimulator(desc, robot.model, cfg.sim_dt, cfg.floor_friction)
    sim.reset(planner.q0)
    measured = MeasuredBarriers(sim.model, specs, desc.torso_frame, desc.base_link, desc.actuated_joints)
    rec = Recorder(desc, cfg.settle_s, specs=specs, measured=measured)
    n_ticks = int(round(cfg.duration * cfg.control_hz))
    base0 = float(planner.q0[2])
    fell = False
    wall0 = time.perf_counter()
    for k in range(n_ticks):
        t = sim.time
        q, v = sim.state()
        refs = planner.references(t)
        out = ctrl.compute(q, v, refs)
        sim.set_torque(out.torque)
        apply_pushes(sim, cfg.pushes, t)
        wrenches, _, others = sim.foot_contacts()
        s = rec.record(t, sim.model, sim.data, wrenches, others, refs.contacts, refs.com.pos, refs.torso.pos,
                       refs.arms.pos if refs.arms is not None else None, out.torque, robot.torque_limit, out.ok,
                       out.fallback, out.timings_us, out.barriers)
        if s.other_contacts > 0 or s.base_height < 0.5 * base0:
            fell = True
            break
        sim.step(cfg.decimation)
        if progress is not None and k % 100 == 0:
            progress(k / n_ticks)
    summary = summarize(rec, cfg.scenario, desc.name, sim.time, fell, ctrl.failures,
                        extra={"control_hz": cfg.control_hz, "sim_dt": cfg.sim_dt, "formulation": cfg.formulation,
                               "barrier_events": list(ctrl.barrier_log), "config": cfg.model_dump(mode="json")})
    if out_dir is not None:
        write_summary(summary, out_dir)
        if plots:
            from .plots import write_plots
            write_plots(rec, out_dir, cfg.scenario)
    return RunResult(summary=summary, recorder=rec, wall_s=time.perf_counter() - wall0)
