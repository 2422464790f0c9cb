"""The floor under the realtime loop on this machine (not a test; timings vary with the host).

The stack's realtime target is sim 1 kHz / control 500 Hz with <= 1 % late commands. This script
measures what the machine allows *without* the controller, with the gateway's own deadline rule,
so the stack's numbers (benchmarks/loop_benchmark.py) can be read against it:

- `timer`: a SCHED_FIFO thread sleeping to a 1 kHz grid; share of wake-ups later than 0.5 ms
  and 1 ms (the gateway wakes like this once per physics step);
- `echo`: two processes over Zenoh on loopback, both SCHED_FIFO (80 / 70, as the stack). The
  "gateway" sleeps to a 1 kHz grid and every 2nd step publishes a 2 kB state; the "controller"
  answers each state after `compute_us` of busy work that holds the GIL (like the QP). A tick is
  late when its answer has not arrived by the last physics step of its period (the gateway's rule).
  Receive paths compared:
    * `queue`: Zenoh's default (indirect) callbacks, run on a Python thread of Zenoh's; the
      controller's callback passes the state through a queue.Queue to its main thread;
    * `direct`: the same with `indirect=False` (the callbacks run on Zenoh's receiving thread:
      one thread wake-up fewer per message);
    * `channel`: the controller's main thread blocks in `recv()` on a Zenoh ring channel; the
      gateway's answer callback is direct.
  Variants run interleaved, round after round, so a change in host noise hits all of them.

    .venv/bin/python benchmarks/loop_floor.py [--seconds 10] [--rounds 2]   # results/loop_floor.json
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import queue
import socket
import struct
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import zenoh

SIM_DT, DECIMATION, WARMUP = 0.001, 2, 200
STATE_BYTES = 2000
STOP = b"stop"  # the gateway's last sample: the controller exits


def fifo(priority: int) -> str:
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return f"SCHED_FIFO {priority}"
    except (OSError, AttributeError) as e:
        return f"SCHED_OTHER ({e})"


def config(listen: str | None, connect: str | None) -> zenoh.Config:
    cfg = zenoh.Config()
    cfg.insert_json5("mode", '"peer"')
    cfg.insert_json5("listen/endpoints", json.dumps([listen] if listen else []))
    cfg.insert_json5("connect/endpoints", json.dumps([connect] if connect else []))
    cfg.insert_json5("scouting/multicast/enabled", "false")
    return cfg


def busy(us: float) -> None:
    end = time.perf_counter() + us * 1e-6
    while time.perf_counter() < end:
        pass


def pct(a) -> dict:
    a = np.asarray(a) * 1e6
    return {"median_us": float(np.median(a)), "p99_us": float(np.percentile(a, 99)), "max_us": float(a.max())}


def timer_probe(seconds: float) -> dict:
    """Wake-up lateness of a SCHED_FIFO thread on a 1 kHz sleep grid."""
    late = []
    t = time.perf_counter()
    for _ in range(int(seconds / SIM_DT)):
        t += SIM_DT
        if (d := t - time.perf_counter()) > 0:
            time.sleep(d)
        late.append(time.perf_counter() - t)
    a = np.asarray(late)
    return {**pct(a), "over_0.5ms": float((a > 5e-4).mean()), "over_1ms": float((a > 1e-3).mean())}


def controller(connect: str, path: str, compute_us: float) -> None:
    """The answering side: a state in, `compute_us` of GIL-holding work, an answer out."""
    fifo(70)
    session = zenoh.open(config(None, connect))
    pub = session.declare_publisher(
        "floor/answer", express=True, congestion_control=zenoh.CongestionControl.BLOCK
    )
    if path == "channel":
        # Zenoh's receiving thread hands the sample straight to this thread's blocking recv()
        sub = session.declare_subscriber("floor/state", zenoh.handlers.RingChannel(16))
        while (raw := sub.recv().payload.to_bytes()) != STOP:
            while (more := sub.try_recv()) is not None:  # only the newest state matters
                raw = more.payload.to_bytes()
            if raw == STOP:
                break
            busy(compute_us)
            pub.put(raw[:8])
    else:
        states: queue.Queue = queue.Queue()
        on_state = lambda s: states.put(s.payload.to_bytes())  # noqa: E731
        # "queue": Zenoh runs the callback on a Python thread of its own (indirect, the default);
        # "direct": on its receiving thread (one thread wake-up fewer)
        sub = session.declare_subscriber(
            "floor/state", zenoh.handlers.Callback(on_state, indirect=(path == "queue"))
        )
        while (raw := states.get()) != STOP:
            while not states.empty():  # only the newest state matters (realtime)
                raw = states.get_nowait()
            if raw == STOP:
                break
            busy(compute_us)
            pub.put(raw[:8])
        sub.undeclare()
    pub.undeclare()
    session.close()


def gateway_run(path: str, compute_us: float, seconds: float) -> dict:
    """The gateway side, in this process: publish a state every 2nd step of a 1 kHz grid and
    count the ticks whose answer has not arrived by their period's last step."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    endpoint = f"tcp/127.0.0.1:{port}"
    session = zenoh.open(config(endpoint, None))
    arrived: dict[int, float] = {}
    sent: dict[int, float] = {}
    lock = threading.Condition()

    def on_answer(sample):
        now = time.perf_counter()
        (tick,) = struct.unpack("<q", sample.payload.to_bytes()[:8])
        with lock:
            arrived[tick] = now
            lock.notify_all()

    sub = session.declare_subscriber(
        "floor/answer", zenoh.handlers.Callback(on_answer, indirect=(path == "queue"))
    )
    pub = session.declare_publisher(
        "floor/state", express=True, congestion_control=zenoh.CongestionControl.BLOCK
    )
    proc = subprocess.Popen(
        [
            sys.executable,
            __file__,
            "--role",
            "controller",
            "--connect",
            endpoint,
            "--path",
            path,
            "--compute-us",
            str(compute_us),
        ]
    )
    pad = b"x" * (STATE_BYTES - 8)
    try:
        for tick in range(WARMUP):  # lockstep warm-up until routes are known
            deadline = time.monotonic() + 5
            with lock:
                sent[tick] = time.perf_counter()
            pub.put(struct.pack("<q", tick) + pad)
            with lock:
                while tick not in arrived and time.monotonic() < deadline:
                    lock.wait(0.01)
        n = int(seconds / (SIM_DT * DECIMATION))
        late, lat = 0, []
        wall0 = time.perf_counter()
        for i in range(n):
            tick = WARMUP + i
            sent[tick] = time.perf_counter()
            pub.put(struct.pack("<q", tick) + pad)
            for sub_step in range(DECIMATION):
                target = wall0 + (i * DECIMATION + sub_step + 1) * SIM_DT
                if (d := target - time.perf_counter()) > 0:
                    time.sleep(d)
            with lock:
                if tick not in arrived:
                    late += 1
        time.sleep(0.05)
        with lock:
            lat = [arrived[k] - sent[k] for k in range(WARMUP, WARMUP + n) if k in arrived]
        return {
            "path": path,
            "compute_us": compute_us,
            "ticks": n,
            "late_share": late / n,
            "answered": len(lat),
            "latency": pct(lat) if lat else None,
        }
    finally:
        pub.put(STOP)
        try:
            proc.wait(10)
        except subprocess.TimeoutExpired:
            proc.kill()
            raise
        sub.undeclare()
        pub.undeclare()
        session.close()


