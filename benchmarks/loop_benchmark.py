"""Realtime loop timing of the distributed stack (not a test): sim 1 kHz, control 500 Hz and 1 kHz.

Runs `safewbc launch squat --mode realtime` for 20 s per run, repeated (this VM's scheduling
noise varies from minute to minute): at 500 Hz with the default SCHED_FIFO priorities for sim and
wbc, the wbc spinning and blocking in turn (`wbc_wait`); for comparison at 500 Hz with every
service on the default scheduler; and at 1 kHz control (spinning); all on the default wire (the
mTLS mesh; `--tls-ab` interleaves it with the plain one; `--dashboard-ab` runs without and with
the live dashboard and a viewer subscribed to all of it). Before each run, `loop_floor.py`'s echo
runs for `--floor-seconds` in the same window, and its late share is printed beside ours. Records the
state-to-command latency at the sim (median, p99, max over the wall-clock ticks), the share of
late commands (the command answering state k not there when state k+1 is due), whether the
watchdog tripped and when, the controller tick, the wbc side of the latency (state stamp -> command
stamp, with and without the QP compute), the tracking numbers, and the VM's CPU steal
share during the run (time the hypervisor ran someone else while this VM wanted the CPU), into
benchmarks/results/loop_benchmark.json.

    .venv/bin/python benchmarks/loop_benchmark.py [--duration 20] [--repeat 3]
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from safewbc.evaluation.report import build_report
from safewbc.experiments import make_config
from safewbc.runtime.launch import Launch
from safewbc.runtime.mcap_log import messages_by_topic
from safewbc.runtime.stack import StackConfig
from schemas.topics import key


def cpu_times() -> list[int]:
    """Aggregate CPU jiffies from /proc/stat: user nice system idle iowait irq softirq steal."""
    with open("/proc/stat") as f:
        return [int(x) for x in f.readline().split()[1:9]]


def wbc_side_us(rows, stack: StackConfig, late_ticks: list[int]) -> dict:
    """From the log (`rows(topic)`: its decoded messages), per wall-clock tick, where the time
    from the state's stamp (sim) to the command's stamp (wbc) went: state transit (stamp -> the
    wbc has it: its Zenoh callback, or its polling loop when it spins), hand-off (callback ->
    control loop), waiting for references, the QP compute. Median and p99 over the ticks that
    were on time and, separately, over the late ones (which segment the misses come from). What
    follows the command's stamp (its transit to the sim) is in the sim's `command_transit_us`."""
    # the ticks the gateway timed: wall-clock ticks in torque control (a damping gateway times none)
    state = {o["tick"]: o["header"]["stamp_ns"] for o in rows("state") if o["mode"] == "torque"}
    diag = {o["tick"]: o for o in rows("diagnostics")}
    late = set(late_ticks)
    seg: dict[str, dict[str, list[float]]] = {"on_time": {}, "late": {}}
    commands = rows("command")
    for c in commands:
        k = c["tick"]
        if k < stack.realtime_warmup_ticks or k not in state or k not in diag:
            continue
        d = seg["late" if k in late else "on_time"]
        parts = {
            **diag[k].get("pipeline_us", {}),
            "compute": diag[k]["timings_us"]["total"],
            "state_stamp_to_command_stamp": (c["header"]["stamp_ns"] - state[k]) / 1e3,
        }
        for name, v in parts.items():
            d.setdefault(name, []).append(v)
    pct = lambda a: {"median": round(float(np.median(a)), 1), "p99": round(float(np.percentile(a, 99)), 1)}  # noqa: E731
    out = {group: {name: pct(v) for name, v in d.items()} for group, d in seg.items() if d}
    # which side stalled: the largest gap between consecutive wall-clock states (the sim's clock)
    # and between consecutive commands (the wbc's answers), ms
    for name, stamps in (
        ("state", [state[k] for k in sorted(state) if k >= stack.realtime_warmup_ticks]),
        ("command", [c["header"]["stamp_ns"] for c in commands if c["tick"] >= stack.realtime_warmup_ticks]),
    ):
        out.setdefault("largest_gap_ms", {})[name] = (
            round(float(np.max(np.diff(stamps))) / 1e6, 1) if len(stamps) > 1 else None
        )
    return out


def floor_probe(seconds: float) -> dict:
    """`loop_floor.py` in the same window, just before a run: the machine's own late share for a
    Zenoh echo with 600 us of work (the `channel` path, SCHED_FIFO as the stack) and the share of
    1 kHz timer wake-ups more than 1 ms late. A noisy window shows in the floor as in our runs."""
    with tempfile.TemporaryDirectory() as d:
        out = Path(d) / "floor.json"
        cmd = [sys.executable, str(Path(__file__).with_name("loop_floor.py")), "--rounds", "1"]
        cmd += [
            "--seconds",
            str(seconds),
            "--paths",
            "channel",
            "--compute-us-list",
            "600",
            "--out",
            str(out),
        ]
        done = subprocess.run(cmd, capture_output=True, text=True, timeout=seconds * 4 + 60)
        if done.returncode != 0 or not out.exists():
            return {"error": (done.stderr.strip().splitlines() or ["no output"])[-1][:300]}
        rows = json.loads(out.read_text())["rows"]
    echo = next(r for r in rows if r["probe"] == "echo")
    timer = next(r for r in rows if r["probe"] == "timer")
    return {"echo_late_share": echo["late_share"], "timer_over_1ms": timer["over_1ms"]}


def floor_text(floor: dict | None) -> str:
    if floor is None:
        return "floor not measured"
    if "error" in floor:
        return f"floor failed: {floor['error']}"
    echo, timer = 100 * floor["echo_late_share"], 100 * floor["timer_over_1ms"]
    return f"floor: echo {echo:.1f} % late, timer {timer:.2f} % > 1 ms"


def run(
    control_hz: float,
    duration: float,
    priorities: dict | None = None,
    secure: bool = True,
    dashboard: bool = False,
    **stack_fields,
) -> dict:
    cfg = make_config("squat", duration=duration, control_hz=control_hz)
    extra = dict(stack_fields) if priorities is None else {"realtime_priority": priorities, **stack_fields}
    stack = StackConfig.for_run(cfg, "realtime", **extra)
    viewer = None
    if dashboard:  # the dashboard with a viewer subscribed to every channel (what it costs in use)
        from safewbc.runtime.launch import free_ports
        from safewbc.runtime.stack import DashboardConfig
        from safewbc.viz.ws_client import FoxgloveClient

        stack.dashboard = DashboardConfig(enabled=True, port=free_ports(1)[0])
        viewer = FoxgloveClient(stack.dashboard.port, deadline_s=duration * 4 + 90)
        threading.Thread(target=viewer.run, daemon=True).start()
    with tempfile.TemporaryDirectory() as d:
        before = cpu_times()
        rc = Launch(stack, Path(d), progress=False, wall_timeout_s=duration * 4 + 60, secure=secure).run()
        used = [b - a for a, b in zip(before, cpu_times())]
        s = build_report(Path(d) / "run.mcap", None, plots=False).model_dump(mode="json")
        by_topic = messages_by_topic(Path(d) / "run.mcap")
        rows = lambda name: [json.loads(raw) for _, raw in by_topic.get(key(stack.robot, name), [])]  # noqa: E731
        wbc_side = wbc_side_us(rows, stack, s.get("loop", {}).get("late_ticks", []))
        sim_log = (Path(d) / "logs" / "sim.log").read_text().splitlines()
        damping = [ln for ln in sim_log if "SAFE STOP" in ln or "DAMPING" in ln]  # why torque control ended
        monitor_stop = [e for e in s["service_events"] if e.startswith("safety_monitor:stop")]
        n = {t: len(by_topic.get(key(stack.robot, t), [])) for t in ("state", "references", "command")}
        stops = [(e["service"], e["data"]) for e in rows("events") if e["event"] == "stop" and e.get("data")]
        cpu_s = {service: data["cpu_s"] for service, data in stops}
    loop = s.get("loop", {})
    return {
        "control_hz": control_hz,
        "secure": secure,
        "dashboard": dashboard,
        "viewer_received": None if viewer is None else {k: len(v) for k, v in viewer.received.items()},
        "scheduling": loop.get("scheduling"),
        "launch_rc": rc,
        "end": loop.get("end"),
        "fell": s["fell"],
        "qp_failures": s["qp_failures"],
        "com_rmse_m": s["tasks"]["com"]["rmse"],
        "torso_rmse_rad": s["tasks"]["torso"]["rmse"],
        "tick_us": s["tick_us"],
        "state_to_command_us": loop.get("state_to_command_us"),
        "command_transit_us": loop.get("command_transit_us"),
        "realtime_ticks": loop.get("realtime_ticks"),
        "late_commands": loop.get("late_commands"),
        "late_share": loop.get("late_share"),
        "damping": damping[:1],
        "monitor_stop": monitor_stop[:1],
        "wbc_side_us": wbc_side,
        # CPU time of each service's process over the whole run (start-up included)
        "service_cpu_s": cpu_s,
        # share of states the planner and the wbc answered (realtime: both skip to the newest state)
        "answered": {
            "references": n["references"] / max(1, n["state"]),
            "command": n["command"] / max(1, n["state"]),
        },
        # CPU time the hypervisor gave to others while this VM wanted it (host noise)
        "steal_share": used[7] / max(1, sum(used)),
        "busy_share": 1 - (used[3] + used[4]) / max(1, sum(used)),
    }


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--duration", type=float, default=20.0)
    p.add_argument("--repeat", type=int, default=3)
    p.add_argument(
        "--fifo-500-only",
        action="store_true",
        help="only the 500 Hz SCHED_FIFO runs, spin and block interleaved (quick A/B)",
    )
    p.add_argument(
        "--tls-ab",
        action="store_true",
        help="500 Hz SCHED_FIFO, wbc_wait=block: the plain wire (--insecure) and the default "
        "(an mTLS mesh with access control) interleaved; saved as loop_benchmark_tls.json",
    )
    p.add_argument(
        "--dashboard-ab",
        action="store_true",
        help="500 Hz SCHED_FIFO, wbc_wait=block: without and with the live dashboard (a viewer "
        "subscribed to every channel) interleaved; saved as loop_benchmark_dashboard.json",
    )
    p.add_argument(
        "--floor-seconds",
        type=float,
        default=4.0,
        help="before each run, loop_floor.py's echo for this long (0: skip): the window's own floor",
    )
    args = p.parse_args()
    out = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "machine": platform.processor() or platform.machine(),
        "duration_s": args.duration,
        "runs": [],
    }
    # (control Hz, priorities (None: the default SCHED_FIFO ones, {}: default scheduler), wbc_wait);
    # spin and block interleaved so that a change in the host's noise hits both
    plan = [(500.0, None, w) for _ in range(args.repeat) for w in ("spin", "block")]
    if args.tls_ab:
        plan = [(500.0, None, "block", sec) for _ in range(args.repeat) for sec in (False, True)]
    elif args.dashboard_ab:
        plan = [(500.0, None, "block", True, live) for _ in range(args.repeat) for live in (False, True)]
    elif not args.fifo_500_only:
        plan += [(500.0, {}, "block")] * max(1, args.repeat - 1) + [(1000.0, None, "spin")] * max(
            1, args.repeat - 1
        )
    for hz, prio, wait, *ab in plan:
        secure = bool(ab[0]) if ab else True  # the default wire, unless the A/B says otherwise
        live = bool(ab[1]) if len(ab) > 1 else False
        floor = floor_probe(args.floor_seconds) if args.floor_seconds > 0 else None
        r = run(hz, args.duration, prio, secure=secure, dashboard=live, wbc_wait=wait)
        r["floor"] = floor
        r["wbc_wait"] = wait
        out["runs"].append(r)
        nan = float("nan")
        lat = r["state_to_command_us"] or {}
        share = 100 * r["late_share"] if r["late_share"] is not None else nan
        sched = (
            ("FIFO sim/wbc" if prio is None else "default scheduler")
            + (", secure" if secure else ", plain")
            + (", dashboard + viewer" if live else "")
        )
        damping = r["damping"][0].split("WARNING ")[-1] if r["damping"] else "no damping"
        print(
            f"control {hz:.0f} Hz, {sched}, wbc {wait}: "
            f"late {r['late_commands']} of {r['realtime_ticks']} ({share:.1f} %; {floor_text(floor)}), "
            f"state->command median {lat.get('median', nan):.0f} us p99 {lat.get('p99', nan):.0f} us "
            f"max {lat.get('max', nan):.0f} us; tick median {r['tick_us']['median']:.0f} us; "
            f"end {r['end']}; CoM RMSE {r['com_rmse_m']}; "
            f"largest gaps {r['wbc_side_us'].get('largest_gap_ms')} ms; {damping}",
            flush=True,
        )
    ab_files = {"tls_ab": "loop_benchmark_tls.json", "dashboard_ab": "loop_benchmark_dashboard.json"}
    name = next((f for flag, f in ab_files.items() if getattr(args, flag)), "loop_benchmark.json")
    path = Path(__file__).parent / "results" / name
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(out, indent=2))
    # one line per invocation: the VM's noise varies over the day, keep every window measured
    with open(path.with_name("loop_benchmark_history.jsonl"), "a") as f:
        f.write(json.dumps(out) + "\n")
    print(f"saved {path} (and appended to loop_benchmark_history.jsonl)")


if __name__ == "__main__":
    main()
