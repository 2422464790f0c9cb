"""The stack's CPU budget (not a test): CPU time each service's loop needs per second of robot time.

A realtime run can only keep up if, summed over the services, the loops need less CPU per second
of robot time than the machine has cores (and with room to spare: the VM's noise, the router,
the kernel). This runs the main job's scenarios in lockstep through the stack (deterministic, the
same work as realtime without the sleeps; waiting blocks and costs nothing) and reads each
service's `loop_cpu_s` from its stop event (start-up excluded: models, solver set-up), divided by
the run's robot time. Printed per service and in total, beside the same scenario's loop in one
process (`safewbc run`: sim, planner, controller and the metrics, no wire); saved to
benchmarks/results/stack_cpu.json. Run it with OMP_NUM_THREADS=1 (as the launcher runs the services).

    .venv/bin/python benchmarks/stack_cpu.py [--scenarios walk squat] [--duration 10] [--plain]
    .venv/bin/python benchmarks/stack_cpu.py --mode realtime --scenarios walk --duration 20 \
        --repeat 3 [--stack-set planner_hz=250]

Realtime, the CPU is what the run took (its stop, if any, included), and the late share and the
gateway's safe stop are printed beside it.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from pathlib import Path

from safewbc.evaluation.report import build_report
from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import make_config
from safewbc.runtime.launch import Launch
from safewbc.runtime.mcap_log import messages_by_topic
from safewbc.runtime.stack import StackConfig, apply_overrides
from schemas.topics import key

SERVICES = ("sim", "wbc", "planner", "safety_monitor")


def loop_cpu(mcap: Path, robot: str) -> dict[str, float]:
    """Each service's loop CPU seconds from the stop events in the log (the monitor's is its
    account, logged before its log closes)."""
    out = {}
    for _, raw in messages_by_topic(mcap).get(key(robot, "events"), []):
        e = json.loads(raw)
        data = e.get("data") or {}
        if e.get("event") == "stop" and data.get("loop_cpu_s") is not None:
            out[e["service"]] = float(data["loop_cpu_s"])
    return out


def run(scenario: str, duration: float, secure: bool = True, mode: str = "lockstep", sets=()) -> dict:
    cfg = make_config(scenario, duration=duration)
    stack = apply_overrides(StackConfig.for_run(cfg, mode), list(sets))
    with tempfile.TemporaryDirectory() as d:
        t0 = time.monotonic()
        launch = Launch(stack, Path(d), progress=False, wall_timeout_s=duration * 20 + 120, secure=secure)
        rc = launch.run()
        wall = time.monotonic() - t0
        cpu = loop_cpu(Path(d) / "run.mcap", stack.robot)
        loop = build_report(Path(d) / "run.mcap", None, plots=False).loop or {}
        stops = [ln for ln in (Path(d) / "logs" / "sim.log").read_text().splitlines() if "SAFE STOP" in ln]
    missing = [s for s in SERVICES if s not in cpu]
    per_s = {s: cpu[s] / duration for s in SERVICES if s in cpu}
    return {
        "scenario": scenario,
        "mode": mode,
        "stack_sets": list(sets),
        "wire": "mTLS mesh" if secure else "plain TCP mesh",
        "duration_s": duration,
        "control_hz": cfg.control_hz,
        "launch_rc": rc,
        "wall_s": round(wall, 1),
        "loop_cpu_s": cpu,
        "missing": missing,
        "cpu_per_robot_s": {s: round(v, 3) for s, v in per_s.items()},
        "total_cpu_per_robot_s": round(sum(per_s.values()), 3),
        "late_share": loop.get("late_share"),  # realtime
        "end": loop.get("end"),
        "safe_stop": stops[0].split("SAFE STOP ", 1)[1][:200] if stops else None,
    }


def realtime_text(r: dict) -> str:
    if r["mode"] != "realtime":
        return ""
    late = "?" if r["late_share"] is None else f"{100 * r['late_share']:.1f} %"
    return f"\n       late {late}; {r['end']}; safe stop: {r['safe_stop'] or 'none'}"


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--scenarios", nargs="+", default=["walk", "squat"])
    p.add_argument("--duration", type=float, default=10.0, help="robot seconds per run")
    p.add_argument("--plain", action="store_true", help="also run each scenario on the plain wire")
    p.add_argument("--mode", default="lockstep", choices=["lockstep", "realtime"])
    p.add_argument("--repeat", type=int, default=1)
    p.add_argument("--stack-set", action="append", default=[], help="key=value (as `safewbc launch`)")
    p.add_argument("--out", default="benchmarks/results/stack_cpu.json")
    args = p.parse_args()
    rows, in_process = [], {}
    wires = (True, False) if args.plain else (True,)
    for _, scenario, secure in [(k, s, w) for k in range(args.repeat) for s in args.scenarios for w in wires]:
        r = run(scenario, args.duration, secure, args.mode, args.stack_set)
        rows.append(r)
        parts = "  ".join(f"{s} {v:.2f}" for s, v in r["cpu_per_robot_s"].items())
        note = f"  (no account from {', '.join(r['missing'])})" if r["missing"] else ""
        print(
            f"{scenario:6s} {r['wire']:14s} CPU s per robot s: {parts}  "
            f"total {r['total_cpu_per_robot_s']:.2f} (cores: {os.cpu_count()}; "
            f"launch rc {r['launch_rc']}){note}" + realtime_text(r),
            flush=True,
        )
    for scenario in args.scenarios if args.mode == "lockstep" else ():  # the same work, no wire
        loop_s = run_scenario(make_config(scenario, duration=args.duration), plots=False).wall_s
        in_process[scenario] = round(loop_s / args.duration, 3)
        print(f"{scenario:6s} in one process (`safewbc run`): {in_process[scenario]:.2f} s per robot s")
    out = {
        "in_process_s_per_robot_s": in_process,
        "when": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "machine": {"cpus": os.cpu_count(), "python": platform.python_version()},
        "rows": rows,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"saved {args.out}")
    return 0 if all(r["launch_rc"] == 0 and not r["missing"] for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
