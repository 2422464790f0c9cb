"""`safewbc launch`: the four services as separate OS processes over Zenoh, one MCAP log.

Embedded default (no broker): every service is a Zenoh peer listening on its own free loopback
port and connecting to the others' explicit endpoints, multicast scouting off. By default
(`secure`) the launcher makes the run's own CA and certificates and the peers speak mTLS only,
each one enforcing the per-key access control on what it receives (`runtime/security.py`).
`secure=False` (`--insecure`) is the plain wire: any process that reaches the ports may put on
every key. With `--router ENDPOINT` (plain only) the services are Zenoh clients of that router.

Sequence: write run.json and per-service Zenoh configs -> start the safety monitor (the logger)
(which logs the run configuration) -> start sim, planner, wbc -> wait for all liveliness tokens ->
progress until the sim reports `done` -> SIGTERM everyone (MCAP finalized) -> rebuild the summary
and plots from the log alone (`safewbc report`). Ctrl-C / SIGTERM are forwarded the same way.
Exit code: non-zero if any service failed.
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

from schemas import RunMode

from . import security
from .progress import progress
from .stack import SERVICES, StackConfig, write_stack
from .transport import Node, zenoh_config

IDENTITIES = ("router", *SERVICES, "dashboard", "operator", "launcher")


def free_ports(n: int) -> list[int]:
    socks, ports = [], []
    for _ in range(n):
        s = socket.socket()
        s.bind(("127.0.0.1", 0))
        socks.append(s)
        ports.append(s.getsockname()[1])
    for s in socks:
        s.close()
    return ports


def last_error(log_path: Path) -> str:
    """The last error line a service logged (its exception's message), or "no error logged"."""
    try:
        lines = log_path.read_text(errors="replace").splitlines()
    except OSError:
        return "no log"
    errors = [ln for ln in lines if "Error" in ln or " ERROR " in ln]
    return errors[-1].strip()[:300] if errors else "no error logged"


def peer_configs(out: Path, names: list[str]) -> dict[str, Path]:
    """One json5 file per participant: peer mode, own loopback listener, connect to all others."""
    ports = dict(zip(names, free_ports(len(names))))
    paths = {}
    for n in names:
        cfg = {
            "mode": "peer",
            "listen": {"endpoints": [f"tcp/127.0.0.1:{ports[n]}"]},
            "connect": {"endpoints": [f"tcp/127.0.0.1:{ports[m]}" for m in names if m != n]},
            "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": True}},
        }
        p = out / "zenoh" / f"{n}.json5"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(cfg, indent=2))
        paths[n] = p
    return paths


def client_configs(out: Path, names: list[str], router: str) -> dict[str, Path]:
    paths = {}
    for n in names:
        cfg = {
            "mode": "client",
            "connect": {"endpoints": [router]},
            "scouting": {"multicast": {"enabled": False}},
        }
        p = out / "zenoh" / f"{n}.json5"
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(json.dumps(cfg, indent=2))
        paths[n] = p
    return paths


