"""The MuJoCo gateway: the simulator behind the same topics a hardware gateway implements.

Gateway contract (docs/gateway-contract.md has the full text):

- publishes `state` (RobotState) once per control period: q, v (Pinocchio convention), measured
  contact wrenches per foot (world frame, about the sole site), floor contacts on other bodies,
  tick and time, the actuation mode, and the command delay it measures (the median, over its
  last 250 commands, of the robot time from the state a command answered to the command acting);
- applies the latest valid `command` (TorqueCommand) whose tick answers the latest state,
  clipped to the torque limits; holds it between control ticks;
- watchdog: a command older than `stale_command_periods` control periods (realtime), no command
  within `command_timeout_s` (lockstep), an `estop`, or the liveliness token of the wbc, the
  planner (frozen references) or the safety monitor (no one could stop the robot any more)
  disappearing, or a monitor whose newest `safety/status` is about a state older than
  `monitor_max_lag_s` of robot time (hung or stalled: alive is not enough) switch the gateway
  to its SAFE STOP (`StackConfig.safe_stop`): `hold` (default;
  joint PD holding the posture at the fault, then a crouch, `safewbc.safety.safe_stop`) or
  `damping` (tau = -D q̇), reached through a `damping_ramp_s` torque ramp (no spikes);
  `gateway/status` announces it; it stays there until a `gateway/rearm` message
  (accepted only with the wbc alive, no e-stop latched and, in realtime, a fresh command);
- publishes `gateway/status` at 10 Hz and on every mode change, and lifecycle `events`
  (`done` with the loop-timing statistics when the run ends).
"""

from __future__ import annotations

import logging
import statistics
import threading
import time
from collections import deque

import numpy as np

from safewbc.experiments import RunSetup
from safewbc.experiments.walk import WalkConfig
from safewbc.gateway import BACKENDS, GatewayBackend, RobotSilent
from safewbc.physics import fall_reason, weight
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.runtime.histogram import LogHistogram
from safewbc.runtime.stack import StackConfig
from safewbc.runtime.transport import Node
from safewbc.runtime.wire import WireError, decode_gait
from safewbc.safety.balance_stop import BalanceStop
from safewbc.safety.safe_stop import StopKind, make_safe_stop
from schemas import ActuationMode, LoopReport, RunMode

log = logging.getLogger("safewbc.sim")
PEERS = ("wbc", "planner", "safety_monitor")
MAX_LATE_TICKS_LISTED = 2000  # the `done` event names the late ticks, up to this many
DELAY_WINDOW = 250  # commands the published command delay is the median of (0.5 s at 500 Hz)


