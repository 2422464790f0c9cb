"""The wbc service: state + task references in, torque command and diagnostics out.

Lockstep: for the state of tick k it waits for the references of tick k, so a run is
deterministic. Realtime: it answers each new state with the newest references (held to second
order from the state they answered to this one's time, `References.advanced`), waiting for the
state either in the kernel (`wbc_wait = "block"`, Zenoh callbacks) or by polling Zenoh's ring
buffers without ever sleeping (`"spin"`: a CPU that never idles, for a dedicated core). Inputs are
validated twice: by the transport (schema) and here (dimensions, contact names); a bad input is
dropped and counted, never passed to the QP.
"""

from __future__ import annotations

import logging
import math
import os
import queue
import threading
import time

import numpy as np

from safewbc.control.controller import WholeBodyController
from safewbc.control.references import References
from safewbc.experiments import RunSetup
from safewbc.runtime.stack import StackConfig, WbcWait
from safewbc.runtime.transport import Node
from safewbc.runtime.wire import ReferencesDecoder, StateChecker, WireError
from schemas import RunMode

log = logging.getLogger("safewbc.wbc")


class WbcService:
    def __init__(self, node: Node, stack: StackConfig, stop: threading.Event):
        self.node, self.stack, self.stop = node, stack, stop
        cfg = self.cfg = stack.run_config()
        setup = RunSetup.of(cfg)
        desc, robot = setup.desc, setup.robot
        specs = [b for b in setup.specs if b.name not in stack.wbc_disabled_barriers]
        if stack.wbc_disabled_barriers:
            log.warning("fault injection: barriers left out of the QP: %s", stack.wbc_disabled_barriers)
        self.ctrl = WholeBodyController(desc, robot=robot, barriers=specs, **cfg.controller_options())
        # compensate the command delay the gateway measures, on the physics step's grid (lockstep:
        # exactly the configured one, so the run is the single-process run bit for bit)
        self.follow_delay = cfg.delay_compensation
        self.delay_quantum = cfg.sim_dt
        self.robot = robot
        self.decode = ReferencesDecoder(desc)
        self.check_state = StateChecker(desc, robot.nq, robot.nv)
        self.states: queue.Queue = queue.Queue()
        self.refs: dict[int, References] = {}
        self.latest_refs: References | None = None
        self.latest_refs_at = 0.0
        self.latest_refs_t = 0.0  # robot time of the state the newest references answered
        self.refs_age_s = 0.0  # how far this tick's references were held (realtime)
        self.max_ref_age_s = stack.stale_command_periods * 2 / cfg.control_hz  # realtime only
        self.cond = threading.Condition()
        self.p_cmd = node.publisher("command")
        self.p_diag = node.publisher("diagnostics")
        self.spin = stack.mode == RunMode.REALTIME and stack.wbc_wait == WbcWait.SPIN
        if self.spin and len(os.sched_getaffinity(0)) < 2:
            # a spinning wbc would take the only CPU from the planner and the monitor
            log.warning("wbc_wait=spin needs 2 CPUs, this process may use 1: waiting by blocking instead")
            self.spin = False
        node.stats["wait"] = (
            str(WbcWait.SPIN if self.spin else WbcWait.BLOCK)
            if stack.mode == RunMode.REALTIME
            else "lockstep"
        )
        if self.spin:  # no Zenoh callback takes the GIL from the QP: the loop polls both
            self.state_poller, self.refs_poller = node.poller("state"), node.poller("references")
        else:
            node.subscribe("state", self._on_state)
            node.subscribe("references", self._on_refs)
        node.stop_when_run_ends(stop)
        node.announce()

    def _sized(self, msg) -> bool:
        """The state fits this robot (`StateChecker`); else dropped and counted."""
        try:
            self.check_state(msg)
        except WireError as e:
            self.node.drop("state", e.reason, e.detail)
            return False
        return True

    def _on_state(self, msg, _raw) -> None:
        if self._sized(msg):
            self.states.put((msg, time.time_ns()))

    def _next_state(self, lockstep: bool):
        """(state, time it was received in ns) or None when stopping. Block: from the callback's
        queue (realtime: the newest one). Spin (realtime): poll Zenoh's ring buffer without ever
        sleeping; `os.sched_yield` lets this process's Zenoh threads of the same priority run."""
        if self.spin:
            while not self.stop.is_set():
                msg = self.state_poller.newest()
                if msg is not None and self._sized(msg):
                    return msg, time.time_ns()
                self._poll_refs()
                os.sched_yield()
            return None
        while not self.stop.is_set():
            try:
                msg, received_ns = self.states.get(timeout=0.1)
            except queue.Empty:
                continue
            if not lockstep:  # realtime: only the newest state matters
                while not self.states.empty():
                    msg, received_ns = self.states.get_nowait()
            return msg, received_ns
        return None

    def _on_refs(self, msg, _raw) -> None:
        refs = self._convert(msg)
        if refs is None:
            return
        with self.cond:
            if self.stack.mode == RunMode.LOCKSTEP:
                self.refs[msg.tick] = refs
            self.latest_refs = refs
            self.latest_refs_at = time.monotonic()
            self.latest_refs_t = msg.header.t
            self.cond.notify_all()

    def _poll_refs(self) -> None:
        if (msg := self.refs_poller.newest()) is not None:
            self._on_refs(msg, None)

    def _convert(self, msg) -> References | None:
        try:
            return self.decode(msg)
        except WireError as e:
            return self.node.drop("references", e.reason, e.detail)

    def _fresh_refs(self, tick: int, t: float) -> References | None:
        """Realtime: the newest references if fresh, held to second order from the state they
        answered to this state's robot time `t` (`References.advanced`: the planner answers an
        earlier state, or every `planner_hz`), else None (the planner is stuck or gone; no
        command is sent and the gateway's watchdog takes over). Waits up to one reference age for
        fresh ones (the state and its references leave the sim and the planner at about the same
        time); during the sim's lockstep warm-up, up to command_timeout_s (the planner's first
        answers can be slow, and the sim waits for each of these ticks)."""
        wait_s = (
            self.stack.command_timeout_s if tick < self.stack.realtime_warmup_ticks else self.max_ref_age_s
        )
        deadline = time.monotonic() + wait_s
        while True:
            if self.spin:
                self._poll_refs()
            with self.cond:
                if time.monotonic() - self.latest_refs_at <= self.max_ref_age_s:
                    self.refs_age_s = t - self.latest_refs_t
                    return self.latest_refs.advanced(self.refs_age_s)
                if self.stop.is_set() or time.monotonic() > deadline:
                    return None
                if not self.spin:
                    self.cond.wait(0.001)

    def _refs_for(self, tick: int, t: float) -> References | None:
        """Lockstep: the references of this tick (waiting up to command_timeout_s). Realtime:
        `_fresh_refs`."""
        if self.stack.mode == RunMode.REALTIME:
            return self._fresh_refs(tick, t)
        with self.cond:
            deadline = time.monotonic() + self.stack.command_timeout_s
            while True:
                r = self.refs.pop(tick, None)
                for old in [k for k in self.refs if k < tick]:
                    del self.refs[old]
                if r is not None or self.stop.is_set() or time.monotonic() > deadline:
                    return r
                self.cond.wait(0.05)

    def run(self) -> int:
        lockstep = self.stack.mode == RunMode.LOCKSTEP
        while (got := self._next_state(lockstep)) is not None:
            msg, received_ns = got
            picked_ns = time.time_ns()
            self.refs_age_s = 0.0
            refs = self._refs_for(msg.tick, msg.header.t)
            if refs is None:
                if not self.stop.is_set():
                    log.warning("no references for tick %d; skipping", msg.tick)
                continue
            start_ns = time.time_ns()
            if self.follow_delay and msg.command_delay_s is not None:
                q = self.delay_quantum
                self.ctrl.set_command_delay(q * round(msg.command_delay_s / q))
            out = self.ctrl.compute(np.asarray(msg.q), np.asarray(msg.v), refs)
            t = msg.header.t
            self.p_cmd.put(t, tick=msg.tick, torque=out.torque.tolist(), ok=out.ok, fallback=out.fallback)
            self.p_diag.put(
                t,
                tick=msg.tick,
                status=out.status[:2000],
                ok=out.ok,
                fallback=out.fallback,
                iterations=out.iterations,
                dynamics_residual=out.dynamics_residual if math.isfinite(out.dynamics_residual) else None,
                timings_us=out.timings_us,
                pipeline_us={
                    "state_transit": (received_ns - msg.header.stamp_ns) / 1e3,
                    "hand_off": (picked_ns - received_ns) / 1e3,
                    "references": (start_ns - picked_ns) / 1e3,
                    "references_age": self.refs_age_s * 1e6,  # robot time they were held over
                },
                barriers=out.barriers.wire(),
                binding=out.binding,
                degraded=out.degraded,
                wrenches=out.wrenches.tolist(),
                zmp=out.zmp.tolist() if np.all(np.isfinite(out.zmp)) else [],
                task_errors={k: v.tolist() for k, v in out.task_errors.items()},
                rejected=dict(self.node.rejected),
            )
        return 0


def build(node: Node, stack: StackConfig, stop: threading.Event, _args) -> WbcService:
    return WbcService(node, stack, stop)
