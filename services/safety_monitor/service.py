"""The safety monitor: judges safety from what the robot measures, and logs the wire to MCAP.

Independent of the controller's beliefs and code (`safewbc.safety.state_checks`): barrier
values h come from the measured state through MuJoCo's kinematics (`safety.measured_barriers`,
not the controller's Pinocchio barriers); the ZMP, per-foot CoP and friction from the measured
contact wrenches against the support polygon of the loaded feet; torque limits from the commands
actually sent. It publishes
`safety/status` at a steady rate and `safety/estop` when a violation persists longer than
`estop_after_ms` of robot time. Every sample under `safewbc/<robot>/**` is written to the MCAP log
(raw bytes), invalid ones to the `_rejected` channel, liveliness changes as `events`; every
service's log records (`log`) also as `foxglove.Log` on `viz/log`, beside the robot's `viz/*`.

Samples wait in Zenoh's ring buffer and the main loop drains them `drain_hz` times a second, one
batch of what waits per drain (no Python thread wakes per sample: at 500 Hz four messages arrive
per control tick); the e-stop latency grows by at most one drain period. A full ring drops its
oldest samples rather than blocking the control loop's publishers; the gaps are counted
(`missing_from_log`). In realtime a monitor that fell behind (a batch of more than
`shed_after_ms` of states) checks that batch at `shed_spacing_ms` and its newest state
(`CheckShedding`), logging every state all the same, so its status is about the present.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time

from foxglove.messages import FrameTransforms, JointStates, Log, SceneUpdate

from safewbc.runtime.mcap_log import STICKY_TOPICS, McapLogger
from safewbc.runtime.realtime import release_free_heap
from safewbc.runtime.service import loop_cpu_s, memory_account
from safewbc.runtime.stack import StackConfig
from safewbc.runtime.transport import Node
from safewbc.runtime.wire import WireError
from safewbc.safety.check_shedding import CheckShedding
from safewbc.safety.state_checks import SafetyChecker
from safewbc.viz.foxglove_frames import RobotFrames, log_entry, overlay_of
from schemas import MonitorAccount, RunMode
from schemas.topics import key, topic_of_key

log = logging.getLogger("safewbc.safety_monitor")


def _finite_or_none(x):
    return None if x is None or not math.isfinite(x) else float(x)


PER_TICK = {"state", "command", "references", "diagnostics"}  # their first sample is seq 0
HEAP_TRIM_PERIOD_S = 5.0  # how often the monitor returns the heap's free pages to the OS


class MonitorService:
    CONSUMED = {"state", "command", "events", "log"}  # validated in full here; the rest is logged

    def __init__(self, node: Node, stack: StackConfig, stop: threading.Event):
        self.node, self.stack, self.stop = node, stack, stop
        self.checker = SafetyChecker(stack)
        self.frames = RobotFrames(self.checker.model)
        self.logger = McapLogger(
            stack.mcap_path,
            stack.robot,
            stack.monitor.mcap_chunk_bytes,
            rotate_bytes=stack.monitor.mcap_rotate_bytes,
            viz_channels={
                "viz/transforms": FrameTransforms,
                "viz/joints": JointStates,
                "viz/scene": SceneUpdate,
                "viz/safety": SceneUpdate,
                "viz/log": Log,
            },
            sticky_topics=(*STICKY_TOPICS, "viz/scene"),  # the robot's geometry starts every file
        )
        self.t = 0.0
        if stack.mode == RunMode.LOCKSTEP:  # log time = robot time from the start: real-speed playback
            t0_ns = time.time_ns()
            self.logger.clock = lambda: t0_ns + int(round(self.t * 1e9))
        self.next_viz_t = 0.0
        if stack.monitor.viz_hz > 0:
            self.logger.write_viz("viz/scene", self.frames.scene(stack.robot))
        self.logger.metadata("stack", {"json": json.dumps(stack.model_dump(mode="json"))})
        self.p_status = node.publisher("safety/status")
        self.p_estop = node.publisher("safety/estop")
        self.p_events = node.publisher("events")
        self.estopped = False
        mon = stack.monitor
        self.limits = {
            "barrier": -mon.barrier_tolerance,
            "zmp_margin": -mon.zmp_tolerance,
            "friction_margin": -mon.friction_tolerance,
        }
        self.last_logged_seq: dict[tuple[str, str], int] = {}
        self.missing = 0
        self.trim_max_ms = 0.0  # the longest release_free_heap() call, reported at the stop
        # every sample waits in Zenoh's ring until the loop drains it: no thread wakes per sample
        # (at 500 Hz four messages arrive per tick), and the loop below processes them in batches
        self.peers: set[str] = set()  # liveliness tokens seen (Zenoh's thread adds, the loop reads)
        self.inbox_capacity = stack.monitor_inbox()
        self.inbox = node.inbox(key(stack.robot, "**"), self.inbox_capacity)
        self.state_key = key(stack.robot, "state")
        # realtime: a monitor that fell behind sheds checks of the past; lockstep: every state is
        # checked (the gateway waits for the monitor, and the verdicts stay deterministic)
        mon = stack.monitor
        shed_after = max(1, math.ceil(mon.shed_after_ms * 1e-3 * self.checker.control_hz))
        self.shedding = CheckShedding(
            shed_after if stack.mode == RunMode.REALTIME else None, mon.shed_spacing_ms * 1e-3
        )
        node.watch_liveliness(self._on_liveliness)
        # the run configuration goes into the log first, so `safewbc report` needs nothing else
        node.publisher("config").put(
            0.0, scenario=stack.scenario, mode=stack.mode, config=stack.model_dump(mode="json")
        )
        self.p_events.put(
            0.0, service="safety_monitor", event="ready", detail=f"logging to {stack.mcap_path}"
        )
        node.announce()

    def _on_liveliness(self, service: str, alive: bool) -> None:
        log.info("liveliness: %s %s", service, "alive" if alive else "GONE")
        (self.peers.add if alive else self.peers.discard)(service)
        if not alive:
            self.p_events.put(self.t, service=service, event="stop", detail="liveliness token disappeared")

    def _on_sample(self, key_expr: str, raw: bytes, to_log: list) -> None:
        """Check one sample (the consumed topics) and append what the log must get to `to_log`."""
        topic = topic_of_key(self.stack.robot, key_expr)
        if topic is None:
            self.node.drop(key_expr, "wrong_schema", "unknown topic")
            to_log.append((key_expr, None, raw, "unknown topic"))
            return
        if topic.name not in self.CONSUMED:
            to_log.append((key_expr, topic.name, raw, None))  # header checked when logged
            return
        msg, reason, detail = self.node.check(topic.name, topic.model, raw, check_order=True)
        if msg is not None and topic.name == "state":
            try:
                self.checker.check_state(msg)
            except WireError as e:
                msg, reason, detail = None, e.reason, e.detail
        if msg is None:
            self.node.drop(topic.name, reason, detail)
            to_log.append((key_expr, None, raw, f"{reason}: {detail}"))
            if key_expr == self.state_key:
                self.shedding.skip()
            return
        to_log.append((key_expr, topic.name, raw, msg.header))
        if topic.name == "state":
            self.t = msg.header.t
            if not self.shedding.wants(self.t):
                return  # behind: this state is logged, not checked (CheckShedding)
            estop = self.checker.on_state(msg)
            if self.stack.monitor.viz_hz > 0 and self.t >= self.next_viz_t:
                self.next_viz_t = self.t + 1.0 / self.stack.monitor.viz_hz - 1e-9
                self.logger.write_viz("viz/transforms", self.frames.transforms(self.checker.data, self.t))
                self.logger.write_viz("viz/joints", self.frames.joint_states(self.checker.data, self.t))
                self.logger.write_viz("viz/safety", overlay_of(self.checker, self.stack.robot, self.t))
            if estop and not self.estopped:
                self.estopped = True
                reason = "; ".join(self.checker.status["violations"])
                log.error("E-STOP at t=%.3f s: %s", self.t, reason)
                self.p_estop.put(self.t, reason=reason[:500])
        elif topic.name == "command":
            self.checker.on_command(msg.torque)
        elif topic.name == "log":
            self.logger.write_viz("viz/log", log_entry(msg))
        elif topic.name == "events" and msg.service == "sim" and msg.event == "done":
            # the run is over: keep logging the others' stop events for a moment, then close
            threading.Timer(1.0, self.stop.set).start()

    def _write_log(self, key_expr: str, topic: str | None, raw: bytes, checked) -> None:
        """Log one sample of the batch: `checked` is its header (consumed topics), None (pass-through
        topics: logged after a light check, JSON with a valid header, their consumers validate them
        fully) or the reason it was refused (topic None)."""
        if topic is None:
            self.logger.write_rejected(key_expr, raw, checked)
            return
        if checked is None:
            checked, why = self.node.check_header(raw)
            if checked is None:
                self.logger.write_rejected(key_expr, raw, why)
                self.node.drop(topic, *why.split(": ", 1))
                return
        self._log(key_expr, topic, raw, checked)

    def _log(self, key_expr: str, topic: str, raw: bytes, h) -> None:
        """Write a sample to the MCAP log; a gap in a sender's sequence numbers means samples
        that never reached the log (the inbox overflowed): counted, never hidden."""
        k = (key_expr, h.source)
        last = self.last_logged_seq.get(k)
        if last is None and topic in PER_TICK:
            last = -1  # per-tick streams start at seq 0 after the gateway saw the monitor see everyone
        if last is not None and h.seq > last + 1:
            if self.missing == 0:
                log.warning(
                    "samples missing from the log: %s from %s seq %d after %d",
                    key_expr,
                    h.source,
                    h.seq,
                    last,
                )
            self.missing += h.seq - last - 1
        self.last_logged_seq[k] = h.seq
        self.logger.write(key_expr, raw, h.stamp_ns, h.seq)

    def _publish_status(self) -> None:
        st = self.checker.status  # the loop is single-threaded: nothing changes it meanwhile
        age = (
            None
            if self.checker.last_state_wall is None
            else (time.monotonic() - self.checker.last_state_wall) * 1e3
        )
        self.p_status.put(
            self.t,
            ok=st["ok"],
            violations=st["violations"],
            barriers={k: v for k, v in st["barriers"].items() if math.isfinite(v)},
            zmp_margin=_finite_or_none(st["zmp_margin"]),
            zmp_enforced=self.checker.zmp_enforced,
            cop_margins={k: v for k, v in st["cop_margins"].items() if math.isfinite(v)},
            friction_margin=_finite_or_none(st["friction_margin"]),
            torque_ratio=_finite_or_none(st["torque_ratio"]),
            last_state_age_ms=age,
            rejected=dict(self.node.rejected),
            states_shed=self.shedding.shed,
            log_error=None if self.logger.error is None else self.logger.error[:1000],
            peers_alive=sorted(self.peers),
            on_estimates=st.get("on_estimates", []),
            limits=self.limits,
        )

    def _drain(self, publish_status: bool = False) -> None:
        """What waits now, as one batch: the checks first (shed while behind, CheckShedding), then
        the status if due, then the log's writes. A monitor slower than the stream thus finishes
        each drain, and its status says what it found in the present before the log's work; a
        log that cannot keep up loses its oldest samples in the ring (counted), not the verdict."""
        batch = list(self.inbox.drain(self.inbox_capacity))
        self.shedding.start_batch(sum(1 for k, _ in batch if k == self.state_key))
        to_log: list = []
        for key_expr, raw in batch:
            self._on_sample(key_expr, raw, to_log)
        if publish_status:
            self._publish_status()
        for entry in to_log:
            self._write_log(*entry)

    def run(self) -> int:
        """Every 1/drain_hz: check and log what arrived; every 1/status_hz: publish the status."""
        mon = self.stack.monitor
        drain_period, status_period = 1.0 / mon.drain_hz, 1.0 / mon.status_hz
        next_status = time.monotonic()
        next_trim = next_status + HEAP_TRIM_PERIOD_S
        try:
            while not self.stop.is_set():
                t0 = time.monotonic()
                self._drain(publish_status=t0 >= next_status)
                if t0 >= next_status:
                    next_status = max(next_status + status_period, t0)
                if t0 >= next_trim:  # bounded resident memory over long runs (not in the drain)
                    t_trim = time.monotonic()
                    release_free_heap()
                    self.trim_max_ms = max(self.trim_max_ms, (time.monotonic() - t_trim) * 1e3)
                    next_trim = t0 + HEAP_TRIM_PERIOD_S
                self.stop.wait(max(0.0, drain_period - (time.monotonic() - t0)))
            self._drain()  # what arrived before the stop
            # the monitor's own account, into the log it is about to close (the stop event that
            # service_main publishes after this can no longer be logged)
            self.p_events.put(
                self.t,
                service="safety_monitor",
                event="stop",
                detail=(
                    f"{self.checker.checks} states checked, {self.shedding.shed} shed while behind, "
                    f"{self.missing} missing from the log"
                ),
                data=MonitorAccount(
                    states_checked=self.checker.checks,
                    states_shed=self.shedding.shed,
                    batches_shed=self.shedding.batches_shed,
                    missing_from_log=self.missing,
                    rejected=dict(self.node.rejected),
                    cpu_s=round(time.process_time(), 3),
                    loop_cpu_s=loop_cpu_s(self.node),
                    **memory_account(self.node.rss0_kb),
                ),
            )
            self._drain()  # Zenoh delivers a session's own samples to its subscribers synchronously
        finally:
            self.logger.close()
        log.info("log closed: %s (%d channels written)", self.stack.mcap_path, len(self.logger.counts))
        log.info("heap trims: longest %.2f ms", self.trim_max_ms)
        return 0


def build(node: Node, stack: StackConfig, stop: threading.Event, _args) -> MonitorService:
    return MonitorService(node, stack, stop)
