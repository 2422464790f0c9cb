"""Controller tick against the number of barrier rows (issue: speed, target 2): 0, 8, 16, 32, 64
A-ECBF rows on the tick benchmark's G1 double-support sway (`tick_benchmark.run`), reduced
formulation. Rows: joint-limit barriers (two per joint: upper, lower; 0.02 rad inside the URDF
limits), and for 64 all 29 joints' (58) plus 6 self-collision sphere pairs (knees, ankles, hands,
hands to the torso). Every row is in the QP at every tick (active or not).

Prints, per row count, the median and p99 of the tick and of its parts, and the growth of the
whole call's median (`call`: timed from outside, the returned diagnostics included) over 0 rows,
within each round (every row count once) and its median over the rounds; saves
results/barrier_sweep.json. Not a test: compare within one run.

    OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 taskset -c 1 .venv/bin/python benchmarks/barrier_sweep.py
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np
from tick_benchmark import KEYS, combine, run

from safewbc.barrier_specs import JointLimitsSpec, SelfCollisionSpec
from safewbc.robot.description import load_description

ROWS = (0, 8, 16, 32, 64)
PAIRS = [  # (frame a, frame b, radius a, radius b): apart in the standing posture
    ("left_knee_link", "right_knee_link", 0.05, 0.05),
    ("left_ankle_roll_link", "right_ankle_roll_link", 0.04, 0.04),
    ("left_rubber_hand", "right_rubber_hand", 0.04, 0.04),
    ("left_rubber_hand", "torso_link", 0.04, 0.08),
    ("right_rubber_hand", "torso_link", 0.04, 0.08),
    ("left_rubber_hand", "left_knee_link", 0.04, 0.05),
]


def barrier_specs(rows: int) -> list:
    """`rows` A-ECBF rows: joint limits, two rows per joint, then sphere pairs."""
    joints = load_description("g1").actuated_joints
    n_joints = min(rows // 2, len(joints))
    specs = []
    if n_joints:
        specs.append(JointLimitsSpec(name="joint_limits", joints=joints[:n_joints]))
    for i, (a, b, ra, rb) in enumerate(PAIRS[: rows - 2 * n_joints]):
        specs.append(SelfCollisionSpec(name=f"spheres_{i}", frame_a=a, frame_b=b, radius_a=ra, radius_b=rb))
    if 2 * n_joints + len(specs) - (1 if n_joints else 0) != rows:
        raise ValueError(f"cannot make {rows} rows from {len(joints)} joints and {len(PAIRS)} pairs")
    return specs


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--ticks", type=int, default=1000)
    p.add_argument(
        "--repeat",
        type=int,
        default=3,
        help="rounds; each runs every row count once (fresh controller each), so that a slow stretch "
        "of the machine falls on one round rather than on one row count",
    )
    p.add_argument("--formulation", default="reduced", choices=["reduced", "full"])
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "barrier_sweep.json")
    args = p.parse_args()
    runs: dict[int, list[dict]] = {rows: [] for rows in ROWS}
    specs = {rows: barrier_specs(rows) for rows in ROWS}
    for _ in range(args.repeat):
        for rows in ROWS:
            runs[rows].append(run(args.formulation, args.ticks, 1e-3, specs[rows]))
    results = {rows: combine(r) for rows, r in runs.items()}
    # growth over 0 rows within each round (the same stretch of the machine), then the median
    per_round = {
        rows: [100 * (r["call"]["median"] / r0["call"]["median"] - 1) for r, r0 in zip(runs[rows], runs[0])]
        for rows in ROWS
    }
    growth = {rows: round(float(np.median(g)), 1) for rows, g in per_round.items()}
    print(f"{'rows':>5} " + " ".join(f"{k:>16}" for k in KEYS) + "   growth (median of rounds; each round)")
    for rows, st in results.items():
        parts = " ".join(f"{st[k]['median']:7.1f} / {st[k]['p99']:6.1f}" for k in KEYS)
        each = " ".join(f"{g:+.0f}" for g in per_round[rows])
        print(f"{rows:5d} {parts}   {growth[rows]:+6.1f} % ({each})")
    print("(median / p99 in us per tick)")
    record = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "machine": platform.node(),
        "formulation": args.formulation,
        "ticks": args.ticks,
        "repeat": args.repeat,
        "rows": {str(k): v for k, v in results.items()},
        "growth_pct_per_round": {str(k): [round(g, 1) for g in v] for k, v in per_round.items()},
        "growth_0_to_64_pct": growth[64],
    }
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
