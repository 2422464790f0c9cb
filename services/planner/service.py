"""The planner service: task references and the contact schedule, one message per state.

It answers the state of tick k with the references for that state's time (and, for walking,
from the measured state). Realtime: the newest state, at most `planner_hz` times a second of
robot time if set (the wbc holds the newest references in between). The planners live in
`safewbc.experiments`.
"""

from __future__ import annotations

import logging
import math
import queue
import threading

import numpy as np

from safewbc.experiments import RunSetup, make_planner
from safewbc.runtime.stack import StackConfig
from safewbc.runtime.transport import Node
from safewbc.runtime.wire import StateChecker, WireError, references_fields
from schemas import RunMode

log = logging.getLogger("safewbc.planner")


class PlannerService:
    def __init__(self, node: Node, stack: StackConfig, stop: threading.Event):
        self.node, self.stack, self.stop = node, stack, stop
        cfg = stack.run_config()
        setup = RunSetup.of(cfg)
        self.robot = setup.robot
        self.planner = make_planner(cfg, self.robot)
        self.check_state = StateChecker(setup.desc, self.robot.nq, self.robot.nv)
        self.states: queue.Queue = queue.Queue()
        self.next_t = -math.inf  # realtime with `planner_hz`: robot time of the next state to answer
        self.p_refs = node.publisher("references")
        node.subscribe("state", self._on_state)
        if self.planner.accepts_velocity_commands:
            node.subscribe("cmd_vel", self._on_cmd_vel)
        node.stop_when_run_ends(stop)
        node.announce()

    def _on_state(self, msg, _raw) -> None:
        try:
            self.check_state(msg)
        except WireError as e:
            self.node.drop("state", e.reason, e.detail)
            return
        self.states.put(msg)

    def _on_cmd_vel(self, msg, _raw) -> None:
        """Velocity command from a joystick or a higher-level planner (schema-validated already)."""
        reason = self.planner.set_velocity(msg.vx, msg.vy, msg.yaw_rate)
        if reason is not None:
            self.node.drop("cmd_vel", "out_of_range", reason)
        else:
            log.info("velocity command: vx %.3f vy %.3f yaw %.3f", msg.vx, msg.vy, msg.yaw_rate)
            st = self.node.stats
            st["cmd_vel_accepted"] = st.get("cmd_vel_accepted", 0) + 1
            st["cmd_vel_in_force"] = [float(x) for x in self.planner.vel_cmd]

    def run(self) -> int:
        while not self.stop.is_set():
            try:
                msg = self.states.get(timeout=0.1)
            except queue.Empty:
                continue
            if self.stack.mode == RunMode.REALTIME:
                while not self.states.empty():
                    msg = self.states.get_nowait()
                if msg.header.t < self.next_t:
                    continue  # `planner_hz`: not yet (the wbc holds the newest references)
                # (the warm-up is lockstep: each of its states is answered, robot time waits for it)
                if self.stack.planner_hz is not None and msg.tick >= self.stack.realtime_warmup_ticks:
                    self.next_t = msg.header.t + 1.0 / self.stack.planner_hz - 1e-9
            n_td = len(self.planner.touchdowns)
            try:
                refs = self.planner.references(
                    msg.header.t,
                    np.asarray(msg.q),
                    np.asarray(msg.v),
                    {k: np.asarray(w) for k, w in msg.wrenches.items()},
                )
            except Exception as e:  # no single state may stop the planner: counted, logged, skipped
                log.exception("planner failed on the state of tick %d", msg.tick)
                self.node.drop("state", "planner_error", f"tick {msg.tick}: {type(e).__name__}: {e}")
                continue
            tds = self.planner.touchdowns
            touchdown = tds[-1][2] if len(tds) > n_td else None
            self.p_refs.put(
                msg.header.t, tick=msg.tick, **references_fields(refs, touchdown, self.planner.gait_state())
            )
        return 0


def build(node: Node, stack: StackConfig, stop: threading.Event, _args) -> PlannerService:
    return PlannerService(node, stack, stop)
