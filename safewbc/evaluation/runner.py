"""Single-process closed loop: planner -> controller -> MuJoCo, in lockstep.

The three pieces meet only through small interfaces — `planner.references(t)`,
`controller.compute(q, v, refs)`, `sim.state()/set_torque()/step()` — the same ones the Zenoh
services wrap. The torque is held (zero-order hold) between control ticks.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

from ..control.controller import WholeBodyController
from ..experiments import RunConfig, RunSetup, experiment
from ..physics import fall_reason
from ..runtime.progress import progress
from ..safety.measured_barriers import MeasuredBarriers
from ..sim.mujoco_sim import MujocoSimulator
from ..sim.pushes import PushInjector
from .metrics import Recorder, RunRecord, summarize
from .summary import Summary


@dataclass
class RunResult:
    summary: Summary
    recorder: Recorder
    wall_s: float


def run_scenario(
    cfg: RunConfig, out_dir: Path | None = None, plots: bool = True, progress_label: str | None = None
) -> RunResult:
    """Run one scenario in this process; with `progress_label`, a progress bar on stderr."""
    setup = RunSetup.of(cfg)
    desc, robot, specs = setup.desc, setup.robot, setup.specs
    exp = experiment(cfg.scenario)
    planner = exp.planner(cfg, robot)
    ctrl = WholeBodyController(desc, robot=robot, barriers=specs, **cfg.controller_options())
    sim = MujocoSimulator(
        desc, robot.model, cfg.sim_dt, cfg.floor_friction, cfg.sim_perturbation, cfg.command_delay_steps
    )
    sim.reset(planner.q0)
    measured = MeasuredBarriers.for_description(sim.model, specs, desc)
    rec = Recorder(desc, cfg.settle_s, specs=specs, measured=measured)
    n_ticks = int(round(cfg.duration * cfg.control_hz))
    base0 = float(planner.q0[2])
    pushes = PushInjector(cfg.pushes)
    legs = 0
    fall = None
    wall0 = time.perf_counter()
    bar = progress(progress_label, cfg.duration) if progress_label else None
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
            com_axes=refs.com_axes,
            degraded=out.degraded == "barrier_slack",
        )
        if (why := fall_reason(s.other_contacts, s.base_height, base0)) is not None:
            fall = {"t_s": round(t, 6), "reason": why}
            break
        for _ in range(cfg.decimation):
            pushes(sim, sim.time)
            sim.step(1)
        legs += sim.leg_contacts()
        if bar is not None and k % 100 == 0:
            bar.update(sim.time - bar.n)
    if bar is not None:
        bar.close()
    record = RunRecord(cfg, rec, planner.touchdowns, legs)
    summary = summarize(
        rec,
        cfg.scenario,
        desc.name,
        sim.time,
        fall is not None,
        ctrl.failures,
        extra={
            "fall": fall,
            "control_hz": cfg.control_hz,
            "sim_dt": cfg.sim_dt,
            "formulation": cfg.formulation,
            "barrier_events": list(ctrl.barrier_log),
            "pushes": pushes.log,
            "leg_collisions": legs,
            **exp.metrics(record),
            "config": cfg.model_dump(mode="json"),
        },
    )
    if out_dir is not None:
        summary.write(out_dir)
        if plots:
            from .plots import write_plots

            write_plots(rec, out_dir, cfg.scenario)
    return RunResult(summary=summary, recorder=rec, wall_s=time.perf_counter() - wall0)