def cpu_steal() -> list[int]:
    with open("/proc/stat") as f:
        return [int(x) for x in f.readline().split()[1:9]]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--role", default="main", choices=["main", "controller"])
    ap.add_argument("--connect")
    ap.add_argument("--path", default="queue")
    ap.add_argument("--compute-us", type=float, default=0.0)
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--paths", nargs="+", default=["queue", "direct", "channel"])
    ap.add_argument("--compute-us-list", type=float, nargs="+", default=[0.0, 600.0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "loop_floor.json")
    a = ap.parse_args()
    if a.role == "controller":
        return controller(a.connect, a.path, a.compute_us)
    scheduling = fifo(80)
    rows = []
    for r in range(a.rounds):
        before = cpu_steal()
        rows.append({"round": r, "probe": "timer", **timer_probe(a.seconds / 2)})
        print(json.dumps(rows[-1]), flush=True)
        for compute_us in a.compute_us_list:
            for path in a.paths:
                rows.append({"round": r, "probe": "echo", **gateway_run(path, compute_us, a.seconds)})
                print(json.dumps(rows[-1]), flush=True)
        used = [y - x for x, y in zip(before, cpu_steal())]
        rows.append({"round": r, "probe": "host", "steal_share": used[7] / max(1, sum(used))})
        print(json.dumps(rows[-1]), flush=True)
    out = {
        "when_utc": time.strftime("%Y-%m-%d %H:%M", time.gmtime()),
        "machine": platform.platform(),
        "cpus": os.cpu_count(),
        "scheduling": scheduling,
        "seconds_per_run": a.seconds,
        "rows": rows,
    }
    a.out.write_text(json.dumps(out, indent=1) + "\n")
    with open(a.out.with_name("loop_floor_history.jsonl"), "a") as f:
        f.write(json.dumps(out) + "\n")
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