class Gateway:
    """The gateway core: topics, watchdog, safe stop, e-stop latch, re-arm, clipping (module doc),
    driving one robot backend (`safewbc.gateway`: MuJoCo today) one physics step at a time."""

    def __init__(self, node: Node, stack: StackConfig, stop: threading.Event, backend=None):
        """`backend`: a `GatewayBackend` at the standing pose (default: `StackConfig.gateway`'s)."""
        self.node, self.stack, self.stop = node, stack, stop
        self.cfg = stack.run_config()
        self.desc = load_description(self.cfg.robot)
        self.robot = RobotModel(self.desc)
        self.q0 = self.robot.standing_configuration()
        self.backend: GatewayBackend = backend or BACKENDS[stack.gateway](
            stack, self.cfg, self.desc, self.robot
        )
        self.limit = self.robot.torque_limit
        self.period = 1.0 / self.cfg.control_hz
        self.steps_per_tick = int(round(self.period / self.backend.step_s))
        if self.steps_per_tick < 1 or abs(self.steps_per_tick * self.backend.step_s - self.period) > 1e-9:
            raise ValueError(
                f"the backend steps {self.backend.step_s} s: not a whole part of the control period "
                f"{self.period} s"
            )
        self.stale_s = stack.stale_command_periods * self.period  # realtime watchdog
        self.mode = ActuationMode.TORQUE
        self.reason = "start"
        # its own model: the stop's gravity compensation updates it while the loop uses self.robot
        self.safe_stop = make_safe_stop(RobotModel(self.desc), stack.safe_stop, stack.damping_ramp_s)
        self.stop_mode = ActuationMode(str(self.safe_stop.kind))  # hold or damping
        # a walking robot's hold stop begins with a balance stop (finish the step, stand)
        self.balance = None
        if self.safe_stop.kind == StopKind.HOLD and isinstance(self.cfg, WalkConfig):
            self.balance = BalanceStop(self.cfg, self.desc, RunSetup.of(self.cfg).specs)
            self.balance.warm_up(self.q0)
        self.balancing = False
        self.stop_pd = None  # the safe stop's PD law this step (`_stop_torque`)
        self.gait_msg = None  # the planner's latest step in progress (TaskReferences.gait), decoded at a stop
        self.loaded_force = self.cfg.touchdown_force_ratio * weight(self.robot.mass) if self.balance else 0.0
        self.joint_q = self.robot.joint_q_indices(self.desc.actuated_joints)
        self.torque = np.zeros(self.robot.nu)
        self.cond = threading.Condition()
        self.commands: dict[int, tuple[np.ndarray, float]] = {}
        self.latest_cmd: tuple[int, np.ndarray, float] | None = None
        self.alive: dict[str, bool] = {}
        self.monitor_sees: set[str] = set()  # services the monitor's newest status says it sees
        self.estop_reason: str | None = None
        self.rearm_requested = False
        self.clear_estop_requested = False
        self.late = 0
        self.realtime_ticks = 0  # ticks run on the wall clock (after the lockstep warm-up)
        self.applied = 0
        self.leg_contacts = 0
        # fixed-size histograms, not per-tick lists: memory does not grow with the run
        self.latency_s = LogHistogram()  # state sent -> its command here
        self.command_transit_s = LogHistogram()  # command stamp (wbc) -> here; one host's clock
        self.late_ticks: list[int] = []
        self.state_sent_at: dict[int, float] = {}
        # the command delay: robot time of each state sent, the delays of the last commands when
        # they first acted, their median (published with every state), all of them (the report)
        self._state_time: dict[int, float] = {}
        self._acted = -1  # tick of the newest command that acted
        self._delays: deque[float] = deque(maxlen=DELAY_WINDOW)
        self.command_delay_s: float | None = None
        self.delay_s = LogHistogram()
        self.p_state = node.publisher("state")
        self.p_status = node.publisher("gateway/status")
        self.p_events = node.publisher("events")
        node.subscribe("command", self._on_command)
        if self.balance is not None:
            node.subscribe("references", self._on_references)
        node.subscribe("safety/estop", self._on_estop)
        self.monitor_t = 0.0  # robot time of the newest state the monitor says it checked
        node.subscribe("safety/status", self._on_safety_status)
        node.subscribe("gateway/rearm", self._on_rearm)
        node.watch_liveliness(self._on_liveliness)
        node.announce()

    # --- inputs (Zenoh threads) ------------------------------------------------------------
    def _on_command(self, msg, _raw) -> None:
        torque = np.asarray(msg.torque)
        if torque.shape != (self.robot.nu,):
            self.node.drop(
                "command", "wrong_schema", f"torque has {torque.size} entries, expected {self.robot.nu}"
            )
            return
        torque = np.clip(torque, -self.limit, self.limit)  # applied as is from here on
        now, now_ns = time.perf_counter(), time.time_ns()
        with self.cond:
            sent = self.state_sent_at.pop(msg.tick, None)
            if sent is not None and (
                self.stack.mode == RunMode.LOCKSTEP or msg.tick >= self.stack.realtime_warmup_ticks
            ):
                self.latency_s.add(now - sent)  # realtime: the wall-clock ticks only (not the warm-up)
                self.command_transit_s.add((now_ns - msg.header.stamp_ns) * 1e-9)
            for old in [k for k in self.state_sent_at if k < msg.tick]:
                del self.state_sent_at[old]  # states whose command never came (realtime skips)
            self.commands[msg.tick] = (torque, now)
            self.latest_cmd = (msg.tick, torque, now)
            self.cond.notify_all()

    def _on_references(self, msg, _raw) -> None:
        with self.cond:  # kept as received: only a stop needs it decoded (`_gait`)
            self.gait_msg = msg.gait

    def _gait(self):
        """Under the lock: the planner's last gait, checked against the robot; None without one
        (or when it does not fit: dropped and counted, and the stop starts from the contacts)."""
        try:
            return decode_gait(self.gait_msg, self.desc)
        except WireError as e:
            self.node.drop("references", e.reason, e.detail)
            return None

    def _on_estop(self, msg, _raw) -> None:
        with self.cond:
            self.estop_reason = msg.reason
            self.cond.notify_all()

    def _on_safety_status(self, msg, _raw) -> None:
        with self.cond:
            self.monitor_t = max(self.monitor_t, msg.header.t)
            self.monitor_sees = set(msg.peers_alive)
            self.cond.notify_all()

    def _watch_monitor(self) -> None:
        """Under the lock: the monitor must keep checking (alive is not enough). Realtime: the safe
        stop when its newest status is about a state older than `monitor_max_lag_s` of robot
        time (hung, stalled or silent). Lockstep: the simulation does not run more than half that
        ahead of the monitor (it waits for it, as for the wbc); a monitor that does not catch up
        within `command_timeout_s` is the same fault."""
        limit = self.stack.monitor_max_lag_s
        if self.stack.mode == RunMode.LOCKSTEP:
            limit /= 2
            deadline = time.monotonic() + self.stack.command_timeout_s
            while self.backend.time - self.monitor_t > limit and time.monotonic() < deadline:
                if self.stop.is_set() or not self.alive.get("safety_monitor", False):
                    break  # a dead monitor is the liveliness path's fault, not a wait
                if self.mode == ActuationMode.TORQUE and self._stop_on_estop_or_lost_peer():
                    return
                self.cond.wait(0.01)
        lag = self.backend.time - self.monitor_t
        if self.mode == ActuationMode.TORQUE and lag > limit:
            self._enter_stop(f"safety monitor not keeping up: its newest checked state is {lag:.3f} s old")

    def _on_rearm(self, msg, _raw) -> None:
        with self.cond:
            self.rearm_requested = True
            self.clear_estop_requested = bool(msg.clear_estop)
            self.cond.notify_all()

    def _on_liveliness(self, service: str, alive: bool) -> None:
        with self.cond:
            self.alive[service] = alive
            self.cond.notify_all()

    def _lost_peer(self) -> str | None:
        for p in PEERS:
            if not self.alive.get(p, False):
                return f"{p} liveliness lost"
        return None

    def _stop_on_estop_or_lost_peer(self, check_peers: bool = True) -> bool:
        """Under the lock: enter the safe stop on an e-stop or (optionally) a lost peer; True if so."""
        if self.estop_reason is not None:
            self._enter_stop(f"e-stop: {self.estop_reason}")
            return True
        if check_peers and (lost := self._lost_peer()):
            self._enter_stop(lost)
            return True
        return False

    # --- mode --------------------------------------------------------------------------------
    def _enter_stop(self, reason: str) -> None:
        """Enter the configured safe stop (hold or damping), once; it lasts until a re-arm."""
        if self.mode != ActuationMode.TORQUE:
            return
        self.mode, self.reason = self.stop_mode, reason
        q, v = self.backend.state()
        wrenches, _ = self.backend.foot_contacts()
        gait = self._gait() if self.balance is not None else None
        if self._stepping(wrenches, gait):
            what = self.balance.begin(self.backend.time, q, v, wrenches, gait)
            self.balancing, self.reason = True, f"{reason}; balance stop: {what}"
        else:
            self.safe_stop.begin(self.backend.time, self.torque, q[self.joint_q])
        log.warning("SAFE STOP (%s) at t=%.3f s: %s", self.stop_mode, self.backend.time, self.reason)
        self._publish_status()

    def _stepping(self, wrenches: dict, gait) -> bool:
        """Whether the hold stop must begin with the balance stop: the planner's last gait is a
        walking phase (the start's CoM shift, single or double support, its own stand: a held
        posture with the CoM moving falls, `tests/test_safe_stop.py`), or (no gait known) fewer
        than two feet carry load."""
        if self.balance is None:
            return False
        if gait is not None:
            return gait.phase in ("start", "ss", "ds", "stand")
        return sum(float(w[2]) > self.loaded_force for w in wrenches.values()) < 2

    def _stop_torque(self, sub: int) -> np.ndarray:
        """The safe stop's torque for this physics step: the balance stop's (once per control
        period, held between) until it is done or fails, then the hold's, whose PD law goes to the
        backend with it (`self.stop_pd`: drives with PD loops of their own run it)."""
        self.stop_pd = None
        if self.balancing and sub != 0:
            return self.torque  # one balance solve per control period, held between
        q, v = self.backend.state()
        if self.balancing:
            t = self.backend.time
            wrenches, _ = self.backend.foot_contacts()
            tau = self.balance.torque(t, q, v, wrenches)
            if tau is not None and not self.balance.done(t):
                return np.clip(tau, -self.limit, self.limit)
            with self.cond:
                self.balancing = False
                why = self.balance.failed or "standing at rest"
                self.reason = f"{self.reason}; holding ({why})"
                self.safe_stop.begin(t, self.torque, q[self.joint_q], crouch=False)
                log.warning("balance stop ends at t=%.3f s: %s", t, why)
                self._publish_status()
        t = self.backend.time
        self.stop_pd = self.safe_stop.drive_pd(t, q[self.joint_q])
        return self.safe_stop.torque(t, q, q[self.joint_q], v[self.robot.actuated_v_index])

    def _check_rearm(self) -> None:
        """Under the lock: leave the safe stop on a re-arm request only if the wbc is alive, no e-stop
        is latched and (realtime) its newest command is fresh; a refusal is announced."""
        if not self.rearm_requested:
            return
        self.rearm_requested = False
        if self.mode == ActuationMode.TORQUE:
            return
        if self.estop_reason is not None and self.clear_estop_requested:
            log.warning(
                "e-stop cleared by the operator at t=%.3f s: %s", self.backend.time, self.estop_reason
            )
            self.estop_reason = None
        self.clear_estop_requested = False
        refused = None
        if not self.alive.get("wbc"):
            refused = "wbc not alive"
        elif self.estop_reason is not None:
            refused = f"e-stop latched ({self.estop_reason})"
        elif self.backend.time - self.monitor_t > self.stack.monitor_max_lag_s:
            refused = "the safety monitor is not keeping up"  # (lockstep: it was waited for already)
        elif self.stack.mode == RunMode.REALTIME and (
            self.latest_cmd is None or time.perf_counter() - self.latest_cmd[2] > self.stale_s
        ):
            refused = "no fresh command from the wbc"
        if refused:
            self.reason = f"re-arm refused: {refused}"
            log.warning("re-arm refused at t=%.3f s: %s", self.backend.time, refused)
        else:
            self.mode, self.reason, self.balancing = ActuationMode.TORQUE, "re-armed", False
            log.info("re-armed at t=%.3f s", self.backend.time)
        self._publish_status()

    def _publish_status(self) -> None:
        self.p_status.put(
            self.backend.time,
            mode=self.mode,
            reason=self.reason[:2000],  # part of it may come from outside (an e-stop reason)
            late_commands=self.late,
            commands_applied=self.applied,
            rejected=dict(self.node.rejected),
        )

    # --- loop ------------------------------------------------------------------------------
    def wait_for_peers(self) -> bool:
        """Before the first tick: every peer alive here, and the monitor's status says it sees
        every service too (a peer reaches it over its own link, which may come up later than
        ours: the log must hold every tick from the first)."""
        deadline = time.monotonic() + self.stack.start_timeout_s
        everyone = {"sim", "wbc", "planner"}
        with self.cond:
            while not (all(self.alive.get(p) for p in PEERS) and everyone <= self.monitor_sees):
                if self.stop.is_set() or time.monotonic() > deadline:
                    missing = [p for p in PEERS if not self.alive.get(p)]
                    unseen = sorted(everyone - self.monitor_sees)
                    log.error(
                        "after %.0f s: peers not alive %s; not seen by the monitor %s",
                        self.stack.start_timeout_s,
                        missing,
                        unseen,
                    )
                    return False
                self.cond.wait(0.05)
        return True

    def _publish_state(self, tick: int) -> tuple[int, np.ndarray]:
        """Publish the state of `tick`; returns (floor contacts on non-foot bodies, q)."""
        q, v = self.backend.state()
        wrenches, others = self.backend.foot_contacts()
        with self.cond:
            self.state_sent_at[tick] = time.perf_counter()
        self._state_time[tick] = self.backend.time
        self.p_state.put(
            self.backend.time,
            tick=tick,
            q=q.tolist(),
            v=v.tolist(),
            wrenches={k: w.tolist() for k, w in wrenches.items()},
            other_contacts=others,
            leg_contacts=self.leg_contacts,
            mode=self.mode,
            estimated=list(self.backend.estimated),
            command_delay_s=self.command_delay_s,
        )
        return others, q

    def _acts(self, tick: int) -> None:
        """The command answering the state of `tick` acts from this physics step on: its delay
        is the robot time since that state, plus what the backend adds after `step`."""
        if tick <= self._acted:
            return
        self._acted = tick
        sent = self._state_time.pop(tick, None)
        for old in [k for k in self._state_time if k < tick]:
            del self._state_time[old]
        if sent is None:
            return
        delay = max(0.0, self.backend.time - sent) + self.backend.added_command_delay_s
        self._delays.append(delay)
        self.delay_s.add(delay)
        self.command_delay_s = float(statistics.median(self._delays))  # np.median's value, 1/5 the cost

    def _wait_command_lockstep(self, tick: int) -> np.ndarray | None:
        deadline = time.monotonic() + self.stack.command_timeout_s
        with self.cond:
            while True:
                if tick in self.commands:
                    torque, _ = self.commands.pop(tick)
                    for old in [k for k in self.commands if k < tick]:
                        del self.commands[old]
                    return torque
                if self.stop.is_set() or self._stop_on_estop_or_lost_peer():
                    return None
                if time.monotonic() > deadline:
                    self._enter_stop(f"no command for tick {tick} within {self.stack.command_timeout_s} s")
                    return None
                self.cond.wait(0.05)

    def run(self) -> int:
        if not self.wait_for_peers():
            self.p_events.put(0.0, service="sim", event="error", detail="peers not alive")
            return 1
        self.p_events.put(0.0, service="sim", event="ready", detail="")
        cfg = self.cfg
        n_ticks = int(round(cfg.duration * cfg.control_hz))
        base0 = float(self.q0[2])
        realtime = self.stack.mode == RunMode.REALTIME
        wall0 = time.perf_counter()
        status_every = max(1, int(round(cfg.control_hz / 10)))
        end_reason = "duration reached"
        fall = lost = None
        for tick in range(n_ticks):
            if self.stop.is_set():
                end_reason = "stopped"
                break
            others, q = self._publish_state(tick)
            if (fall := fall_reason(others, float(q[2]), base0)) is not None:
                end_reason = "fell"
                log.warning("fell at t=%.3f s: %s", self.backend.time, fall)
                break
            with self.cond:
                self._check_rearm()
                self._stop_on_estop_or_lost_peer(check_peers=False)
                self._watch_monitor()
            warmup = realtime and tick < self.stack.realtime_warmup_ticks
            if self.mode == ActuationMode.TORQUE and (not realtime or warmup):
                # realtime starts with a few lockstep ticks (the wbc's first solves set up the
                # solver and warm its caches); the wall clock and the watchdog start after them
                cmd = self._wait_command_lockstep(tick)
                if warmup:
                    wall0 = time.perf_counter() - (tick + 1) * self.period
                if cmd is not None:
                    self.torque = cmd
                    self.applied += 1
                    self._acts(tick)
            if realtime and not warmup and self.backend.paced_by_robot:
                self._await_command(tick)
            for sub in range(self.steps_per_tick):
                if realtime and not warmup:
                    target = wall0 + (tick * self.steps_per_tick + sub) * self.backend.step_s
                    if not self.backend.paced_by_robot and (d := target - time.perf_counter()) > 0:
                        # one sleep per physics step (never spin: a spinning loop holds the GIL
                        # and delays the Zenoh thread that delivers the commands)
                        time.sleep(d)
                    self._realtime_command(tick, sub)
                stopped = self.mode != ActuationMode.TORQUE
                if stopped:
                    self.torque = self._stop_torque(sub)
                try:
                    self.backend.step(self.torque, self.stop_pd if stopped else None)
                except RobotSilent as e:
                    end_reason, lost = "robot lost", str(e)
                    log.error("robot lost at t=%.3f s: %s", self.backend.time, e)
                    break
                self.leg_contacts += self.backend.leg_contacts()
            if lost:
                break
            if tick % status_every == 0:
                self._publish_status()
        self._park(end_reason)
        self._publish_status()
        stats = self.timing_stats(n_ticks)
        stats["end"] = end_reason
        stats["fall_reason"] = fall or lost
        stats.update(self.backend.report())
        stats["leg_collisions"] = self.leg_contacts
        report = LoopReport(**stats)
        self.p_events.put(self.backend.time, service="sim", event="done", detail=end_reason, data=report)
        log.info("done: %s", stats)
        return 0

    def _park(self, end_reason: str) -> None:
        """The run is over: the robot is left with a stop command its drives keep (`backend.park`;
        a simulation ignores it). In a stop already: the stop's command now. Otherwise the
        configured stop at full gain holding the posture it has now, without a crouch (hold:
        PD + gravity; damping) — and damping after a fall (a fallen robot is not held up)."""
        q, v = self.backend.state()
        qj, vj, t = q[self.joint_q], v[self.robot.actuated_v_index], self.backend.time
        stop = self.safe_stop
        if end_reason == "fell":
            stop = make_safe_stop(RobotModel(self.desc), StopKind.DAMPING, self.stack.damping_ramp_s)
        if end_reason == "fell" or self.mode == ActuationMode.TORQUE or self.balancing:
            stop.begin(t - stop.ramp_s, self.torque, qj, crouch=False)  # fully ramped in at t
        self.backend.park(stop.torque(t, q, qj, vj), stop.drive_pd(t, qj))
        log.info("run over (%s): robot left in %s at t=%.3f s", end_reason, stop.kind, t)

    def _await_command(self, tick: int) -> None:
        """Realtime, a robot that paces the loop: its next state comes one period after this one
        whatever the gateway does, so the command for this tick is awaited until
        `command_wait_fraction` of the period after the state went out (then the newest command
        is sent, and the tick counts late if it was not this one)."""
        with self.cond:
            sent = self.state_sent_at.get(tick)
            if sent is None:
                return
            deadline = sent + self.stack.command_wait_fraction * self.period
            while tick not in self.commands and not self.stop.is_set() and self.mode == ActuationMode.TORQUE:
                if (left := deadline - time.perf_counter()) <= 0:
                    return
                self.cond.wait(left)

    def _realtime_command(self, tick: int, sub: int) -> None:
        """Realtime: watchdog on the newest command's age (a stale command is never applied),
        then apply it; count the tick late if the command answering its state had not arrived by
        the last physics step of its control period (the step before the next state)."""
        with self.cond:
            if self.mode != ActuationMode.TORQUE or self._stop_on_estop_or_lost_peer():
                return
            latest, now = self.latest_cmd, time.perf_counter()
            if latest is None:
                sent0 = self.state_sent_at.get(0)
                if sent0 is not None and now - sent0 > max(self.stale_s, 0.5):
                    self._enter_stop("no command received")
                    return
            elif now - latest[2] > self.stale_s and tick > 0:
                self._enter_stop(f"stale command ({(now - latest[2]) * 1e3:.1f} ms old)")
                return
            else:
                self.torque = latest[1]
                self._acts(latest[0])
            if sub == self.steps_per_tick - 1:
                self.realtime_ticks += 1
                if tick not in self.commands:
                    self.late += 1
                    if len(self.late_ticks) < MAX_LATE_TICKS_LISTED:
                        self.late_ticks.append(tick)
                self.commands.clear()
                self.applied += latest is not None

    def timing_stats(self, n_ticks: int) -> dict:
        lat, transit = self.latency_s, self.command_transit_s
        out = {
            "mode": self.stack.mode,
            "ticks": n_ticks,
            "commands_applied": self.applied,
            "late_commands": self.late,
            "realtime_ticks": self.realtime_ticks,
            "late_share": self.late / self.realtime_ticks if self.realtime_ticks else None,
            "rejected": dict(self.node.rejected),
        }
        if lat.count:
            out["state_to_command_us"] = {
                "median": lat.quantile(0.5) * 1e6,
                "p99": lat.quantile(0.99) * 1e6,
                "max": lat.max * 1e6,
            }
            out["command_transit_us"] = {
                "median": transit.quantile(0.5) * 1e6,
                "p99": transit.quantile(0.99) * 1e6,
            }
        if self.delay_s.count:
            d = self.delay_s
            out["command_delay_us"] = {
                "median": d.quantile(0.5) * 1e6,
                "p99": d.quantile(0.99) * 1e6,
                "max": d.max * 1e6,
            }
        out["late_ticks"] = self.late_ticks
        return out


def build(node: Node, stack: StackConfig, stop: threading.Event, _args) -> Gateway:
    return Gateway(node, stack, stop)
