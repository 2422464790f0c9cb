"""The push-recovery envelope: walking G1 pushed at the torso for 0.15 s, magnitudes x gait phases x
directions, with the swing-clearance barrier on and off; part of the push experiment's suite.

Each run is one process-local run (`evaluation.runner.run_scenario`, lockstep, 8 s: the stack in
lockstep reproduces it bit for bit, `tests/test_stack.py`), classified from MuJoCo: `fall`,
`leg collision` (MuJoCo contacts between the legs, no fall) or `recovered`. Phases: the push
starts at the first single support at or after t = 4.00, 4.20, 4.42, 4.62 s (early and late in
two successive steps, one per stance foot); directions: toward the stance leg (the push that asks
for a crossing step) and away from it.

Acceptance (issue: safety that keeps the robot up): with the barrier on, every magnitude up to
`REQUIRED_N` is recovered at every phase and direction; no cell recovered without the barrier
falls with it; no leg contact with the barrier.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from .base import Check

FORCES_N = [10.0 * k for k in range(1, 11)]
PHASES_S = [4.0, 4.2, 4.42, 4.62]
DIRECTIONS = {"toward": False, "away": True}  # -> PushConfig.push_away
REQUIRED_N = 50.0  # recovered at every phase and direction with the barrier, up to this magnitude
OUTCOMES = ("recovered", "leg collision", "fall")


def one_run(job: tuple[float, float, str, bool]) -> dict:
    """One cell: (force N, push time s, direction, barrier on) -> its outcome, measured in MuJoCo."""
    from ..evaluation.runner import run_scenario
    from . import make_config

    force, t, direction, barrier = job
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


def jobs(forces=FORCES_N, phases=PHASES_S) -> list[tuple[float, float, str, bool]]:
    return [(f, t, d, b) for b in (False, True) for f in forces for d in DIRECTIONS for t in phases]


def run_grid(grid: list[tuple], workers: int | None = None, on_result=None) -> list[dict]:
    """Every cell of `grid`, `workers` processes at a time (default: the CPUs this process may use)."""
    workers = workers or len(os.sched_getaffinity(0))
    runs = []
    with ProcessPoolExecutor(workers) as pool:
        for r in pool.map(one_run, grid):
            runs.append(r)
            if on_result is not None:
                on_result(r)
    return runs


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


def _cell(r: dict) -> tuple:
    return (r["force_n"], r["push_time_s"], r["direction"])


def summarize(runs: list[dict]) -> dict:
    """The envelope's numbers: the largest magnitude recovered everywhere (off, on), the cells
    recovered without the barrier that fall or collide with it, the leg collisions with it."""
    on = {_cell(r): r for r in runs if r["barrier"]}
    worse = {"fall": [], "leg collision": []}
    for r in runs:
        twin = on.get(_cell(r))
        if not r["barrier"] and r["outcome"] == "recovered" and twin and twin["outcome"] != "recovered":
            worse[twin["outcome"]].append(list(_cell(r)))
    counts = {
        f"barrier_{'on' if b else 'off'}": {
            o: sum(1 for r in runs if r["barrier"] == b and r["outcome"] == o) for o in OUTCOMES
        }
        for b in (False, True)
    }
    return {
        "largest_recovered_everywhere_n": {
            "barrier_off": largest_recovered_everywhere(runs, False),
            "barrier_on": largest_recovered_everywhere(runs, True),
        },
        "outcomes": counts,
        "recovered_off_becomes_fall_on": worse["fall"],
        "recovered_off_becomes_collision_on": worse["leg collision"],
        "leg_collisions_with_barrier": [list(_cell(r)) for r in runs if r["barrier"] and r["leg_collisions"]],
    }


def checks(summary: dict) -> list[Check]:
    on = summary["largest_recovered_everywhere_n"]["barrier_on"]
    off = summary["largest_recovered_everywhere_n"]["barrier_off"]
    fall, legs = summary["recovered_off_becomes_fall_on"], summary["leg_collisions_with_barrier"]
    return [
        Check(
            f"barrier on: recovered everywhere to {REQUIRED_N:g} N",
            on is not None and on >= REQUIRED_N,
            f"largest {on} N (barrier off: {off} N)",
        ),
        Check("no recovered cell falls with it", not fall, f"{len(fall)} cells {fall}"),
        Check("no leg contact with the barrier", not legs, f"{len(legs)} cells {legs}"),
    ]


def table(runs: list[dict]) -> list[str]:
    """One text row per (barrier, direction, phase): a mark per magnitude (. recovered, C leg
    collision, F fall)."""
    mark = {"recovered": ".", "leg collision": "C", "fall": "F"}
    forces = sorted({r["force_n"] for r in runs})
    lines = ["            push N: " + " ".join(f"{f:>3g}" for f in forces)]
    for barrier in (False, True):
        for d in DIRECTIONS:
            for t in sorted({r["push_time_s"] for r in runs}):
                by_f = {r["force_n"]: r for r in runs if r["barrier"] == barrier and _cell(r)[1:] == (t, d)}
                row = " ".join(f"{mark[by_f[f]['outcome']] if f in by_f else '?':>3s}" for f in forces)
                lines.append(f"  barrier {'on ' if barrier else 'off'} {d:6s} {t:4.2f} s: {row}")
    return lines


def plot(runs: list[dict], path: Path) -> None:
    """The envelope as two heat maps (barrier off, on): magnitude x (direction, phase)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    forces = sorted({r["force_n"] for r in runs})
    phases = sorted({r["push_time_s"] for r in runs})
    cols = [(d, t) for d in DIRECTIONS for t in phases]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5), sharey=True)
    for ax, barrier in zip(axes, (False, True)):
        grid = np.full((len(forces), len(cols)), np.nan)
        for r in runs:
            if r["barrier"] == barrier:
                i, j = forces.index(r["force_n"]), cols.index((r["direction"], r["push_time_s"]))
                grid[i, j] = OUTCOMES.index(r["outcome"])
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


def write(runs: list[dict], out_dir: Path) -> dict:
    """summary.json (the numbers, the checks and every run) and envelope.png in `out_dir`."""
    out_dir.mkdir(parents=True, exist_ok=True)
    summary = summarize(runs)
    doc = {
        "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
        "summary": summary,
        "checks": [c._asdict() for c in checks(summary)],
        "runs": runs,
    }
    (out_dir / "summary.json").write_text(json.dumps(doc, indent=1))
    plot(runs, out_dir / "envelope.png")
    return summary


def run_suite_part(suite) -> bool:
    """The envelope in the main job: every cell, the table, the checks; True when they pass."""
    from ..runtime.progress import progress

    grid = jobs()
    suite.say(f"\n== push_envelope: {len(grid)} runs (magnitudes x phases x directions x barrier) ==")
    bar = progress("envelope", len(grid), unit="runs")
    runs = run_grid(grid, on_result=lambda _r: bar.update(1))
    bar.close()
    out = suite.root / "push_envelope"
    summary = write(runs, out)
    for line in table(runs):
        suite.say(line)
    ok = True
    for c in checks(summary):
        suite.say(f"  [{'PASS' if c.passed else 'FAIL'}] {c.name:40s} {c.measured}")
        ok = ok and bool(c.passed)
    suite.results["push_envelope"] = {
        "passed": ok,
        "mode": "local",
        "summary": str(out / "summary.json"),
        "largest_recovered_everywhere_n": summary["largest_recovered_everywhere_n"],
    }
    return ok
