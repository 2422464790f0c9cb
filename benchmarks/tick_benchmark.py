"""Per-tick controller time on the peers' G1 double-support balance problem.

Same problem as ../shared/peers (TSID, placo): G1 29-dof, two 6-D foot contacts (mu 0.7, sole
0.17 x 0.05 m), CoM following a 2 cm, 0.5 Hz lateral sway, torso orientation and posture tasks,
torque limits; 1000 closed-loop ticks at 1 kHz integrating the controller's own accelerations.
Prints median / p99 of model update, QP assembly and solve, and saves a JSON under
benchmarks/results/. Not a test: timings depend on the machine; compare within one run.

    OMP_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/tick_benchmark.py [--formulation full]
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

from safewbc.control.controller import References, TaskReference, WholeBodyController
from safewbc.robot.description import load_description


def run(formulation: str, n_ticks: int, dt: float) -> dict:
    desc = load_description("g1")
    ctrl = WholeBodyController(desc, formulation=formulation)
    r = ctrl.robot
    q = r.standing_configuration()
    v = np.zeros(r.nv)
    r.update(q, v)
    c0 = r.com().copy()
    w, A = 2 * math.pi * 0.5, 0.02
    rows = []
    for k in range(n_ticks):
        t = k * dt
        refs = References(
            contacts=("left_sole", "right_sole"),
            com=TaskReference(c0 + [0, A * math.sin(w * t), 0], np.array([0, A * w * math.cos(w * t), 0]),
                              np.array([0, -A * w * w * math.sin(w * t), 0])),
            torso=TaskReference(np.zeros(3)),
        )
        out = ctrl.compute(q, v, refs)
        if not out.ok:
            raise RuntimeError(f"QP failed at tick {k}: {out.status}")
        rows.append(out.timings_us)
        v = v + dt * out.qdd
        q = pin.integrate(r.model, q, dt * v)
    r.update(q, v)
    stats = {}
    for key in ("model", "assembly", "solve", "total"):
        a = np.array([x[key] for x in rows[10:]])
        stats[key] = {"median": round(float(np.median(a)), 1), "p99": round(float(np.percentile(a, 99)), 1)}
    stats["sanity"] = {"com_y_final": float(r.com()[1] - c0[1]), "com_y_ref_final": A * math.sin(w * (n_ticks - 1) * dt)}
    return stats


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--formulation", default="both", choices=["reduced", "full", "both"])
    p.add_argument("--ticks", type=int, default=1000)
    args = p.parse_args()
    forms = ["reduced", "full"] if args.formulation == "both" else [args.formulation]
    result = {"machine": platform.processor() or platform.machine(), "python": platform.python_version(),
              "date": time.strftime("%Y-%m-%d %H:%M"), "ticks": args.ticks, "results": {}}
    for f in forms:
        s = run(f, args.ticks, 1e-3)
        result["results"][f] = s
        print(f"safewbc [{f:7s}]  " + "  ".join(f"{k} {s[k]['median']:7.1f} (p99 {s[k]['p99']:7.1f})" for k in ("model", "assembly", "solve", "total")) + "  us")
    out = Path(__file__).parent / "results" / "tick_benchmark.json"
    out.write_text(json.dumps(result, indent=2))
    print(f"saved {out}")


if __name__ == "__main__":
    main()
