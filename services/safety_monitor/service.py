"""The safety monitor: judges safety from what the robot measures, and logs the wire to MCAP.

Independent of the controller's beliefs and code: barrier values h come from the measured state
through MuJoCo's kinematics (`safewbc.safety.measured_barriers`, not the controller's Pinocchio
barriers); the ZMP, per-foot CoP and friction from the measured contact wrenches against the
support polygon of the loaded feet; torque limits from the commands actually sent. It publishes
`safety/status` at a steady rate and `safety/estop` when a violation persists longer than
`estop_after_ms` of robot time. Every sample under `safewbc/<robot>/**` is written to the MCAP log
(raw bytes), invalid ones to the `_rejected` channel, liveliness changes as `events`.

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

import mujoco
import numpy as np
from foxglove.messages import FrameTransforms, JointStates, SceneUpdate

from safewbc.control.contacts import halfplanes, support_polygon
from safewbc.evaluation.metrics import measured_cop
from safewbc.experiments import RunSetup
from safewbc.physics import domain_of, loaded_feet, weight
from safewbc.robot.conventions import StateMap
from safewbc.robot.loader import build_mujoco
from safewbc.runtime.mcap_log import STICKY_TOPICS, McapLogger
from safewbc.runtime.realtime import release_free_heap
from safewbc.runtime.service import memory_account
from safewbc.runtime.stack import StackConfig
from safewbc.runtime.transport import Node
from safewbc.runtime.wire import StateChecker, WireError
from safewbc.safety.check_shedding import CheckShedding
from safewbc.safety.measured_barriers import MeasuredBarriers
from safewbc.sim.mujoco_sim import load_state
from safewbc.viz.foxglove_frames import RobotFrames, safety_overlay
from schemas import MonitorAccount, RunMode
from schemas.topics import key, topic_of_key

log = logging.getLogger("safewbc.safety_monitor")


# which checks read which field groups of the state: a gateway that estimates a group (a hardware
# gateway, `RobotState.estimated`) makes those checks judgements on estimates
CHECKS_OF_FIELDS = {
    "base_pose": ("barriers", "fall"),  # the monitor's kinematics place the robot by its base
    "base_velocity": (),  # no check reads velocities
    "wrenches": ("cop", "friction", "zmp"),
}


def checks_on_estimates(estimated) -> list[str]:
    """The monitor's checks whose inputs the gateway says are estimates."""
    return sorted({c for f in estimated for c in CHECKS_OF_FIELDS.get(f, ())})


