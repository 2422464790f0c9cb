"""The main job's experiments with the torque command applied late (one process per run).

The simulator applies each command `command_delay_steps` physics steps after the controller sent
it (`RunConfig.command_delay_steps`, deterministic: a real gateway's measure-to-apply latency);
the controller solves at the state its command will meet (`delay_compensation`,
safewbc/control/prediction.py) or, for comparison, at the measured one. Every run is judged by its
experiment's acceptance checks, measured in MuJoCo.

    .venv/bin/python benchmarks/command_delay.py [--delays 0 2 4] [--experiments squat walk ...]

Prints one line per run and writes results/command_delay.json.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import acceptance, make_config
from safewbc.experiments.push import pair_checks

RUNS = {  # run -> (scenario, overrides), as in the main job (push: the search's pair, barrier on)
    "squat": ("squat", {"duration": 20.0}),
    "bow": ("bow", {"duration": 8.0}),
    "arms": ("arms", {"duration": 30.0}),
    "squat_com_floor": ("squat_com_floor", {"duration": 20.0}),
    "walk": ("walk", {"duration": 20.0}),
    "push": ("push", {"push_force": 30.0, "push_time": 4.2, "push_away": True}),
    "push_unconstrained": (
        "push",
        {"push_force": 30.0, "push_time": 4.2, "push_away": True, "clearance_barrier": False},
    ),
    "push_tuned": ("push", {"push_force": 30.0}),
}


def failed_checks(name: str, s) -> list[str]:
    """The acceptance checks run `name` (of RUNS) failed, from its summary `s`."""
    if name == "push_unconstrained":  # the pair's other half: judged on falling only
        return [f"fell: {s.end_reason()}"] if s.fell else []
    checks = pair_checks(s) if name == "push" else acceptance(s)
    return [f"{c.name}: {c.measured}" for c in checks if c.passed is False]


def one(job: tuple[str, int, bool]) -> dict:
    name, delay, compensate = job
    scenario, overrides = RUNS[name]
    cfg = make_config(scenario, [], **overrides, command_delay_steps=delay, delay_compensation=compensate)
    with tempfile.TemporaryDirectory() as d:
        s = run_scenario(cfg, Path(d), plots=False).summary
    failed = failed_checks(name, s)
    return {
        "experiment": name,
        "delay_steps": delay,
        "delay_ms": round(delay * cfg.sim_dt * 1e3, 3),
        "compensated": compensate,
        "passed": not failed,
        "failed": failed,
        "fell": s.fell,
        "qp_failures": s.qp_failures,
        "com_rmse_mm": [None if x is None else round(1e3 * x, 2) for x in s.tasks.com.rmse or []],
        "speed_mps": s.speed_mean_mps,
        "swing_clearance_h_min_m": s.barrier_h_min("swing_clearance"),
        "leg_collisions": s.leg_collisions,
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--delays", type=int, nargs="+", default=[0, 2, 4], help="physics steps")
    p.add_argument("--experiments", nargs="+", default=list(RUNS), choices=list(RUNS))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "command_delay.json")
    args = p.parse_args()
    plan = [
        (n, d, c)
        for d in args.delays
        for c in ((True,) if d == 0 else (True, False))
        for n in args.experiments
    ]
    runs = []
    with ProcessPoolExecutor(args.jobs) as pool:
        for r in pool.map(one, plan):
            runs.append(r)
            print(json.dumps(r), flush=True)
    print("\ncommand delay (physics steps, compensated?): experiments passed")
    for d in args.delays:
        for c in (True,) if d == 0 else (True, False):
            rs = [r for r in runs if r["delay_steps"] == d and r["compensated"] == c]
            bad = [r["experiment"] for r in rs if not r["passed"]]
            print(
                f"  {d} steps ({rs[0]['delay_ms']} ms), {'compensated' if c else 'not compensated':15s} "
                f"{sum(r['passed'] for r in rs)} of {len(rs)}" + (f"  failed: {bad}" if bad else "")
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    out = {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "args": vars(args) | {"out": None}}
    args.out.write_text(json.dumps(out | {"runs": runs}, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
