"""Joint-level feedback on the swing legs: the QP's accelerations, integrated, as a PD target.

The QP (eq. 16) turns task accelerations into torques through the model's dynamics (eq. 1). A
swing foot is light: what its orientation task asks of the ankle is a few tenths of a N m, the
size of a real drive's dry friction, and far less than its rotor inertia needs when the model
has none (G1's URDF). Such an ankle barely moves, and the sole lands tilted, on an edge. So, as
controllers on hardware do, a joint loop closes around the accelerations the QP commands: per
swing leg,

    q_d <- q + e^(-dt/tau_q) (q_d - q),   v_d <- v + e^(-dt/tau_v) (v_d - v)   (this tick's)
    u   <- u + clip(kp (q_d - q) + kd (v_d - v), ±torque_limit)
    v_d <- v_d + q̈* dt,   q_d <- q_d + v_d dt          (the QP's q̈*: the next tick's targets)

A joint held by friction falls behind q_d and the torque grows until it moves; a joint that
follows q̈* sees q_d = q, v_d = v and no correction. The relaxation towards the measurement
keeps the targets from drifting where the QP's accelerations are not realized for good reasons
(a limit, a touchdown). A leg's targets start from its measured state when its foot becomes a
swing foot and are dropped at touchdown: stance legs get no joint feedback (their motion is the
contact's). The correction is added after the QP, bounded by `torque_limit`, and the command is
clipped to the motor limits as before.

The loop's latency. A joint loop closes through the time from the measured state to the torque
acting: half a control period (the command is held over it) plus the command delay the
controller compensates (`command_delay_s`), τ = dt / 2 + δ. On the model's joint inertia M_jj
(diagonal of M, taken at the start of each swing and when the latency changes) the PD has its
crossover at ω_c = ω_n √(2ζ² + √(4ζ⁴ + 1)), ω_n = √(kp / M_jj), ζ = kd / (2 √(kp M_jj)), where
the latency costs the phase ω_c τ. The lightest
joints (G1's ankle roll, M_jj 4e-4 kg m²: ω_c ≈ 320 rad/s) lose their margin to a few ms of it
and oscillate in a limit cycle at the correction's bound (q̈ ~ 10³ rad/s²), which can throw a
landing. So per joint the loop is slowed, its shape kept (kp s², kd s: the same ζ), until the
latency takes at most `MAX_LATENCY_PHASE`: s = min(1, MAX_LATENCY_PHASE / (ω_c τ)). The heavy
joints' loops are slow (ω_c of a few rad/s at the hips) and keep their gains; without a command
delay nothing binds on G1 (ω_c τ = 0.32 rad at the ankle roll)"""

from __future__ import annotations

import math

import numpy as np

from ..robot.description import JointFeedbackGains
from ..robot.model import RobotModel
from . import compiled

try:
    from ._kernels import joint_feedback as _compiled_feedback
except ImportError:  # not built (no C++ compiler at install time): the Python step in `torque`
    _compiled_feedback = None
_fast = compiled.use(_compiled_feedback)  # one leg's step in C++ (`_joint_feedback.cpp`), or None
BACKEND = compiled.backend(_compiled_feedback)

MAX_LATENCY_PHASE = 0.4  # rad: the phase the loop latency may cost a joint loop at its crossover


