"""The walking tick against the double-support tick (issue: speed, target 3), in process.

Runs the walk (0.2 m/s, swing-clearance barrier, force blending at contact switches) and the
squat closed-loop in MuJoCo, one process, and times `WholeBodyController.compute` per tick from
outside, by contact domain: single support, double support, the blending double support of a
contact switch (a normal-force bound set), and the squat's double support. Prints medians and
p99 in us and the ratios to the squat's (and to the walk's own plain double support, where the
gait has one after the settling second: G1's has only blending ones); saves
results/walk_tick.json. Not a test: compare within one run.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/walk_tick.py --rounds 3
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from safewbc.control.active_set import BACKEND
from safewbc.control.controller import WholeBodyController
from safewbc.evaluation.runner import RunSetup
from safewbc.experiments import experiment, make_config
from safewbc.sim.mujoco_sim import MujocoSimulator


def timed_run(scenario: str, duration: float, active_set: bool) -> dict[str, list[float]]:
    """Per-domain call times (us) of one closed-loop run after its settling second."""
    cfg = make_config(scenario, [], duration=duration, qp_active_set=active_set)
    setup = RunSetup.of(cfg)
    planner = experiment(cfg.scenario).planner(cfg, setup.robot)
    ctrl = WholeBodyController(
        setup.desc, robot=setup.robot, barriers=setup.specs, **cfg.controller_options()
    )
    sim = MujocoSimulator(setup.desc, setup.robot.model, cfg.sim_dt, cfg.floor_friction)
    sim.reset(planner.q0)
    out: dict[str, list[float]] = {}
    for _ in range(int(round(duration * cfg.control_hz))):
        q, v = sim.state()
        wrenches, _ = sim.foot_contacts()
        refs = planner.references(sim.time, q, v, wrenches)
        t0 = time.perf_counter()
        res = ctrl.compute(q, v, refs)
        us = (time.perf_counter() - t0) * 1e6
        if not res.ok:
            raise RuntimeError(f"{scenario}: QP failed at t = {sim.time:.3f} s: {res.status}")
        sim.set_torque(res.torque)
        sim.step(cfg.decimation)
        if sim.time < cfg.settle_s:
            continue
        if len(refs.contacts) == 1:
            domain = "single support"
        elif refs.contact_force_max:  # bounds on the normal forces: a contact switch blends
            domain = "blending double support"
        else:
            domain = "double support"
        out.setdefault(f"{scenario}, {domain}", []).append(us)
    return out


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=6.0, help="s of each run")
    p.add_argument("--solver", default="active_set", choices=["active_set", "proxsuite"])
    p.add_argument(
        "--rounds",
        type=int,
        default=1,
        help="walk and squat alternately this many times: the medians "
        "and each round's single-support ratio (a noisy round shows as an outlier)",
    )
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "walk_tick.json")
    args = p.parse_args()
    active = args.solver == "active_set"
    times: dict[str, list[float]] = {}
    ratios = []
    for _ in range(max(1, args.rounds)):
        this = timed_run("walk", args.duration, active) | timed_run("squat", args.duration, active)
        ratios.append(
            float(np.median(this["walk, single support"]) / np.median(this["squat, double support"]))
        )
        for k, v in this.items():
            times.setdefault(k, []).extend(v)
    stats = {
        k: {"median": float(np.median(v)), "p99": float(np.percentile(v, 99)), "ticks": len(v)}
        for k, v in times.items()
    }
    squat = stats["squat, double support"]["median"]
    walk_ds = stats.get("walk, double support", {}).get("median", float("nan"))
    print(f"solver {args.solver} (active set backend {BACKEND}); call of compute, us")
    for k, s in stats.items():
        own = f", x{s['median'] / walk_ds:.2f} of the walk's DS" if np.isfinite(walk_ds) else ""
        print(
            f"  {k:34s} median {s['median']:6.1f}  p99 {s['p99']:7.1f}  ({s['ticks']} ticks)  "
            f"x{s['median'] / squat:.2f} of the squat's{own}"
        )
    print(
        "  single support / the squat's double support, per round: " + ", ".join(f"{r:.2f}" for r in ratios)
    )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    meta = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "solver": args.solver,
        "backend": BACKEND,
        "rounds": len(ratios),
        "single_support_ratio_per_round": ratios,
    }
    args.out.write_text(json.dumps(meta | {"domains": stats}, indent=1))
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
