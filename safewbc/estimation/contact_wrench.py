"""Contact wrenches from joint torques, and contact states from them: a robot without foot sensors.

`ContactWrenchObserver` is the generalized-momentum observer (De Luca & Mattone 2005; Haddadin et
al. 2017, "Robot collisions", eq. 26). With p = M(q) v and the dynamics M v̇ + C v + g = B τ + τ_c
(paper eq. 1, τ_c = Σ_c J_cᵀ λ_c the contacts' generalized force), ṗ = B τ + Cᵀ v − g + τ_c, so

    r_k = K_o (p_k − p_0 − Σ_{j≤k} Δt (B τ_j + C_jᵀ v_j − g_j + r_{j−1}))

follows τ_c through a first-order lag of bandwidth K_o (1/s) without differentiating v. Written as
r_k = r_{k−1} + α ((p_k − p_{k−1})/Δt − β_k − r_{k−1}) (β = B τ + Cᵀ v − g) it is the same for
α = K_o Δt; α = 1 − e^{−K_o Δt} keeps it stable when states arrive late (a gap in the robot's
stream). It starts from the static estimate r_0 = g − B τ (the robot at rest at the first
sample). The
wrenches are then the least-squares split λ = argmin ‖Σ_c J_cᵀ λ_c − r‖ over the contact frames'
Jacobians (LOCAL_WORLD_ALIGNED: world axes, about each sole origin, as the `state` message's
wrenches). It assumes: the model's masses and inertias (a real robot differs: the error goes into
λ), τ the torque the motors apply (`tau_est`), contacts only at the described contact frames
(a push elsewhere shows up as a contact wrench), and v the estimated velocity.

`ContactDetector`: a foot is in contact while its estimated normal force is above `on_fraction`
of the robot's weight once crossed, until it falls below `off_fraction` (hysteresis).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from ..physics import weight
from ..robot.model import RobotModel


class ContactWrenchObserver:
    """Contact wrenches of the described contact frames from τ and the estimated (q, v)."""

    def __init__(self, robot: RobotModel, bandwidth: float = 200.0):
        if not bandwidth > 0:
            raise ValueError(f"observer bandwidth must be > 0, got {bandwidth}")
        self.robot = robot  # its own model (updated here)
        self.K = float(bandwidth)
        self.names = list(robot.contact_frame_ids)
        self.r = np.zeros(robot.nv)
        self.p_last: np.ndarray | None = None

    def update(self, dt: float, q: np.ndarray, v: np.ndarray, tau: np.ndarray) -> dict[str, np.ndarray]:
        """One observer step with the motors' torques τ (description order); returns the wrench
        [f; m] per contact frame."""
        if not dt > 0:
            raise ValueError(f"observer step must be > 0 s, got {dt}")
        rob = self.robot
        rob.update(q, v)  # M, nle = C v + g, Jacobians
        C = pin.computeCoriolisMatrix(rob.model, rob.data, q, v)
        g = rob.h - C @ v  # nle = C v + g
        p = rob.M @ v
        beta = rob.B @ tau + C.T @ v - g
        if self.p_last is None:  # at rest: τ_c = g − B τ, and r starts there (no transient)
            self.r = g - rob.B @ tau
        else:
            alpha = 1.0 - np.exp(-self.K * dt)  # K Δt for Δt ≪ 1/K; stable for any Δt
            self.r += alpha * ((p - self.p_last) / dt - beta - self.r)
        self.p_last = p
        A = np.hstack([rob.frame_jacobian(rob.contact_frame_ids[n]).T for n in self.names])
        # least squares through the normal equations (12 unknowns for two feet; A has full column
        # rank: each foot's wrench moves its own leg's joints)
        lam = np.linalg.solve(A.T @ A, A.T @ self.r)
        return {n: lam[6 * k : 6 * k + 6].copy() for k, n in enumerate(self.names)}


class ContactDetector:
    """Which feet are in contact, from their estimated normal forces (module doc)."""

    def __init__(self, mass: float, names: list[str], on_fraction: float = 0.1, off_fraction: float = 0.05):
        if not 0 < off_fraction < on_fraction:
            raise ValueError(f"need 0 < off_fraction < on_fraction, got {off_fraction}, {on_fraction}")
        self.on, self.off = on_fraction * weight(mass), off_fraction * weight(mass)
        self.state = {n: True for n in names}  # a robot starts standing

    def update(self, wrenches: dict[str, np.ndarray]) -> dict[str, bool]:
        for n, w in wrenches.items():
            fz = float(w[2])
            self.state[n] = fz > self.off if self.state[n] else fz > self.on
        return dict(self.state)