class SwingJointFeedback:
    """PD on the integrated QP accelerations of the joints that carry each swing foot.
    `delay_s`: the command delay beyond the control period's hold (module doc: the loop latency)."""

    def __init__(self, robot: RobotModel, gains: JointFeedbackGains, dt: float, delay_s: float = 0.0):
        if dt <= 0:
            raise ValueError(f"joint feedback needs the control period dt > 0, got {dt}")
        self.robot, self.gains, self.dt = robot, gains, float(dt)
        self.latency: float | None = None
        self._gains: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # frame -> (kp, kd) of its swing
        self.set_delay(delay_s)
        self.keep_q = math.exp(-dt / gains.tau_q)
        self.keep_v = math.exp(-dt / gains.tau_v)
        self._chains: dict[str, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}
        self._targets: dict[str, tuple[np.ndarray, np.ndarray]] = {}  # frame -> (q_d, v_d)

    def set_delay(self, delay_s: float) -> None:
        """The command delay beyond the control period's hold from now on (module doc)."""
        if not math.isfinite(delay_s) or delay_s < 0:
            raise ValueError(f"joint feedback: the command delay must be >= 0 s, got {delay_s}")
        latency = 0.5 * self.dt + float(delay_s)
        if latency != self.latency:
            self.latency = latency
            self._gains = {}  # each swing's gains again, for this latency (`torque`)

    def chain(self, frame: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q indices, v indices, actuator indices) of the actuated joints from the base to `frame`."""
        if frame not in self._chains:
            r = self.robot
            model, actuated = r.model, r.desc.actuated_joints
            supports = model.supports[model.frames[r.frame_id(frame)].parentJoint]
            names = [model.names[j] for j in supports if model.names[j] in actuated]  # base to frame
            ui = np.array([actuated.index(n) for n in names], dtype=int)
            self._chains[frame] = (r.joint_q_indices(names), r.joint_v_indices(names), ui)
        return self._chains[frame]

    def torque(self, frames, q: np.ndarray, v: np.ndarray, qdd: np.ndarray) -> np.ndarray | None:
        """The correction (one entry per actuated joint) for this tick's swing `frames`, given the
        measured state and the QP's q̈*; None when no foot swings."""
        if not frames:
            self._targets.clear()
            return None
        g, dt = self.gains, self.dt
        out = np.zeros(self.robot.nu)
        targets = {}
        for frame in frames:
            qi, vi, ui = self.chain(frame)
            if frame not in self._gains:  # at a swing's start (or a new latency): its gains
                s = self.latency_scale(vi)
                self._gains[frame] = (g.kp * s * s, g.kd * s)
            kp, kd = self._gains[frame]
            if _fast is not None:  # the same step in C++
                targets[frame] = _fast.step(
                    q, v, qdd, qi, vi, ui, self._targets.get(frame), kp, kd,
                    self.keep_q, self.keep_v, dt, g.torque_limit, out,
                )  # fmt: skip
                continue
            q_m, v_m = q[qi], v[vi]
            if frame in self._targets:  # this tick's targets, relaxed towards this tick's measurement
                q_d, v_d = self._targets[frame]
                q_d = q_m + self.keep_q * (q_d - q_m)
                v_d = v_m + self.keep_v * (v_d - v_m)
            else:  # a new swing starts from the measured state
                q_d, v_d = q_m.copy(), v_m.copy()
            out[ui] += np.clip(kp * (q_d - q_m) + kd * (v_d - v_m), -g.torque_limit, g.torque_limit)
            v_next = v_d + qdd[vi] * dt  # where q̈* takes them by the next tick
            targets[frame] = (q_d + v_next * dt, v_next)
        self._targets = targets  # a foot that landed drops out
        self._gains = {f: k for f, k in self._gains.items() if f in targets}
        return out

    def latency_scale(self, vi: np.ndarray) -> np.ndarray:
        """Per joint (v indices `vi`) the bandwidth scale s in (0, 1] that keeps the latency's
        phase at the crossover within `MAX_LATENCY_PHASE` (module doc), from this tick's M_jj
        (`torque` takes it once per swing: a swing leg's M_jj barely changes within a step)."""
        g = self.gains
        m = self.robot.M[vi, vi]
        zeta = g.kd / (2.0 * np.sqrt(g.kp * m))
        w_c = np.sqrt(g.kp / m) * np.sqrt(2 * zeta**2 + np.sqrt(4 * zeta**4 + 1))
        return np.minimum(1.0, MAX_LATENCY_PHASE / (w_c * self.latency))

    def reset(self) -> None:
        self._targets.clear()
        self._gains.clear()
