"""The gateway's safe stop: what the drives do when the controller's commands can no longer be used.

Two kinds (`docs/gateway-contract.md` says which fault leads to which, and when):

- `hold` — a controlled stop with the drives powered (IEC 60204-1 stop category 2). Within
  `ramp_s` the torque blends from the last command into joint PD control that holds the posture
  the robot had at the fault,
      τ = τ_g(q) + Kp (q_ref − q) − Kd q̇,   clipped to the torque limits,
  with per-joint gains from the robot description (`safe_stop.gains`) and τ_g the static
  gravity compensation on both feet (`StandingGravity`: eq. 1 at q̇ = q̈ = 0). After `hold_s` the PD
  reference moves with a minimum-jerk blend, over `crouch_s`, to the description's crouch posture
  (knees bent, CoM lower, feet flat) and stays there until a re-arm. A robot that stood or
  squatted on both feet keeps standing: the PD makes it a rigid body on its support.
- `damping` — τ = −D q̇ through the same ramp: the drives only brake. A humanoid collapses under
  it; it is kept as a configured choice (e.g. a robot on a gantry) and for robots whose
  description has no PD gains.
"""

from __future__ import annotations

from enum import StrEnum
from typing import NamedTuple

import numpy as np

from ..robot.model import LOCAL


class DrivePD(NamedTuple):
    """A joint PD law a torque contains: τ = τ_ff + kp (q_des − q) − kd q̇ (actuated joints,
    description order). The safe stop hands it to the gateway's backend with its torque
    (`GatewayBackend.step`): drives with PD loops of their own run it."""

    q_des: np.ndarray
    kp: np.ndarray
    kd: np.ndarray


class StopKind(StrEnum):
    HOLD = "hold"
    DAMPING = "damping"


def _smoothstep5(x: float) -> float:
    x = min(1.0, max(0.0, x))
    return x * x * x * (10.0 - 15.0 * x + 6.0 * x * x)


class StandingGravity:
    """τ_g(q): actuator torques that hold the robot still on all its contacts (eq. 1 with
    q̇ = q̈ = 0: G(q) = B τ + Jᵀ λ). The unactuated (base) rows fix the contact wrenches only up to
    the null space of J_baseᵀ; the minimum-norm wrenches are taken, then τ = G_a − J_aᵀ λ."""

    def __init__(self, robot):
        self.robot = robot
        self.fids = list(robot.contact_frame_ids.values())
        self.act = robot.actuated_v_index
        self.base = np.setdiff1d(np.arange(robot.nv), self.act)
        self.zero_v = np.zeros(robot.nv)

    def __call__(self, q: np.ndarray) -> np.ndarray:
        r = self.robot
        r.update(q, self.zero_v)  # h = G(q) at zero velocity
        J = np.vstack([r.frame_jacobian(f, LOCAL) for f in self.fids])
        lam = np.linalg.lstsq(J[:, self.base].T, r.h[self.base], rcond=None)[0]
        return r.h[self.act] - J[:, self.act].T @ lam


