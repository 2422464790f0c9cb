"""Push-recovery envelope, on its own (the main job runs the same grid: `safewbc suite --only
push_envelope`): walking G1 pushed at the torso, magnitudes x gait phases x directions, with the
swing-clearance barrier on and off. The grid, the classification and the checks are
`safewbc/experiments/push_envelope.py`.

    .venv/bin/python benchmarks/push_envelope.py [--forces 10 20 ... 100] [--workers 2]

Writes results/push_envelope/summary.json (every run, the numbers, the checks) and envelope.png.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from safewbc.experiments import push_envelope as env


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--forces", type=float, nargs="+", default=env.FORCES_N)
    p.add_argument("--workers", type=int, default=None, help="default: the CPUs this process may use")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "push_envelope")
    args = p.parse_args()
    keys = ("force_n", "push_time_s", "direction", "barrier", "outcome")
    runs = env.run_grid(
        env.jobs(args.forces), args.workers, on_result=lambda r: print(json.dumps({k: r[k] for k in keys}))
    )
    summary = env.write(runs, args.out)
    print("\n".join(env.table(runs)))
    print(json.dumps(summary, indent=1))
    for c in env.checks(summary):
        print(f"[{'PASS' if c.passed else 'FAIL'}] {c.name}: {c.measured}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
