"""The main job's experiments solved with the warm active set (the default) and with ProxSuite
alone (`qp_active_set=false`), in process, side by side: what the solver changes. With
`--compare compiled`: the compiled parts (control/compiled.py) against their Python references
(`SAFEWBC_COMPILED=python`, in processes of their own), both with the active set.

Both solve the same QP; ProxSuite stops at its tolerance (eps_abs 1e-7 on the residuals), the
active set returns the exact optimum of the same conditions (control/active_set.py), so the
trajectories are not bit-identical. Per experiment this prints the acceptance checks of both,
the largest difference of the measured CoM and base height over the run and of the summary's
numbers, and the median solve time of both (`tick_benchmark.py` counts the ticks the active set
answers).

    .venv/bin/python benchmarks/solver_ab.py [--experiments squat walk ...] [--jobs 2]
    .venv/bin/python benchmarks/solver_ab.py --compare compiled   # writes results/compiled_ab.json

Writes results/solver_ab.json.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing
import os
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).parent))
from command_delay import RUNS, failed_checks  # noqa: E402 (the main job's runs, judged as there)

from safewbc.control.active_set import BACKEND  # noqa: E402
from safewbc.evaluation.runner import run_scenario  # noqa: E402
from safewbc.experiments import make_config  # noqa: E402


def one(job: tuple[str, bool]) -> dict:
    name, active_set = job
    scenario, overrides = RUNS[name]
    cfg = make_config(scenario, [], **overrides, qp_active_set=active_set)
    with tempfile.TemporaryDirectory() as d:
        res = run_scenario(cfg, Path(d), plots=False)
    s, samples = res.summary, res.recorder.samples
    failed = failed_checks(name, s)
    return {
        "experiment": name,
        "active_set": active_set,
        "passed": not failed,
        "failed": failed,
        "numbers": {
            "fell": s.fell,
            "qp_failures": s.qp_failures,
            "com_rmse_m": s.tasks.com.rmse,
            "torso_rmse_rad": s.tasks.torso.rmse,
            "friction_margin_min": s.friction_margin_min,
            "zmp_margin_min_m": s.zmp_margin_min_m,
            "speed_mps": s.speed_mean_mps,
            "swing_clearance_h_min_m": s.barrier_h_min("swing_clearance"),
            "leg_collisions": s.leg_collisions,
        },
        "solve_us_median": s.tick_us.split["solve"].median,
        "tick_us_median": s.tick_us.median,
        "com": [list(map(float, x.com)) for x in samples],
        "base_height": [float(x.base_height) for x in samples],
    }


def _numbers_diff(a: dict, b: dict) -> float:
    """The largest absolute difference between two runs' summary numbers (booleans as 0/1)."""
    worst = 0.0
    for k, va in a.items():
        vb = b[k]
        xa, xb = np.atleast_1d(np.array(va, dtype=float)), np.atleast_1d(np.array(vb, dtype=float))
        if xa.shape == xb.shape and np.isfinite(xa).all() and np.isfinite(xb).all():
            worst = max(worst, float(np.abs(xa - xb).max()))
    return worst


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--experiments", nargs="+", default=list(RUNS), choices=list(RUNS))
    p.add_argument("--jobs", type=int, default=2)
    p.add_argument("--compare", choices=["solver", "compiled"], default="solver")
    p.add_argument(
        "--out", type=Path, default=None, help="default results/solver_ab.json or compiled_ab.json"
    )
    args = p.parse_args()
    results = Path(__file__).parent / "results"
    args.out = args.out or results / ("solver_ab.json" if args.compare == "solver" else "compiled_ab.json")
    if args.compare == "solver":
        plan = [(n, a) for n in args.experiments for a in (True, False)]
        with ProcessPoolExecutor(args.jobs) as pool:
            runs = list(pool.map(one, plan))
    else:  # the same runs twice; the second half in fresh processes that import the Python references
        runs = []
        for choice, flag in (("compiled", True), ("python", False)):
            os.environ["SAFEWBC_COMPILED"] = choice  # read at import by the spawned workers
            spawn = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(args.jobs, mp_context=spawn) as pool:
                half = list(pool.map(one, [(n, True) for n in args.experiments]))
            runs += [{**r, "active_set": flag} for r in half]  # the label: compiled (True) or not
        os.environ.pop("SAFEWBC_COMPILED")
    print(f"active set backend: {BACKEND}")
    rows = []
    for n in args.experiments:
        fast, plain = (
            next(r for r in runs if r["experiment"] == n and r["active_set"] is a) for a in (True, False)
        )
        k = min(len(fast["com"]), len(plain["com"]))
        com = float(np.abs(np.array(fast["com"][:k]) - np.array(plain["com"][:k])).max())
        base = float(np.abs(np.array(fast["base_height"][:k]) - np.array(plain["base_height"][:k])).max())
        row = {
            "experiment": n,
            "passed": [fast["passed"], plain["passed"]],
            "com_max_diff_m": com,
            "base_height_max_diff_m": base,
            "numbers_max_diff": _numbers_diff(fast["numbers"], plain["numbers"]),
            "solve_us_median": [fast["solve_us_median"], plain["solve_us_median"]],
            "tick_us_median": [fast["tick_us_median"], plain["tick_us_median"]],
            "numbers": [fast["numbers"], plain["numbers"]],
        }
        rows.append(row)
        print(
            f"{n:19s} passed {row['passed'][0]!s:5} / {row['passed'][1]!s:5}  "
            f"max |dCoM| {com:.2e} m  max |d base z| {base:.2e} m  "
            f"summary numbers {row['numbers_max_diff']:.2e}  "
            f"solve {row['solve_us_median'][0]:.0f} / {row['solve_us_median'][1]:.0f} us"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    out = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "compare": args.compare,
        "backend": BACKEND,
        "runs": rows,
    }
    args.out.write_text(json.dumps(out, indent=1))
    legend = "active set / ProxSuite alone" if args.compare == "solver" else "compiled / Python references"
    print(f"({legend})  wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