class SafeStop:
    """Torque of the safe stop for the actuated joints (description order), from the joint state.

    `begin(t, last_torque, q)` starts it at time t; `torque(t, q, qd)` is then called every
    physics step. Nothing here depends on the simulator: a hardware gateway runs the same code."""

    def __init__(
        self,
        kind: StopKind,
        limit: np.ndarray,
        damping_gain: float,
        ramp_s: float,
        kp: np.ndarray | None = None,
        kd: np.ndarray | None = None,
        crouch: np.ndarray | None = None,
        hold_s: float = 0.5,
        crouch_s: float = 2.0,
        gravity=None,
    ):
        self.kind = StopKind(kind)
        if self.kind == StopKind.HOLD and (kp is None or kd is None or crouch is None):
            raise ValueError("a hold stop needs joint PD gains and a crouch posture (description safe_stop)")
        if ramp_s <= 0 or hold_s < 0 or crouch_s <= 0:
            raise ValueError("safe stop: ramp_s and crouch_s must be > 0, hold_s >= 0")
        self.limit = np.asarray(limit, float)
        self.damping_gain, self.ramp_s = float(damping_gain), float(ramp_s)
        self.kp = None if kp is None else np.asarray(kp, float)
        self.kd = None if kd is None else np.asarray(kd, float)
        self.crouch = None if crouch is None else np.asarray(crouch, float)
        self.hold_s, self.crouch_s = float(hold_s), float(crouch_s)
        self.gravity = gravity  # q (full) -> τ_g; None: no feedforward
        self.t0: float | None = None
        self.start_torque = np.zeros_like(self.limit)
        self.q_hold = np.zeros_like(self.limit)
        self.crouch_on = True

    def begin(self, t: float, last_torque: np.ndarray, q_joints: np.ndarray, crouch: bool = True) -> None:
        """Start at time t from the last applied torque and the posture to hold; `crouch=False`
        holds that posture for good (after a balance stop the feet are not where the crouch
        posture puts them)."""
        self.t0 = float(t)
        self.crouch_on = bool(crouch)
        self.start_torque = np.array(last_torque, float)
        self.q_hold = np.array(q_joints, float)

    def reference(self, t: float) -> np.ndarray:
        """The PD reference of a hold stop at time t: the fault posture, then the crouch."""
        if not self.crouch_on:
            return self.q_hold
        s = _smoothstep5((t - self.t0 - self.hold_s) / self.crouch_s)
        return self.q_hold + s * (self.crouch - self.q_hold)

    def target_torque(
        self, t: float, q: np.ndarray, q_joints: np.ndarray, qd_joints: np.ndarray
    ) -> np.ndarray:
        if self.kind == StopKind.DAMPING:
            tau = -self.damping_gain * qd_joints
        else:
            tau = self.kp * (self.reference(t) - q_joints) - self.kd * qd_joints
            if self.gravity is not None:
                tau += self.gravity(q)
        return np.clip(tau, -self.limit, self.limit)

    def _ramp(self, t: float) -> float:
        return min(1.0, max(0.0, (t - self.t0) / self.ramp_s))

    def torque(self, t: float, q: np.ndarray, q_joints: np.ndarray, qd_joints: np.ndarray) -> np.ndarray:
        """The ramp from the last command into the stop's own torque, then that torque; `q` is the
        full configuration (for τ_g), `q_joints`, `qd_joints` the actuated joints'."""
        a = self._ramp(t)
        return (1.0 - a) * self.start_torque + a * self.target_torque(t, q, q_joints, qd_joints)

    def drive_pd(self, t: float, q_joints: np.ndarray) -> DrivePD:
        """The PD law `torque(t, ...)` contains, ramped like it: hold, (reference(t), a Kp, a Kd);
        damping, (q, 0, a D). Drives that run PD loops take it with the rest as feed-forward
        (`GatewayBackend.step`), so the stop goes on in the drives should the gateway fall silent."""
        a = self._ramp(t)
        if self.kind == StopKind.DAMPING:
            zero = np.zeros_like(self.limit)
            return DrivePD(np.array(q_joints, float), zero, zero + a * self.damping_gain)
        return DrivePD(self.reference(t).copy(), a * self.kp, a * self.kd)


def make_safe_stop(robot, kind: StopKind, ramp_s: float) -> SafeStop:
    """The safe stop of a robot (`RobotModel`; its description's `safe_stop` gains and crouch,
    `damping_gain`). The model is used for τ_g: give the stop a model of its own."""
    desc, limit = robot.desc, robot.torque_limit
    kind = StopKind(kind)
    arrays = desc.safe_stop_arrays()
    if kind == StopKind.HOLD and arrays is None:
        raise ValueError(
            f"robot {desc.name!r}: safe_stop=hold needs the description's safe_stop gains "
            "(or choose --stack-set safe_stop=damping)"
        )
    kp, kd, crouch = arrays if arrays is not None else (None, None, None)
    spec = desc.safe_stop
    return SafeStop(
        kind,
        limit,
        desc.damping_gain,
        ramp_s,
        kp,
        kd,
        crouch,
        hold_s=spec.hold_s if spec else 0.5,
        crouch_s=spec.crouch_s if spec else 2.0,
        gravity=StandingGravity(robot) if kind == StopKind.HOLD else None,
    )
