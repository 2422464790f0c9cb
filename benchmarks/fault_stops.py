"""Faults during a squat (or a walk, `--scenario walk`): SIGKILL of the wbc, the planner or the
safety monitor at a random time, then 5 s of the gateway's safe stop (walking: the balance stop
first). Each run is judged from the states the gateway published (an observer on the wire,
since the monitor may be the one killed): the robot is standing when, over the last second, the
base stays above 80 % of its standing height, no body but the feet touches the floor and both
feet carry load.

    .venv/bin/python benchmarks/fault_stops.py [--runs 10] [--modes lockstep realtime]
        [--services wbc planner safety_monitor] [--stop hold|damping] [--seed 0] [--scenario squat]

Prints one line per run and a table; writes results/fault_stops.json.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from safewbc.experiments import make_config
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.runtime.launch import Launch
from safewbc.runtime.stack import StackConfig

AFTER_S = 5.0


def one_run(service: str, mode: str, at_s: float, stop: str, scenario: str = "squat") -> dict:
    seen: dict = {"states": []}

    def observe(launch):
        seen["node"] = node = launch.join("observer")
        node.subscribe("state", lambda msg, _raw: seen["states"].append(msg))

    def kill(launch):
        seen["killed_at"] = launch.sim_t
        os.kill(launch.procs[service].pid, signal.SIGKILL)

    cfg = make_config(scenario, duration=at_s + AFTER_S)
    stack = StackConfig.for_run(cfg, mode, safe_stop=stop)
    with tempfile.TemporaryDirectory() as d:
        launch = Launch(
            stack,
            Path(d),
            progress=False,
            wall_timeout_s=120.0,
            stop_on_failure=False,
            hooks=[(0.2, observe), (at_s, kill)],
        )
        try:
            launch.run()
        finally:
            if "node" in seen:
                seen["node"].close()
    base0 = RobotModel(load_description(cfg.robot)).standing_configuration()[2]
    states = seen["states"]
    end = max((m.header.t for m in states), default=0.0)
    last = [m for m in states if m.header.t >= end - 1.0]
    standing = (
        end >= at_s + AFTER_S - 0.1
        and bool(last)
        and all(m.q[2] > 0.8 * base0 and m.other_contacts == 0 for m in last)
        and all(all(w[2] > 50.0 for w in m.wrenches.values()) for m in last)
    )
    return {
        "scenario": scenario,
        "service": service,
        "mode": mode,
        "stop": stop,
        "kill_at_s": round(at_s, 3),
        "end_s": round(end, 3),
        "standing": standing,
        "base_min_last_s": round(min((m.q[2] for m in last), default=float("nan")), 4),
        "base_standing_m": round(float(base0), 4),
    }


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=int, default=10)
    p.add_argument("--modes", nargs="+", default=["lockstep", "realtime"])
    p.add_argument("--services", nargs="+", default=["wbc", "planner", "safety_monitor"])
    p.add_argument("--stop", default="hold", choices=["hold", "damping"])
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--scenario", default="squat", choices=["squat", "walk"])
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "fault_stops.json")
    args = p.parse_args()
    rng = np.random.default_rng(args.seed)
    runs = []
    for mode in args.modes:
        for service in args.services:
            for _ in range(args.runs):
                at = float(rng.uniform(1.5, 8.0))  # across the squat's down-and-up cycles
                r = one_run(service, mode, at, args.stop, args.scenario)
                runs.append(r)
                print(json.dumps(r), flush=True)
    print(f"\n{args.scenario}, safe stop '{args.stop}': robot standing 5 s after the kill")
    for mode in args.modes:
        for service in args.services:
            rs = [r for r in runs if r["mode"] == mode and r["service"] == service]
            print(f"  {mode:9s} {service:15s} {sum(r['standing'] for r in rs)} of {len(rs)}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "args": vars(args) | {"out": None},
                "runs": runs,
            },
            indent=1,
        )
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