class SafetyChecker:
    """Measured-state safety checks with persistence (robot time)."""

    def __init__(self, stack: StackConfig):
        cfg = stack.run_config()
        self.mon = stack.monitor
        setup = RunSetup.of(cfg)
        self.desc = setup.desc
        self.model = build_mujoco(self.desc, cfg.sim_dt)
        self.data = mujoco.MjData(self.model)
        self.map = StateMap(setup.robot.model, self.model, self.desc.actuated_joints)
        self.check_state = StateChecker(self.desc, setup.robot.nq, setup.robot.nv)
        self.specs = setup.specs
        self.measured = MeasuredBarriers.for_description(self.model, self.specs, self.desc)
        self.site = {
            c.name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, c.name)
            for c in self.desc.contacts
        }
        self.weight = weight(np.sum(self.model.body_mass))
        self.limit = np.abs(self.model.actuator_ctrlrange[:, 1])  # actuator order
        self.ctrl_index = self.map.ctrl_index_of_actuator
        self.limit_ctrl = self.limit[self.ctrl_index]  # torque limits in command order
        self.zmp_enforced = cfg.zmp_enforced
        self.control_hz = cfg.control_hz
        self.violation_since: float | None = None
        self.status: dict = {
            "ok": True,
            "violations": [],
            "barriers": {},
            "zmp_margin": None,
            "cop_margins": {},
            "friction_margin": None,
            "torque_ratio": None,
        }
        self.last_state_wall: float | None = None
        self.checks = 0
        self.view = (None, None, None, {})  # the last check's polygon, ZMP, its margin, loaded feet
        self._polygons: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def _margin(self, contacts: tuple[str, ...], poses, keys: list[np.ndarray], point: np.ndarray) -> float:
        """Signed distance of `point` to the support polygon of the loaded soles (> 0 inside); the
        polygon's half-planes are rebuilt only when a sole moved > 1 mm / 1 mrad (`keys`: each
        sole's position and x axis)."""
        pose_key = keys[0] if len(keys) == 1 else np.concatenate(keys)
        cached = self._polygons.get(contacts)
        if cached is None or np.abs(cached[0] - pose_key).max() > 1e-3:
            polygon = support_polygon(poses, [self.desc.contact(c).sole for c in contacts])
            A, b = halfplanes(polygon)
            cached = self._polygons[contacts] = (pose_key.copy(), A, b, polygon)
        return float((cached[2] - cached[1] @ point).min())

    def on_command(self, torque: list[float]) -> None:
        u = np.asarray(torque)
        if u.shape == self.ctrl_index.shape:
            self.status["torque_ratio"] = float(np.max(np.abs(u) / self.limit_ctrl))

    def on_state(self, msg) -> bool:
        """Evaluate one measured state (checked by `check_state` first); True when the e-stop
        condition is reached."""
        d = self.data
        load_state(self.model, d, self.map, np.asarray(msg.q), np.asarray(msg.v))
        self.status["on_estimates"] = checks_on_estimates(msg.estimated)
        self.last_state_wall = time.monotonic()
        self.checks += 1
        violations = []
        feet = {c: w for c, w in msg.wrenches.items() if c in self.site}
        loaded = loaded_feet(feet, self.weight)
        hs = self.measured.evaluate(d, tuple(loaded))
        domain = domain_of(loaded)
        for s in self.specs:
            if (
                s.enforce
                and domain in s.domains
                and s.name in hs
                and hs[s.name] < -self.mon.barrier_tolerance
            ):
                violations.append(f"barrier {s.name}: h = {hs[s.name]:.4f}")
        zmp_margin, cop_margins, fric, cop = None, {}, None, None
        if loaded:
            poses = [(d.site_xmat[self.site[c]].reshape(3, 3), d.site_xpos[self.site[c]]) for c in loaded]
            keys = [np.concatenate((p, R[:, 0])) for R, p in poses]
            wr = {c: np.asarray(msg.wrenches[c]) for c in loaded}
            cop = measured_cop(wr, {c: p for c, (_R, p) in zip(loaded, poses)})
            if cop is not None:
                zmp_margin = self._margin(tuple(loaded), poses, keys, cop)
                if zmp_margin < -self.mon.zmp_tolerance and self.zmp_enforced:
                    violations.append(f"ZMP outside support polygon by {-zmp_margin:.4f} m")
            fric = math.inf
            for c, (R, p), k in zip(loaded, poses, keys):
                w = wr[c]
                cop_c = measured_cop({c: w}, {c: p})
                if cop_c is not None:
                    cop_margins[c] = self._margin((c,), [(R, p)], [k], cop_c)
                fric = min(fric, self.desc.friction.mu - math.hypot(w[0], w[1]) / w[2])
            if fric < -self.mon.friction_tolerance:
                violations.append(f"friction cone exceeded (margin {fric:.3f})")
        tr = self.status.get("torque_ratio")
        if tr is not None and tr > 1.0 + 1e-6:
            violations.append(f"torque command beyond limits ({tr:.3f} x limit)")
        # what the Foxglove overlay draws (`safety_overlay`): the polygon, the ZMP, the forces
        polygon = self._polygons[tuple(loaded)][3] if loaded and cop is not None else None
        self.view = (polygon, cop, zmp_margin, {c: feet[c] for c in loaded})
        self.status.update(
            ok=not violations,
            violations=violations,
            barriers=hs,
            zmp_margin=zmp_margin,
            cop_margins=cop_margins,
            friction_margin=fric,
        )
        t = msg.header.t
        if violations:
            if self.violation_since is None:
                self.violation_since = t
            return (t - self.violation_since) * 1e3 >= self.mon.estop_after_ms
        self.violation_since = None
        return False


def _finite_or_none(x):
    return None if x is None or not math.isfinite(x) else float(x)


PER_TICK = {"state", "command", "references", "diagnostics"}  # their first sample is seq 0
HEAP_TRIM_PERIOD_S = 5.0  # how often the monitor returns the heap's free pages to the OS


class MonitorService:
    CONSUMED = {"state", "command", "events"}  # validated in full here; the rest is logged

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
                ch = self.checker
                polygon, zmp, margin, loaded = ch.view  # of this state: its kinematics are in ch.data
                forces = {c: (ch.data.site_xpos[ch.site[c]], w[:3]) for c, w in loaded.items()}
                com = ch.data.subtree_com[1]  # the floating base's subtree: the whole robot
                hs = ch.status["barriers"]
                planes = {
                    n: (p, e, hs[n])
                    for n, (p, e) in ch.measured.boundary_planes(ch.data, tuple(loaded)).items()
                    if n in hs
                }
                overlay = safety_overlay(self.stack.robot, self.t, com, polygon, zmp, margin, forces, planes)
                self.logger.write_viz("viz/safety", overlay)
            if estop and not self.estopped:
                self.estopped = True
                reason = "; ".join(self.checker.status["violations"])
                log.error("E-STOP at t=%.3f s: %s", self.t, reason)
                self.p_estop.put(self.t, reason=reason[:500])
        elif topic.name == "command":
            self.checker.on_command(msg.torque)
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
