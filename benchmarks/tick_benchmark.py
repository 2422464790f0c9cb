"""Per-tick controller time on the peers' G1 double-support balance problem.

Same problem as ../shared/peers (TSID, placo): G1 29-dof, two 6-D foot contacts (mu 0.7, sole
0.17 x 0.05 m), CoM following a 2 cm, 0.5 Hz lateral sway, torso orientation and posture tasks,
torque limits; 1000 closed-loop ticks at 1 kHz integrating the controller's own accelerations.

Prints median / p99 of model update, QP assembly, solve, the rest of `compute` (post: rebuilding
X, residual and torque checks, ZMP), the tick as `compute` times itself (total) and the whole
call timed from outside (call: also the task errors and barrier diagnostics it returns), for
each formulation and solver (`--solver`: the warm active set with ProxSuite behind it, the
default, and ProxSuite alone; with the share of ticks the active set answered and which
implementation ran, `control.active_set.BACKEND`); `--repeat` runs
each formulation several times (fresh controller each run) and reports the median over runs of
the per-run medians (p99: median of per-run p99). Saves a JSON under benchmarks/results/. Not a
test: timings depend on the machine; compare within one run.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/tick_benchmark.py
"""

from __future__ import annotations

import argparse
import json
import math
import platform
import time
from pathlib import Path

import numpy as np
import pinocchio as pin

from safewbc.control import barriers, controller, joint_feedback, qp, tasks
from safewbc.control.active_set import BACKEND as ACTIVE_SET_BACKEND
from safewbc.control.controller import WholeBodyController
from safewbc.control.qp import ACTIVE_SET_SOLVED
from safewbc.control.references import References, TaskReference
from safewbc.control.solver_backend import BACKEND, proxsuite
from safewbc.robot.description import load_description

KEYS = ("model", "assembly", "solve", "post", "total", "call")
COMPILED_BACKENDS = {  # which implementation of each compiled part ran (compiled or python)
    "active set": ACTIVE_SET_BACKEND,
    "reduced assembly": qp.ASSEMBLY_BACKEND,
    "tasks": tasks.BACKEND,
    "barriers": barriers.BACKEND,
    "joint feedback": joint_feedback.BACKEND,
    "contacts": controller.CONTACTS_BACKEND,
}


def run(formulation: str, n_ticks: int, dt: float, barriers=(), active_set: bool = True) -> dict:
    """The closed loop of the module doc; `barriers`: BarrierSpecs added to the problem."""
    desc = load_description("g1")
    ctrl = WholeBodyController(desc, formulation=formulation, barriers=barriers, qp_active_set=active_set)
    r = ctrl.robot
    q = r.standing_configuration()
    v = np.zeros(r.nv)
    r.update(q, v)
    c0 = r.com().copy()
    w, A = 2 * math.pi * 0.5, 0.02
    rows, iterations, answered = [], [], 0
    for k in range(n_ticks):
        t = k * dt
        refs = References(
            contacts=("left_sole", "right_sole"),
            com=TaskReference(
                c0 + [0, A * math.sin(w * t), 0],
                np.array([0, A * w * math.cos(w * t), 0]),
                np.array([0, -A * w * w * math.sin(w * t), 0]),
            ),
            torso=TaskReference(np.zeros(3)),
        )
        c0_call = time.perf_counter()
        out = ctrl.compute(q, v, refs)
        call_us = (time.perf_counter() - c0_call) * 1e6  # the whole call, its diagnostics included
        if not out.ok:
            raise RuntimeError(f"QP failed at tick {k}: {out.status}")
        tm = dict(out.timings_us)
        tm["post"] = tm["total"] - tm["model"] - tm["assembly"] - tm["solve"]
        tm["call"] = call_us
        rows.append(tm)
        iterations.append(out.iterations)
        answered += out.status == ACTIVE_SET_SOLVED
        v = v + dt * out.qdd
        q = pin.integrate(r.model, q, dt * v)
    r.update(q, v)
    stats = {}
    for key in KEYS:
        a = np.array([x[key] for x in rows[10:]])
        stats[key] = {"median": float(np.median(a)), "p99": float(np.percentile(a, 99))}
    stats["iterations"] = {"median": float(np.median(iterations)), "max": int(np.max(iterations))}
    stats["active_set_share"] = answered / n_ticks
    stats["sanity"] = {
        "com_y_final": float(r.com()[1] - c0[1]),
        "com_y_ref_final": A * math.sin(w * (n_ticks - 1) * dt),
    }
    return stats


def combine(runs: list[dict]) -> dict:
    """Median over runs of the per-run medians and p99s."""
    out = {
        key: {
            "median": round(float(np.median([s[key]["median"] for s in runs])), 1),
            "p99": round(float(np.median([s[key]["p99"] for s in runs])), 1),
        }
        for key in KEYS
    }
    out["runs_median_total"] = [round(s["total"]["median"], 1) for s in runs]
    out["iterations"] = runs[-1]["iterations"]
    out["active_set_share"] = round(float(np.median([s["active_set_share"] for s in runs])), 4)
    out["sanity"] = runs[-1]["sanity"]
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--formulation", default="both", choices=["reduced", "full", "both"])
    p.add_argument("--solver", default="both", choices=["active_set", "proxsuite", "both"])
    p.add_argument("--ticks", type=int, default=1000)
    p.add_argument("--repeat", type=int, default=3, help="runs per formulation (fresh controller each)")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "tick_benchmark.json")
    args = p.parse_args()
    forms = ["reduced", "full"] if args.formulation == "both" else [args.formulation]
    solvers = ["active_set", "proxsuite"] if args.solver == "both" else [args.solver]
    backend = BACKEND

    result = {
        "machine": platform.processor() or platform.machine(),
        "python": platform.python_version(),
        "numpy": np.__version__,
        "pinocchio": pin.__version__,
        "proxsuite": getattr(proxsuite, "__version__", "?"),
        "proxsuite_build": backend or "default (widest SIMD the CPU supports)",
        "active_set_backend": ACTIVE_SET_BACKEND,
        "compiled_backends": COMPILED_BACKENDS,
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "ticks": args.ticks,
        "repeat": args.repeat,
        "results": {},
    }
    for f in forms:
        for solver in solvers:
            s = combine(
                [run(f, args.ticks, 1e-3, active_set=solver == "active_set") for _ in range(args.repeat)]
            )
            result["results"][f if solver == "active_set" else f"{f}, proxsuite"] = s
            label = f"{f}, {'active set' if solver == 'active_set' else 'proxsuite'}"
            print(
                f"safewbc [{label:19s}]  "
                + "  ".join(f"{k} {s[k]['median']:6.1f} (p99 {s[k]['p99']:6.1f})" for k in KEYS)
                + f"  us   per-run total medians {s['runs_median_total']}"
                + (
                    f"  active set answered {100 * s['active_set_share']:.1f} %"
                    if solver == "active_set"
                    else ""
                )
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=2))
    print(f"proxsuite build: {result['proxsuite_build']}; active set: {ACTIVE_SET_BACKEND}; saved {args.out}")
    print(
        "compiled parts (control/compiled.py): " + ", ".join(f"{k} {v}" for k, v in COMPILED_BACKENDS.items())
    )


if __name__ == "__main__":
    main()
