"""Push-recovery envelope (issue: safety that keeps the robot up): walking G1 pushed at the torso
for 0.15 s, magnitudes x gait phases x directions, with the swing-clearance barrier on and off.
Every run is one process, lockstep, 8 s, classified from MuJoCo: `fall`, `leg collision` (MuJoCo
contacts between the legs, no fall) or `recovered`.

Phases: the push starts at the first single support at or after t = 4.00, 4.20, 4.42, 4.62 s
(early and late in two successive steps, one per stance foot); directions: toward the stance leg
(the push that asks for a crossing step) and away from it.

    .venv/bin/python benchmarks/push_envelope.py [--forces 10 20 ... 100] [--workers 2]

Writes results/push_envelope.json (every run) and results/push_envelope.png (the table).
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

PHASES_S = [4.0, 4.2, 4.42, 4.62]
DIRECTIONS = {"toward": False, "away": True}  # push_away


def one(args: tuple) -> dict:
    force, t, direction, barrier = args
    from safewbc.evaluation.runner import run_scenario
    from safewbc.experiments import make_config

    cfg = make_config(
        "push", [], push_force=force, push_time=t, push_away=DIRECTIONS[direction], clearance_barrier=barrier
    )
    with tempfile.TemporaryDirectory() as d:
        s = run_scenario(cfg, Path(d), plots=False).summary
    outcome = "fall" if s.fell else "leg collision" if (s.leg_collisions or 0) > 0 else "recovered"
    return {
        "force_n": force,
        "push_time_s": t,
        "direction": direction,
        "barrier": barrier,
        "outcome": outcome,
        "h_min_m": s.barrier_h_min("swing_clearance"),
        "leg_collisions": s.leg_collisions,
        "fall": s.end_reason(),
        "pushes": s.pushes,
    }


def largest_recovered_everywhere(runs: list[dict], barrier: bool) -> float | None:
    """The largest magnitude such that it and every smaller one is recovered at every phase and
    direction (None if even the smallest is not)."""
    best = None
    for f in sorted({r["force_n"] for r in runs}):
        cell = [r for r in runs if r["force_n"] == f and r["barrier"] == barrier]
        if not cell or any(r["outcome"] != "recovered" for r in cell):
            break
        best = f
    return best


def plot(runs: list[dict], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    forces = sorted({r["force_n"] for r in runs})
    cols = [(d, t) for d in DIRECTIONS for t in PHASES_S]
    code = {"recovered": 0, "leg collision": 1, "fall": 2}
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, barrier in zip(axes, (False, True)):
        grid = np.full((len(forces), len(cols)), np.nan)
        for r in runs:
            if r["barrier"] == barrier:
                grid[forces.index(r["force_n"]), cols.index((r["direction"], r["push_time_s"]))] = code[
                    r["outcome"]
                ]
        ax.imshow(
            grid,
            origin="lower",
            cmap=matplotlib.colors.ListedColormap(["#4caf50", "#ff9800", "#e53935"]),
            vmin=-0.5,
            vmax=2.5,
            aspect="auto",
        )
        ax.set_xticks(range(len(cols)), [f"{d}\n{t:g} s" for d, t in cols], fontsize=7)
        ax.set_yticks(range(len(forces)), [f"{f:g}" for f in forces])
        ax.set_title(f"swing-clearance barrier {'on' if barrier else 'off'}")
        ax.set_xlabel("direction, push time")
    axes[0].set_ylabel("push, N")
    fig.suptitle("push recovery (green: recovered, orange: leg collision, red: fall), measured in MuJoCo")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--forces", type=float, nargs="+", default=[10.0 * k for k in range(1, 11)])
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "push_envelope.json")
    args = p.parse_args()
    jobs = [(f, t, d, b) for b in (False, True) for f in args.forces for d in DIRECTIONS for t in PHASES_S]
    runs = []
    with ProcessPoolExecutor(args.workers) as pool:
        for r in pool.map(one, jobs):
            runs.append(r)
            print(
                json.dumps({k: r[k] for k in ("force_n", "push_time_s", "direction", "barrier", "outcome")}),
                flush=True,
            )
    cells = {}
    for r in runs:
        if r["barrier"] is False and r["outcome"] == "recovered":
            twin = next(
                x
                for x in runs
                if x["barrier"] and all(x[k] == r[k] for k in ("force_n", "push_time_s", "direction"))
            )
            cells.setdefault(twin["outcome"], []).append((r["force_n"], r["push_time_s"], r["direction"]))
    summary = {
        "largest_recovered_everywhere_n": {
            "barrier_off": largest_recovered_everywhere(runs, False),
            "barrier_on": largest_recovered_everywhere(runs, True),
        },
        "recovered_off_becomes_fall_on": cells.get("fall", []),
        "leg_collisions_with_barrier": [
            (r["force_n"], r["push_time_s"], r["direction"])
            for r in runs
            if r["barrier"] and r["leg_collisions"]
        ],
    }
    print(json.dumps(summary, indent=1))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {"date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()), "summary": summary, "runs": runs},
            indent=1,
        )
    )
    plot(runs, args.out.with_suffix(".png"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
