"""Small measurements behind the realtime loop's design choices (not a test; timings vary).

- foot contacts: the gateway's vectorized `MujocoSimulator.foot_contacts` against the per-contact
  loop it replaced (same wrenches), µs per call on a standing G1;
- parsing a RobotState: `json.loads` + `model_validate` (before) against one
  `model_validate_json` (the transport's fast path);
- SIGKILL -> the peer's socket sees EOF: the kernel closes a killed process's sockets only after
  unmapping its memory, so a bigger process is seen dead later by Zenoh (and by the gateway's
  liveliness watch); bare interpreter against the wbc's imports;
- a full garbage collection over a freshly built controller's heap (why services freeze it);
- the QP tick after the CPU idled (sleep) against after a busy spin (why the realtime wbc spins);
- a Zenoh session's own publications reach its ring-buffer subscriber synchronously (why the
  monitor can drain right after publishing its own account).

    .venv/bin/python benchmarks/loop_probes.py      # results/loop_probes.json
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import mujoco
import numpy as np


def _per_call_us(fn, n: int) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def _loop_foot_contacts(sim):
    """The per-contact loop the gateway used before (reference)."""
    m, d = sim.model, sim.data
    wrenches = {name: np.zeros(6) for name in sim.foot_body}
    body_to_name = {b: n for n, b in sim.foot_body.items()}
    others, f6 = 0, np.zeros(6)
    for i in range(d.ncon):
        c = d.contact[i]
        if c.geom1 == sim.floor_id:
            other, sign = c.geom2, 1.0
        elif c.geom2 == sim.floor_id:
            other, sign = c.geom1, -1.0
        else:
            continue
        mujoco.mj_contactForce(m, d, i, f6)
        f_world = sign * c.frame.reshape(3, 3).T @ f6[:3]
        name = body_to_name.get(int(m.geom_bodyid[other]))
        if name is None:
            others += 1
            continue
        wrenches[name][:3] += f_world
        wrenches[name][3:] += np.cross(c.pos - d.site_xpos[sim.site_id[name]], f_world)
    return wrenches, others


def foot_contacts() -> dict:
    from safewbc.robot.description import load_description
    from safewbc.robot.model import RobotModel
    from safewbc.sim.mujoco_sim import MujocoSimulator

    desc = load_description("g1")
    robot = RobotModel(desc)
    sim = MujocoSimulator(desc, robot.model, 1e-3, 1.0)
    q = robot.standing_configuration()
    q[2] -= 0.02
    sim.reset(q)
    diff = 0.0
    for _ in range(300):
        sim.step(1)
        a, oa = _loop_foot_contacts(sim)
        b, ob = sim.foot_contacts()
        assert oa == ob
        diff = max(diff, max(float(np.abs(a[k] - b[k]).max()) for k in a))
    return {
        "contacts": int(sim.data.ncon),
        "max_abs_diff": diff,
        "loop_us": _per_call_us(lambda: _loop_foot_contacts(sim), 2000),
        "vectorized_us": _per_call_us(sim.foot_contacts, 2000),
    }


def parsing() -> dict:
    from schemas import TOPICS, Header

    model = TOPICS["state"].model
    rng = np.random.default_rng(0)  # full-precision floats, as the gateway sends them
    msg = model(
        header=Header(seq=1, stamp_ns=time.time_ns(), t=0.1, source="sim"),
        tick=1,
        q=rng.normal(size=36).tolist(),
        v=rng.normal(size=35).tolist(),
        wrenches={"left_sole": rng.normal(size=6).tolist(), "right_sole": rng.normal(size=6).tolist()},
        other_contacts=0,
        leg_contacts=0,
        mode="torque",
    )
    raw = msg.model_dump_json().encode()
    return {
        "bytes": len(raw),
        "json_loads_then_validate_us": _per_call_us(lambda: model.model_validate(json.loads(raw)), 5000),
        "model_validate_json_us": _per_call_us(lambda: model.model_validate_json(raw), 5000),
    }


def kill_to_socket_eof(code: str, n: int = 5) -> list[float]:
    out = []
    for _ in range(n):
        srv = socket.socket()
        srv.bind(("127.0.0.1", 0))
        srv.listen(1)
        port = srv.getsockname()[1]
        child = (
            f"{code}\nimport socket, time\n"
            f"s = socket.create_connection(('127.0.0.1', {port}))\ns.send(b'x')\ntime.sleep(60)"
        )
        p = subprocess.Popen([sys.executable, "-c", child])
        conn, _ = srv.accept()
        conn.recv(1)
        time.sleep(0.3)
        t0 = time.perf_counter()
        os.kill(p.pid, signal.SIGKILL)
        conn.recv(1)  # EOF once the kernel has closed the killed process's socket
        out.append(round((time.perf_counter() - t0) * 1e3, 2))
        p.wait()
        conn.close()
        srv.close()
    return out


def full_collection_ms() -> list[float]:
    """gc.collect() right after building a wbc controller (what settle_heap does once at start,
    and what an automatic full collection would cost inside the loop without gc.freeze)."""
    import gc

    from safewbc.control.controller import WholeBodyController
    from safewbc.robot.description import load_description

    ctrl = WholeBodyController(load_description("g1"))  # noqa: F841 (kept alive: its objects are the heap)
    out = []
    for _ in range(3):
        t0 = time.perf_counter()
        gc.collect()
        out.append(round((time.perf_counter() - t0) * 1e3, 2))
    return out


def local_delivery() -> dict:
    import zenoh

    cfg = zenoh.Config()
    cfg.insert_json5("scouting/multicast/enabled", "false")
    cfg.insert_json5("listen/endpoints", "[]")
    session = zenoh.open(cfg)
    try:
        sub = session.declare_subscriber("probe/**", zenoh.handlers.RingChannel(16))
        pub = session.declare_publisher("probe/x", express=True)
        got = 0
        for i in range(200):
            pub.put(b"%d" % i)
            got += sub.try_recv() is not None
    finally:
        session.close()
    return {"published": 200, "received_before_the_next_put": got}


def qp_tick_after_idle(ticks: int = 400) -> dict:
    """Median QP tick (µs) of a standing G1 when each tick follows a wait: back to back, a 1.5 ms
    busy spin, or a sleep of 0.1 / 0.3 / 1.5 ms. On this VM a CPU that idles for 0.3 ms or more
    comes back slow (the host runs other work on it; caches go cold): why the realtime wbc spins
    (`StackConfig.wbc_wait`)."""
    from safewbc.control.controller import WholeBodyController
    from safewbc.control.references import References, TaskReference
    from safewbc.robot.description import load_description

    ctrl = WholeBodyController(load_description("g1"))
    r = ctrl.robot
    q, v = r.standing_configuration(), np.zeros(r.nv)
    r.update(q, v)
    refs = References(
        contacts=("left_sole", "right_sole"),
        com=TaskReference(r.com().copy()),
        torso=TaskReference(np.zeros(3)),
    )

    def spin(s: float) -> None:
        end = time.perf_counter() + s
        while time.perf_counter() < end:
            pass

    waits = {
        "back_to_back": lambda: None,
        "spin_1.5ms": lambda: spin(1.5e-3),
        "sleep_0.1ms": lambda: time.sleep(1e-4),
        "sleep_0.3ms": lambda: time.sleep(3e-4),
        "sleep_1.5ms": lambda: time.sleep(1.5e-3),
    }
    out = {}
    for name, wait in waits.items():
        ticks_us = []
        for _ in range(ticks):
            wait()
            ticks_us.append(ctrl.compute(q, v, refs).timings_us["total"])
        out[name] = round(float(np.median(ticks_us[20:])), 1)
    return out


def main() -> None:
    result = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "foot_contacts": foot_contacts(),
        "parse_robot_state": parsing(),
        "kill_to_socket_eof_ms": {
            "bare_interpreter": kill_to_socket_eof("pass"),
            "wbc_imports": kill_to_socket_eof("import services.wbc.service"),
        },
        "full_gc_after_building_the_wbc_ms": full_collection_ms(),
        "zenoh_local_delivery": local_delivery(),
        "qp_tick_after_idle_us": qp_tick_after_idle(),
    }
    print(json.dumps(result, indent=2))
    path = Path(__file__).parent / "results" / "loop_probes.json"
    path.write_text(json.dumps(result, indent=2))
    print(f"saved {path}")


if __name__ == "__main__":
    main()
