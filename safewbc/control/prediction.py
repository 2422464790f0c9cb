"""Command-delay compensation: the state at which a command computed now takes effect.

A gateway applies the torque answering the state measured at t only at t + δ (bus, driver and
transport latency: 1-3 ms on a real robot). Solving eq. (16) at the measured state then controls
a robot that has already moved on; the PD outputs and the A-ECBF rows (30) act δ late, which
costs phase margin (measured: benchmarks/results/realtime-history.md). The predictor instead
solves at the state the command will meet, integrating the acceleration the robot is executing
meanwhile, the last tick's commanded q̈⁻ (its torques are the ones still being applied):

    v̂ = v + q̈⁻ δ,        q̂ = q ⊕ (v δ + ½ q̈⁻ δ²)        (⊕: Pinocchio's integrate on SE(3) × Rⁿ)

Without a previous solution (the first tick, or after a fallback to damping, whose q̈ is unknown)
the state passes unchanged. δ = 0 disables it exactly (no arithmetic on the state).
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin


class CommandDelayPredictor:
    """Predicts (q, v) `delay_s` ahead from the last commanded acceleration (module docstring)."""

    def __init__(self, model: pin.Model, delay_s: float):
        if not np.isfinite(delay_s) or delay_s < 0:
            raise ValueError(f"command delay must be a finite number of seconds >= 0, got {delay_s!r}")
        self.model = model
        self.delay_s = float(delay_s)
        self._qdd: np.ndarray | None = None

    def predict(self, q: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The state `delay_s` after the measured (q, v); unchanged when there is nothing to
        integrate or the input is not a valid state (the controller rejects that itself)."""
        qdd, d = self._qdd, self.delay_s
        if d == 0.0 or qdd is None or q.shape != (self.model.nq,) or v.shape != (self.model.nv,):
            return q, v
        if not (np.isfinite(q).all() and np.isfinite(v).all()):
            return q, v
        return pin.integrate(self.model, q, v * d + 0.5 * d * d * qdd), v + qdd * d

    def executed(self, qdd: np.ndarray | None) -> None:
        """The acceleration the command just sent asks for (None: unknown, e.g. damping)."""
        self._qdd = None if qdd is None or not np.isfinite(qdd).all() else np.array(qdd, float)
