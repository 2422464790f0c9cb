"""Realtime loop timing of the distributed stack (not a test): sim 1 kHz, control 500 Hz and 1 kHz.

Runs `safewbc launch squat --mode realtime` for 20 s at each control rate and records the
state-to-command latency at the sim (median, p99, max), the share of late commands and the
tracking numbers, into benchmarks/results/loop_benchmark.json.

    .venv/bin/python benchmarks/loop_benchmark.py [--duration 20]
"""

from __future__ import annotations

import argparse
import json
import platform
import tempfile
import time
from pathlib import Path

from safewbc.launch import Launch
from safewbc.report import build_report
from safewbc.scenarios.config import make_config
from safewbc.stack import StackConfig


def run(control_hz: float, duration: float, affinity=None) -> dict:
    cfg = make_config("squat", duration=duration, control_hz=control_hz)
    stack = StackConfig.for_run(cfg, "realtime")
    with tempfile.TemporaryDirectory() as d:
        rc = Launch(stack, Path(d), progress=False, wall_timeout_s=duration * 4 + 60, affinity=affinity).run()
        s = build_report(Path(d) / "run.mcap", None, plots=False)
    loop = s.get("loop", {})
    return {"control_hz": control_hz, "launch_rc": rc, "fell": s["fell"], "qp_failures": s["qp_failures"],
            "com_rmse_m": s["tasks"]["com"]["rmse"], "torso_rmse_rad": s["tasks"]["torso"]["rmse"],
            "tick_us": s["tick_us"], "state_to_command_us": loop.get("state_to_command_us"),
            "late_commands": loop.get("late_commands"), "late_share": loop.get("late_share"),
            "gateway_modes": s["safety"]["gateway_modes"], "damping_reasons": s["safety"]["damping_reasons"]}


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--duration", type=float, default=20.0)
    args = p.parse_args()
    out = {"date": time.strftime("%Y-%m-%d %H:%M"), "machine": platform.processor() or platform.machine(), "runs": []}
    for hz in (500.0, 1000.0):
        r = run(hz, args.duration)
        out["runs"].append(r)
        lat = r["state_to_command_us"] or {}
        print(f"control {hz:.0f} Hz: late {r['late_commands']} ({100 * (r['late_share'] or 0):.2f} %), state->command median "
              f"{lat.get('median', float('nan')):.0f} us p99 {lat.get('p99', float('nan')):.0f} us max {lat.get('max', float('nan')):.0f} us; "
              f"fell {r['fell']}, CoM RMSE {r['com_rmse_m']}, modes {r['gateway_modes']} {r['damping_reasons']}")
    path = Path(__file__).parent / "results" / "loop_benchmark.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    print(f"saved {path}")


if __name__ == "__main__":
    main()
