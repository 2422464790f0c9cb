"""The main job's experiments against a simulated robot that is not its model (one process).

Each seed perturbs only the simulator (`safewbc.sim.perturbation`: masses and inertias, link CoM
offsets, joint friction, the drives' rotor inertia the model lacks; defaults ±10 %, 1 cm, up to
0.2 N m, G1's armature ±20 %); the controller keeps the nominal
description. Every run is judged by its experiment's acceptance checks, measured in MuJoCo on the
perturbed robot.

    .venv/bin/python benchmarks/perturbed_robot.py [--seeds 0 1 2 3 4] [--experiments squat walk ...]
        [--mass-scale 0.1] [--com-offset 0.01] [--friction 0.2] [--armature-scale 0.2]
        [--no-unmodeled-armature]

Prints one line per run and writes results/perturbed_robot.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import acceptance, make_config
from safewbc.experiments.push import pair_checks
from safewbc.sim.perturbation import SimPerturbation

RUNS = {  # run -> overrides, as in the main job (push: the search's pair, barrier on)
    "squat": {"duration": 20.0},
    "bow": {"duration": 8.0},
    "arms": {"duration": 30.0},
    "squat_com_floor": {"duration": 20.0},
    "walk": {"duration": 20.0},
    "push": {"push_force": 30.0, "push_time": 4.2, "push_away": True},  # the suite's pair (search)
    "push_tuned": {"push_force": 30.0},
}
SCENARIO = {"push_tuned": "push"}  # run name -> scenario, where they differ


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2, 3, 4])
    p.add_argument("--experiments", nargs="+", default=list(RUNS), choices=list(RUNS))
    p.add_argument("--mass-scale", type=float, default=0.1)
    p.add_argument("--com-offset", type=float, default=0.01)
    p.add_argument("--friction", type=float, default=0.2)
    p.add_argument("--armature-scale", type=float, default=0.2, help="relative, per drive")
    p.add_argument(
        "--no-unmodeled-armature",
        dest="unmodeled_armature",
        action="store_false",
        help="leave out the rotor inertia the controller's model lacks (G1: all of it)",
    )
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "perturbed_robot.json")
    args = p.parse_args()
    runs = []
    for seed in args.seeds:
        pert = SimPerturbation(
            seed=seed,
            mass_scale=args.mass_scale,
            com_offset_m=args.com_offset,
            joint_friction_nm=args.friction,
            armature_scale=args.armature_scale,
            unmodeled_armature=args.unmodeled_armature,
        )
        for name in args.experiments:
            cfg = make_config(SCENARIO.get(name, name), [], **RUNS[name], sim_perturbation=pert)
            with tempfile.TemporaryDirectory() as d:
                s = run_scenario(cfg, Path(d), plots=False).summary
            checks = pair_checks(s) if name == "push" else acceptance(s)  # push: as the suite judges it
            failed = [f"{c.name}: {c.measured}" for c in checks if c.passed is False]
            r = {
                "seed": seed,
                "experiment": name,
                "passed": not failed,
                "failed": failed,
                "com_rmse_mm": [None if x is None else round(1e3 * x, 2) for x in s.tasks.com.rmse or []],
                "speed_mps": s.speed_mean_mps,
                "fell": s.fell,
                "qp_failures": s.qp_failures,
                "degraded_ticks": s.degraded_ticks,
            }
            runs.append(r)
            print(json.dumps(r), flush=True)
    what = f"mass ±{args.mass_scale:g}, CoM {args.com_offset:g} m, friction {args.friction:g} N m, armature "
    what += ("unmodeled " if args.unmodeled_armature else "") + f"±{args.armature_scale:g}"
    print(f"\nperturbed robot ({what}):")
    for name in args.experiments:
        rs = [r for r in runs if r["experiment"] == name]
        print(f"  {name:16s} passed {sum(r['passed'] for r in rs)} of {len(rs)} seeds")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    out = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "args": vars(args) | {"out": None},
        "runs": runs,
    }
    args.out.write_text(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
