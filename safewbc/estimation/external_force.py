"""The horizontal external force on the robot (a push) from its linear momentum and its contact forces.

Newton for the whole robot: ṗ = m c̈ = Σ_c f_c + m g + F_ext (p = m ċ, the contact forces f_c
measured or estimated at the described contact frames). `ExternalForceObserver` is the momentum
observer of the contact-wrench estimate (`contact_wrench.py`) reduced to these three equations:

    F̂_k = F̂_{k−1} + α ((p_k − p_{k−1}) / Δt − Σ_c f_c,k − m g − F̂_{k−1}),   α = 1 − e^{−Δt / τ}

a first-order lag of time constant τ on the residual, without differentiating a noisy velocity
more than once per sample. Only the horizontal components are kept: vertically the residual is
the model's mass error times g, not a push.

It sees a push only where the contact forces come from somewhere else than the same momentum
balance: measured (a simulator, foot force sensors). With contact wrenches estimated from joint
torques (a robot without foot sensors, `ContactWrenchObserver`) the push is attributed to the
contacts and this estimate stays near zero.
"""

from __future__ import annotations

import math

import numpy as np

from ..physics import GRAVITY


class ExternalForceObserver:
    """F̂_ext (world, horizontal: z is 0) from m, ċ and the summed contact forces, one sample a tick."""

    def __init__(self, mass: float, time_constant: float = 0.02):
        if not mass > 0:
            raise ValueError(f"mass must be > 0, got {mass}")
        if not time_constant > 0:
            raise ValueError(f"time constant must be > 0 s, got {time_constant}")
        self.mass = float(mass)
        self.tau = float(time_constant)
        self.force = np.zeros(3)
        self._last: tuple[float, np.ndarray] | None = None

    def reset(self) -> None:
        self.force[:] = 0.0
        self._last = None

    def update(self, t: float, com_velocity: np.ndarray, contact_force: np.ndarray) -> np.ndarray:
        """One sample at time t: the CoM velocity (world) and the sum of the contact forces (world).
        Returns F̂ (a copy). A sample not later than the last one is ignored (no step of time)."""
        p = self.mass * np.asarray(com_velocity, dtype=float)
        if self._last is not None and t > self._last[0]:
            dt = t - self._last[0]
            residual = (p - self._last[1]) / dt - np.asarray(contact_force, dtype=float)
            residual[2] += self.mass * GRAVITY
            alpha = 1.0 - math.exp(-dt / self.tau)
            self.force[:2] += alpha * (residual[:2] - self.force[:2])
        if self._last is None or t > self._last[0]:
            self._last = (t, p)
        return self.force.copy()
