"""What one message costs on this machine (not a test): CPU per message of a publisher and a
subscriber in two processes, 2 kB at 500 Hz (a state's size and rate), over Zenoh (plain TCP peers,
the subscriber by callback as the services do, and by a blocking FIFO handler) and, for scale,
over a bare TCP socket between two Python processes.

The stack sends about four messages per control tick to nine receivers (state to the wbc, the
planner and the monitor; references to the wbc, the monitor and the sim; the command to the sim
and the monitor; the diagnostics to the monitor), so a message's cost times thirteen is the
transport's share of a tick. Printed and saved to benchmarks/results/transport_cost.json.

    .venv/bin/python benchmarks/transport_cost.py [--messages 5000] [--repeat 2]
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import time
from pathlib import Path

PAYLOAD = b'{"x": [' + b"1.2345678901234," * 120 + b"0.0]}"  # ~2 kB of JSON numbers
PERIOD_S = 0.002


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def zenoh_session(listen: str | None, connect: str | None):
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("scouting/multicast/enabled", "false")
    if listen:
        conf.insert_json5("listen/endpoints", json.dumps([listen]))
    if connect:
        conf.insert_json5("connect/endpoints", json.dumps([connect]))
    return zenoh.open(conf)


def paced(n: int, send) -> float:
    """Send n messages at PERIOD_S; the CPU seconds per message (pacing sleeps included)."""
    c0, t0 = time.process_time(), time.perf_counter()
    for k in range(n):
        if (d := t0 + k * PERIOD_S - time.perf_counter()) > 0:
            time.sleep(d)
        send(PAYLOAD)
    return (time.process_time() - c0) / n


def publisher(kind: str, port: int, n: int) -> dict:
    if kind == "socket":
        s = socket.create_connection(("127.0.0.1", port))
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        per = paced(n, s.sendall)
        s.close()
        return {"publisher_us": per * 1e6}
    session = zenoh_session(f"tcp/127.0.0.1:{port}", None)
    pub = session.declare_publisher("bench/state", express=True)
    deadline = time.monotonic() + 10
    while not pub.matching_status.matching and time.monotonic() < deadline:
        time.sleep(0.01)
    time.sleep(0.5)
    per = paced(n, pub.put)
    time.sleep(0.5)
    session.close()
    return {"publisher_us": per * 1e6}


def subscriber(kind: str, port: int, n: int) -> dict:
    """Receives n messages; CPU per message from the first to the last (its idle loop included)."""
    got, c0 = 0, None
    if kind == "socket":
        ls = socket.socket()
        ls.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        ls.bind(("127.0.0.1", port))
        ls.listen(1)
        print("ready", flush=True)
        c, _ = ls.accept()
        total = 0
        while total < n * len(PAYLOAD):
            b = c.recv(65536)
            if not b:
                break
            c0 = time.process_time() if c0 is None else c0
            total += len(b)
        got = total // len(PAYLOAD)
    else:
        import zenoh

        session = zenoh_session(None, f"tcp/127.0.0.1:{port}")
        count = [0]
        if kind == "zenoh_callback":

            def on_sample(sample):
                sample.payload.to_bytes()
                count[0] += 1

            session.declare_subscriber("bench/state", on_sample)
        else:
            sub = session.declare_subscriber("bench/state", zenoh.handlers.FifoChannel(8192))
        print("ready", flush=True)
        deadline = time.monotonic() + n * PERIOD_S + 20
        while count[0] < n and time.monotonic() < deadline:
            if kind == "zenoh_callback":
                time.sleep(0.02)
            else:
                sub.recv().payload.to_bytes()
                count[0] += 1
            if count[0] and c0 is None:
                c0 = time.process_time()
        got = count[0]
        session.close()
    return {"received": got, "subscriber_us": (time.process_time() - (c0 or 0)) / max(1, got) * 1e6}


def pair(kind: str, n: int) -> dict:
    port = free_port()
    me = [sys.executable, __file__, "--role"]
    sub = subprocess.Popen(
        [*me, "sub", kind, str(port), str(n)], stdout=subprocess.PIPE, text=True, env=os.environ
    )
    assert sub.stdout.readline().strip() == "ready"
    pub = subprocess.run([*me, "pub", kind, str(port), str(n)], capture_output=True, text=True, timeout=120)
    out, _ = sub.communicate(timeout=60)
    row = {"kind": kind, **json.loads(pub.stdout.strip().splitlines()[-1])}
    row.update(json.loads(out.strip().splitlines()[-1]))
    return row


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--messages", type=int, default=5000)
    p.add_argument("--repeat", type=int, default=2)
    p.add_argument("--out", default="benchmarks/results/transport_cost.json")
    p.add_argument("--role", nargs=4, help=argparse.SUPPRESS)
    args = p.parse_args()
    if args.role:
        role, kind, port, n = args.role
        fn = publisher if role == "pub" else subscriber
        print(json.dumps(fn(kind, int(port), int(n))), flush=True)
        return 0
    pacing_us = paced(args.messages, lambda _payload: None) * 1e6  # the publishers' sleeps alone
    print(f"pacing alone (the publishers' sleeps, nothing sent): {pacing_us:.1f} us per period", flush=True)
    rows = []
    for _ in range(args.repeat):
        for kind in ("zenoh_callback", "zenoh_fifo", "socket"):
            r = pair(kind, args.messages)
            rows.append(r)
            print(
                f"{kind:15s} publisher {r['publisher_us']:6.1f} us/msg  subscriber {r['subscriber_us']:6.1f} "
                f"us/msg  ({r['received']} of {args.messages} received)",
                flush=True,
            )
    out = {
        "when": time.strftime("%Y-%m-%d %H:%M:%S UTC", time.gmtime()),
        "cpus": os.cpu_count(),
        "pacing_us": pacing_us,
        "rows": rows,
    }
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    Path(args.out).write_text(json.dumps(out, indent=1))
    print(f"saved {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
