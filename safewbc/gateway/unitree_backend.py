"""A Unitree G1 as the gateway's robot: `rt/lowcmd` out, `rt/lowstate` in, the base estimated.

Each `step` sends one sealed `LowCmd_` (every used motor in mode 1 with τ_ff = the core's torque,
k_p = k_d = 0: the drives apply the torque as is; `reserve[0]` counts the commands, under the
CRC). In a safe stop the core's torque comes with the PD law it contains (`DrivePD`): the drives
get q_des, k_p, k_d and τ_ff = τ − k_p (q_des − q) + k_d q̇ (q, q̇ as last measured), so that
at the measured state they apply the core's torque and between states (and should the gateway
fall silent) they keep holding or damping by themselves: damping is k_p = 0, k_d = D. The run's
last command (`park`) is such a stop. Each step then waits for the robot's next `LowState_` (a
newer `tick`). That state is checked (CRC, `mode_machine`, finite values; a bad one is dropped,
counted, and the next awaited) and turned into what the `state` message carries: joints as
measured; base orientation, angular and linear velocity and position estimated from
the IMU and the legs (`estimation.BaseStateEstimator`); contact wrenches estimated from the
motors' `tau_est` (`estimation.ContactWrenchObserver`) and contact states from those
(`ContactDetector`, the estimator's input at the next state). Floor contacts of other bodies
and leg–leg contacts cannot be sensed: reported as 0.

Robot time is the robot's `tick` (ms) since the first state. The robot paces the loop: a step
lasts until the robot's next state, whose period is `step_s` (one state per control tick). A robot
that sends no genuine state within `state_timeout_s` is lost: `step` raises `RobotSilent`
(the gateway ends the run; the drives keep their last command, as Unitree's do).

The link to the robot is anything with `send(LOW_CMD record)` and `receive(timeout_s)` (the
`LOW_STATE` records waiting, oldest first; empty after the timeout): DDS (`unitree_link.DdsLink`)
or the stand-in in this process (`StandInLink`, for tests).
"""

from __future__ import annotations

import time
from collections import Counter
from typing import Protocol

import numpy as np

from ..estimation.base_state import BaseStateEstimator, EstimatorConfig, ImuSample
from ..estimation.contact_wrench import ContactDetector, ContactWrenchObserver
from ..robot.description import RobotDescription
from ..robot.model import RobotModel
from .backend import DrivePD, GatewayBackend, RobotSilent
from .unitree_hg import LOW_CMD, LOW_STATE, crc_ok, seal

TICK_S = 1e-3  # LowState_.tick counts milliseconds


class RobotLink(Protocol):
    def send(self, cmd: np.ndarray) -> None: ...

    def receive(self, timeout_s: float) -> list[np.ndarray]: ...


