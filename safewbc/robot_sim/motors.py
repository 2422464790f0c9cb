"""The robot's motors behind `LowCmd_` / `LowState_`, as the stand-in's drives run them.

Each motor slot k (the description's `motors.index`) runs, every physics step, the drive law of
Unitree's motors
    τ_k = τ_ff + k_p (q_des − q) + k_d (q̇_des − q̇)      (mode 1; mode 0: no torque)
clipped to the joint's torque limit. A command is taken only whole and only if it is the robot's:
its CRC matches (`unitree_hg`), its `mode_machine` is the robot's, and every value is finite;
otherwise it is dropped and counted by reason, and the drives keep running the last command they
took. That is also what they do when commands stop coming: the drives hold the last setpoint
(the stand-in has no timeout of its own; the gateway's watchdog is the robot-side safety).

Replays: a command whose `reserve[0]` counter (the unitree-g1 gateway writes one, under the CRC)
is not newer than the last one taken is dropped and counted. Unitree documents no such check for
the G1: on the robot a replayed LowCmd_ has a valid CRC and is a command, and what keeps one out
is the network (the robot's own LAN, DDS security). Commands without a counter (0, as Unitree's
SDK sends them) are taken as the robot takes them.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from ..gateway.unitree_hg import LOW_CMD, LOW_STATE, crc_ok, seal


class MotorBus:
    """Drives of the actuated joints (description order) addressed by their motor slots."""

    def __init__(self, slots: list[int], torque_limit: np.ndarray, mode_machine: int):
        self.slots = np.asarray(slots, int)
        self.limit = np.asarray(torque_limit, float)
        if self.limit.shape != self.slots.shape:
            raise ValueError(f"{self.limit.size} torque limits for {self.slots.size} motors")
        self.mode_machine = int(mode_machine)
        n = self.slots.size
        self.enabled = np.zeros(n, bool)
        self.tau_ff, self.kp, self.kd = np.zeros(n), np.zeros(n), np.zeros(n)
        self.q_des, self.dq_des = np.zeros(n), np.zeros(n)
        self.taken = 0
        self.counter: int | None = None  # the newest command counter taken (`reserve[0]`, 0 = none)
        self.rejected: Counter = Counter()

    def take(self, cmd: np.ndarray) -> bool:
        """Take a `LOW_CMD` record if it is whole and the robot's (module doc); True if taken."""
        if cmd.dtype != LOW_CMD or cmd.shape != ():
            self.rejected["wrong_type"] += 1
            return False
        if not crc_ok(cmd):
            self.rejected["bad_crc"] += 1
            return False
        if int(cmd["mode_machine"]) != self.mode_machine:
            self.rejected["wrong_mode_machine"] += 1
            return False
        m = cmd["motor_cmd"][self.slots]
        values = np.stack([m[f].astype(float) for f in ("tau", "kp", "kd", "q", "dq")])
        if not np.all(np.isfinite(values)):
            self.rejected["non_finite"] += 1
            return False
        counter = int(cmd["reserve"][0])
        if counter and self.counter is not None and not 0 < (counter - self.counter) % 2**32 < 2**31:
            self.rejected["replayed"] += 1
            return False
        self.tau_ff, self.kp, self.kd, self.q_des, self.dq_des = values
        self.enabled = m["mode"] != 0
        self.counter = counter or self.counter
        self.taken += 1
        return True

    def torque(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The drives' torques for joint positions `q` and velocities `dq` (description order)."""
        tau = self.tau_ff + self.kp * (self.q_des - q) + self.kd * (self.dq_des - dq)
        return np.where(self.enabled, np.clip(tau, -self.limit, self.limit), 0.0)

    def fill_state(self, state: np.ndarray, q: np.ndarray, dq: np.ndarray, tau: np.ndarray) -> None:
        """Write the motors' readings (q, q̇, the torque they apply as `tau_est`) into their slots of
        a `LOW_STATE` record, with the robot's `mode_machine`, then seal it (CRC)."""
        if state.dtype != LOW_STATE or state.shape != ():
            raise ValueError("not one unitree_hg LowState_ record")
        state["mode_machine"] = self.mode_machine
        ms = state["motor_state"]
        ms["mode"][self.slots] = self.enabled
        ms["q"][self.slots], ms["dq"][self.slots], ms["tau_est"][self.slots] = q, dq, tau
        seal(state)