class Launch:
    def __init__(
        self,
        stack: StackConfig,
        out: Path,
        router: str | None = None,
        progress: bool = True,
        extra_env: dict | None = None,
        wall_timeout_s: float | None = None,
        hooks=(),
        affinity: dict[str, set[int]] | None = None,
        stop_on_failure: bool = True,
        secure: bool = True,
    ):
        """`hooks`: (sim_time, fn) pairs; fn(self) runs once when the simulation passes sim_time
        (fault injection in tests). `wall_timeout_s` bounds the whole run. `affinity` pins
        services to CPUs (service -> set of CPU ids), e.g. the wbc alone on a core in realtime.
        `stop_on_failure=False` lets the sim run to its end after another service died (fault
        tests: what the gateway's safe stop does to the robot); a dead sim always ends the run."""
        self.stack, self.out, self.router, self.show_progress = stack, out, router, progress
        self.wall_timeout_s = wall_timeout_s
        self.hooks = sorted(hooks, key=lambda h: h[0])
        self.procs: dict[str, subprocess.Popen] = {}
        self.alive: dict[str, bool] = {}
        self.done = threading.Event()
        self.done_report = None  # the sim's LoopReport, once the run is done
        self.sim_t = 0.0
        self.interrupted = False
        self.env = dict(
            os.environ,
            PYTHONUNBUFFERED="1",
            OMP_NUM_THREADS="1",
            OPENBLAS_NUM_THREADS="1",
            **(extra_env or {}),
        )
        self.affinity = dict(affinity or {})
        self.stop_on_failure = stop_on_failure
        self.failed: list[str] = []
        if secure and router:
            raise ValueError(
                "secure starts its own mesh: an external router needs secure=False (for an "
                "authenticated router see `safewbc pki`)"
            )
        self.secure = secure
        self.pki: security.Pki | None = None
        self.ports: dict[str, int] = {}  # secure: each service's TLS port

    def join(self, name: str, identity: str = "launcher") -> Node:
        """A Zenoh node of this run's network (an operator's rearm, a joystick, fault injection);
        the caller closes it. A secure run connects it with `identity`'s certificate (`operator`
        may re-arm and command velocities, `launcher` only watches; any service name too)."""
        if self.secure:
            cfg = security.peer_config(self.pki, identity, self.stack.robot, self.ports, listen=False)
            path = security.write_config(self.out / "zenoh" / f"join-{name}.json5", cfg)
            return Node(name, self.stack.robot, zenoh_config(config_file=path))
        endpoints = json.loads((self.out / "zenoh" / "launcher.json5").read_text())["connect"]["endpoints"]
        return Node(
            name, self.stack.robot, zenoh_config("client" if self.router else "peer", connect=endpoints)
        )

    def _secure_configs(self) -> dict[str, Path]:
        """The run's PKI and each participant's config: a mesh of TLS peers, each carrying the
        access control (`security.peer_config`): no router, so no extra hop on the loop's path."""
        zdir = self.out / "zenoh"
        self.pki = security.make_pki(zdir / "pki", IDENTITIES)
        served = self.stack.services()
        self.ports = dict(zip(served, free_ports(len(served))))
        return {
            n: security.write_config(
                zdir / f"{n}.json5", security.peer_config(self.pki, n, self.stack.robot, self.ports)
            )
            for n in (*served, "launcher")
        }

    def start(self, name: str, cfg_path: Path) -> None:
        log = open(self.out / "logs" / f"{name}.log", "wb")
        cmd = [
            sys.executable,
            "-m",
            f"services.{name}",
            "--stack",
            str(self.out / "run.json"),
            "--zenoh-config",
            str(cfg_path),
        ]
        self.procs[name] = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=self.env, start_new_session=True
        )
        cpus = self.affinity.get(name)
        if cpus:
            os.sched_setaffinity(self.procs[name].pid, cpus)

    def start_robot_sim(self) -> None:
        """The stand-in robot (`safewbc robot-sim`) on the run's DDS domain: lockstep with a lockstep
        run (it steps on each command), on the wall clock and held until the first command in
        realtime. Its ground truth goes to `ground_truth.mcap` (what `safewbc report` judges the run
        on), its log and its end-of-run report line to `logs/robot_sim.log`."""
        link = self.stack.unitree
        run = self.stack.run_config()
        cmd = [
            sys.executable,
            "-m",
            "safewbc.cli",
            "robot-sim",
            self.stack.robot,
            "--domain",
            str(link.domain),
            "--duration",
            str(run.duration + 2.0),
            "--rate",
            str(run.control_hz),
        ]
        cmd += ["--truth-log", str((self.out / "ground_truth.mcap").resolve())]
        cmd += ["--imu-noise", link.standin_imu.model_dump_json()]
        if link.standin_perturbation is not None:
            cmd += ["--perturbation", link.standin_perturbation.model_dump_json()]
        cmd += ["--loopback"] if link.loopback else []
        cmd += ["--lockstep"] if self.stack.mode == RunMode.LOCKSTEP else ["--start-held"]
        log = open(self.out / "logs" / "robot_sim.log", "wb")
        self.procs["robot_sim"] = subprocess.Popen(
            cmd, stdout=log, stderr=subprocess.STDOUT, env=self.env, start_new_session=True
        )

    def _on_event(self, msg, _raw) -> None:
        if msg.service == "sim" and msg.event == "done":
            self.done_report = msg.data  # LoopReport
            self.done.set()

    def _wait_alive(self, names, timeout: float) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if all(self.alive.get(n) for n in names):
                return True
            if any(self.procs[n].poll() is not None for n in names if n in self.procs):
                return False
            time.sleep(0.05)
        return False

    def run(self) -> int:
        out = self.out
        (out / "logs").mkdir(parents=True, exist_ok=True)
        self.stack.mcap_path = str((out / "run.mcap").resolve())
        write_stack(self.stack, out / "run.json")
        names = [*self.stack.services(), "launcher"]
        if self.secure:
            cfgs = self._secure_configs()
        else:
            cfgs = client_configs(out, names, self.router) if self.router else peer_configs(out, names)
        node = Node("launcher", self.stack.robot, zenoh_config(config_file=cfgs["launcher"]))
        node.watch_liveliness(lambda s, up: self.alive.__setitem__(s, up))
        node.subscribe("events", self._on_event)
        # progress from the gateway's 10 Hz status (not the 500 Hz state: keep the CPU for the loop)
        node.subscribe("gateway/status", lambda m, _r: setattr(self, "sim_t", m.header.t), check_order=False)
        old = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}

        def on_signal(signum, _frame):
            self.interrupted = True
            self.done.set()

        for s in old:
            signal.signal(s, on_signal)
        rc = 0
        try:
            self.start("safety_monitor", cfgs["safety_monitor"])
            if not self._wait_alive(["safety_monitor"], self.stack.start_timeout_s):
                raise RuntimeError("the safety monitor did not come up (see logs/safety_monitor.log)")
            if self.stack.dashboard.enabled:  # serving before the first tick
                self.start("dashboard", cfgs["dashboard"])
                if not self._wait_alive(["dashboard"], self.stack.start_timeout_s):
                    why = last_error(out / "logs" / "dashboard.log")
                    raise RuntimeError(f"the dashboard did not come up: {why} (logs/dashboard.log)")
            if self.stack.unitree.robot_sim:
                self.start_robot_sim()
            for n in ("sim", "planner", "wbc"):
                self.start(n, cfgs[n])
            if not self._wait_alive(list(SERVICES), self.stack.start_timeout_s):
                dead = [n for n, p in self.procs.items() if p.poll() is not None]
                raise RuntimeError(f"services not alive (exited: {dead}); see {out / 'logs'}")
            duration = float(self.stack.run_config().duration)
            bar = progress(self.stack.scenario, duration) if self.show_progress else None
            wall0 = time.monotonic()
            while not self.done.wait(0.05):
                while self.hooks and self.sim_t >= self.hooks[0][0]:
                    self.hooks.pop(0)[1](self)
                if self.wall_timeout_s is not None and time.monotonic() - wall0 > self.wall_timeout_s:
                    sys.stderr.write(f"\nlaunch: wall-clock timeout ({self.wall_timeout_s} s)\n")
                    rc = 1
                    break
                if bar is not None:
                    bar.update(self.sim_t - bar.n)
                crashed = [n for n, p in self.procs.items() if p.poll() not in (None, 0)]
                if new := [n for n in crashed if n not in self.failed]:
                    sys.stderr.write(f"\nservice(s) failed: {new}\n")
                    self.failed += new
                if crashed and (self.stop_on_failure or "sim" in crashed):
                    break
            if bar is not None:
                bar.close()
        except RuntimeError as e:
            sys.stderr.write(f"launch: {e}\n")
            rc = 1
        finally:
            rc = max(rc, self.shutdown())
            node.close()
            for s, h in old.items():
                signal.signal(s, h)
        if self.interrupted:
            sys.stderr.write("launch: interrupted; services stopped, log finalized\n")
            return 130 if rc == 0 else rc
        return rc

    def shutdown(self, timeout: float = 15.0) -> int:
        """SIGTERM every service (the monitor last, so it logs the others' stop events), then wait."""
        order = [n for n in ("wbc", "planner", "sim", "robot_sim", "dashboard") if n in self.procs] + (
            ["safety_monitor"] if "safety_monitor" in self.procs else []
        )
        rc = 0
        for n in order:
            p = self.procs[n]
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout)
            except subprocess.TimeoutExpired:
                sys.stderr.write(
                    f"launch: {n} did not stop in {timeout} s; its thread stacks to logs/{n}.log; killing\n"
                )
                p.send_signal(signal.SIGUSR1)  # faulthandler (service_main): where it hangs
                try:
                    p.wait(1.0)
                except subprocess.TimeoutExpired:
                    pass
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()
                rc = 1
            if p.returncode not in (0, -signal.SIGTERM):
                sys.stderr.write(f"launch: {n} exited with code {p.returncode} (see logs/{n}.log)\n")
                rc = 1
        return rc