class UnitreeG1Backend(GatewayBackend):
    """The robot behind a `RobotLink`, with the base state estimated (module doc)."""

    paced_by_robot = True
    estimated = ("base_pose", "base_velocity", "wrenches")

    def __init__(
        self,
        desc: RobotDescription,
        link: RobotLink,
        control_hz: float,
        estimator: EstimatorConfig | None = None,
        observer_bandwidth: float = 200.0,
        state_timeout_s: float = 5.0,
    ):
        if desc.motors is None or desc.imu_link is None:
            raise ValueError(f"robot {desc.name!r} describes no motors or no IMU for a Unitree link")
        self.desc, self.link = desc, link
        self.step_s = 1.0 / control_hz
        self.state_timeout_s = state_timeout_s
        self.slots = np.asarray(desc.motor_slots(), int)
        est_model = RobotModel(desc)
        self.estimator = BaseStateEstimator(est_model, desc.imu_link, estimator)
        self.observer = ContactWrenchObserver(RobotModel(desc), observer_bandwidth)
        self.detector = ContactDetector(est_model.mass, list(est_model.contact_frame_ids))
        self.rejected: Counter = Counter()
        self.states = 0
        self.mode_machine: int | None = None  # the robot's, from its first genuine state
        self.last_tick: int | None = None
        self.skipped = 0
        self.sent = 0
        self.contacts = dict(self.detector.state)  # a robot starts standing
        first = self._receive()
        self.mode_machine = int(first["mode_machine"])
        self.tick0 = self.last_tick = int(first["tick"])
        self._absorb(first, dt=self.step_s)

    # --- the robot's side --------------------------------------------------------------------
    def _receive(self) -> np.ndarray:
        """The robot's newest genuine state, newer than the last; bad ones (and older ones: replays)
        dropped and counted by reason; genuine ones passed over for a newer one, or repeats of the
        last, skipped (counted)."""
        deadline = time.monotonic() + self.state_timeout_s
        while True:
            newest = None
            for st in self.link.receive(max(0.0, deadline - time.monotonic())):
                why = self._reject_reason(st, newest)
                if why == "not_newer" and self._same_tick(st, newest):
                    self.skipped += 1  # the same state again (a robot repeating it), not a replay
                    continue
                if why is not None:
                    self.rejected[why] += 1
                    continue
                if newest is not None:
                    self.skipped += 1
                newest = st
            if newest is not None:
                return newest
            if time.monotonic() >= deadline:
                raise RobotSilent(f"no genuine rt/lowstate from the robot within {self.state_timeout_s} s")

    def _same_tick(self, st: np.ndarray, newest: np.ndarray | None) -> bool:
        last = self.last_tick if newest is None else int(newest["tick"])
        return int(st["tick"]) == last

    def _reject_reason(self, st: np.ndarray, newer_than: np.ndarray | None) -> str | None:
        if st.dtype != LOW_STATE or st.shape != ():
            return "wrong_type"
        if not crc_ok(st):
            return "bad_crc"
        if self.mode_machine is not None and int(st["mode_machine"]) != self.mode_machine:
            return "wrong_mode_machine"
        last = self.last_tick if newer_than is None else int(newer_than["tick"])
        if last is not None and not 0 < (int(st["tick"]) - last) % 2**32 < 2**31:
            return "not_newer"  # a repeat or a replay of an older state
        imu, m = st["imu_state"], st["motor_state"][self.slots]
        values = (imu["quaternion"], imu["gyroscope"], imu["accelerometer"], m["q"], m["dq"], m["tau_est"])
        if not all(np.all(np.isfinite(x)) for x in values) or not np.linalg.norm(imu["quaternion"]) > 0.5:
            return "non_finite"
        return None

    def _absorb(self, st: np.ndarray, dt: float) -> None:
        imu, m = st["imu_state"], st["motor_state"][self.slots]
        sample = ImuSample(
            imu["quaternion"].astype(float),
            imu["gyroscope"].astype(float),
            imu["accelerometer"].astype(float),
        )
        q_j, dq_j, tau = m["q"].astype(float), m["dq"].astype(float), m["tau_est"].astype(float)
        self.motor_q, self.motor_dq = q_j, dq_j
        # the estimate with the contacts of the last state (one state behind), then this state's
        # wrenches and contacts from the new estimate (the observer starts at rest: see its doc)
        self.q, self.v = (x.copy() for x in self.estimator.update(dt, sample, q_j, dq_j, self.contacts))
        self.wrenches = self.observer.update(dt, self.q, self.v, tau)
        self.contacts = self.detector.update(self.wrenches)
        self.states += 1

    # --- GatewayBackend -------------------------------------------------------------------------
    @property
    def time(self) -> float:
        return ((self.last_tick - self.tick0) % 2**32) * TICK_S

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        return self.q, self.v

    def foot_contacts(self) -> tuple[dict[str, np.ndarray], int]:
        return self.wrenches, 0

    def command(self, torque: np.ndarray, pd: DrivePD | None = None) -> np.ndarray:
        """The sealed `LowCmd_` that makes the drives apply `torque` (description order) at the
        last measured joint state; with `pd`, as feed-forward plus that PD law (module doc)."""
        cmd = np.zeros((), LOW_CMD)
        cmd["mode_machine"] = self.mode_machine
        mc = cmd["motor_cmd"]
        mc["mode"][self.slots] = 1
        if pd is None:
            mc["tau"][self.slots] = torque
        else:
            q_des, kp, kd = (np.broadcast_to(np.asarray(x, float), self.motor_q.shape) for x in pd)
            mc["tau"][self.slots] = torque - kp * (q_des - self.motor_q) + kd * self.motor_dq
            mc["q"][self.slots], mc["kp"][self.slots], mc["kd"][self.slots] = q_des, kp, kd
        self.sent += 1
        cmd["reserve"][0] = self.sent & 0xFFFFFFFF or 1  # a counter under the CRC (never 0)
        return seal(cmd)

    def step(self, torque: np.ndarray, pd: DrivePD | None = None) -> None:
        self.link.send(self.command(torque, pd))
        st = self._receive()
        tick = int(st["tick"])
        dt = ((tick - self.last_tick) % 2**32) * TICK_S
        self.last_tick = tick
        self._absorb(st, dt)

    def park(self, torque: np.ndarray, pd: DrivePD) -> None:
        """The last command of a run: the drives keep it (as Unitree's keep their last one)."""
        self.link.send(self.command(torque, pd))

    def report(self) -> dict:
        return {
            "robot_tick0_ms": self.tick0,
            "robot_states": self.states,
            "robot_states_skipped": self.skipped,
            "robot_states_rejected": dict(self.rejected),
        }


def for_run(stack, cfg, desc, robot) -> UnitreeG1Backend:
    """The backend of a distributed run (`StackConfig.unitree`) over DDS. The first state is awaited
    up to `start_timeout_s`. Lockstep (only with the stand-in, which steps on each command): a
    reliable state reader and the lockstep command timeout as the wait for a state; realtime:
    `unitree.state_timeout_s`."""
    from .unitree_link import DdsLink  # the `unitree` extra

    link_cfg = stack.unitree
    lockstep = str(stack.mode) == "lockstep"
    link = DdsLink(link_cfg.domain, link_cfg.loopback, reliable_state=lockstep)
    # the first state may take discovery: the start timeout; then the run's
    backend = UnitreeG1Backend(
        desc,
        link,
        cfg.control_hz,
        observer_bandwidth=link_cfg.observer_bandwidth,
        state_timeout_s=stack.start_timeout_s,
    )
    backend.state_timeout_s = stack.command_timeout_s if lockstep else link_cfg.state_timeout_s
    return backend
