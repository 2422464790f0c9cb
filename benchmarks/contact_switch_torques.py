"""Torque steps at contact switches while walking (not a test): the largest per-tick change of
any motor torque on the first tick of single support (lift-off) and of double support
(touchdown), against the same statistic on every other tick. Single process, lockstep, MuJoCo.

    .venv/bin/python benchmarks/contact_switch_torques.py [--duration 6] [--set key=value ...]

Writes benchmarks/results/contact_switch_torques.json.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from safewbc.control.controller import WholeBodyController
from safewbc.experiments import make_config, make_planner
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.sim.mujoco_sim import MujocoSimulator


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--set", action="append", default=[])
    args = ap.parse_args()
    cfg = make_config("walk", args.set, duration=args.duration)
    desc = load_description(cfg.robot)
    robot = RobotModel(desc)
    planner = make_planner(cfg, robot)
    ctrl = WholeBodyController(
        desc,
        robot=robot,
        formulation=cfg.formulation,
        barriers=cfg.effective_barriers(float(robot.standing_com()[2])),
    )
    sim = MujocoSimulator(desc, robot.model, cfg.sim_dt, cfg.floor_friction)
    sim.reset(planner.q0)
    steps = {"ss": [], "ds": [], "other": []}
    prev, last_phase = None, None
    for _ in range(int(round(cfg.duration * cfg.control_hz))):
        t = sim.time
        q, v = sim.state()
        refs = planner.references(t, q, v, sim.foot_contacts()[0])
        out = ctrl.compute(q, v, refs)
        if prev is not None and t > cfg.start_shift_s:  # walking only
            du = float(np.max(np.abs(out.torque - prev)))
            steps[planner.phase if planner.phase != last_phase else "other"].append(du)
        prev, last_phase = out.torque.copy(), planner.phase
        sim.set_torque(out.torque)
        for _ in range(cfg.decimation):
            sim.step(1)
    other = np.array(steps["other"])
    result = {
        "config": {"duration_s": args.duration, "set": args.set},
        "lift_off_max_nm": max(steps["ss"]),
        "touchdown_max_nm": max(steps["ds"]),
        "switches": {"lift_off": len(steps["ss"]), "touchdown": len(steps["ds"])},
        "other_ticks_nm": {
            "median": float(np.median(other)),
            "p99": float(np.percentile(other, 99)),
            "max": float(other.max()),
        },
    }
    out_path = Path(__file__).parent / "results" / "contact_switch_torques.json"
    out_path.write_text(json.dumps(result, indent=2))
    print(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
