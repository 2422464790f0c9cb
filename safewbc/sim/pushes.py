"""Scenario pushes (`PushSpec`) applied to the simulator: an external force on a body."""

from __future__ import annotations

import numpy as np

from ..physics import loaded_feet, weight
from .mujoco_sim import MujocoSimulator


class PushInjector:
    """Applies the scenario's pushes (see `PushSpec`) to the simulator, one call per physics step."""

    def __init__(self, pushes):
        self.pushes = list(pushes)
        self.started: dict[int, tuple[float, np.ndarray]] = {}
        self.log: list[dict] = []

    def __call__(self, sim: MujocoSimulator, t: float) -> None:
        total: dict[str, np.ndarray] = {p.body: np.zeros(3) for p in self.pushes}
        for i, p in enumerate(self.pushes):
            if i not in self.started and t >= p.t:
                force = self._resolve(sim, p)
                if force is not None:
                    self.started[i] = (t, force)
                    self.log.append({"t": round(t, 4), "body": p.body, "force": force.round(3).tolist()})
            if i in self.started:
                t0, force = self.started[i]
                if t0 <= t < t0 + p.duration:
                    total[p.body] += force
        for body, f in total.items():
            sim.set_external_force(body, f)

    @staticmethod
    def _resolve(sim: MujocoSimulator, p) -> np.ndarray | None:
        if not p.toward_stance:
            return np.asarray(p.force, float)
        wrenches, _ = sim.foot_contacts()
        loaded = loaded_feet(wrenches, weight(np.sum(sim.model.body_mass)))
        if len(loaded) != 1:
            return None  # wait for single support
        stance = loaded[0]
        swing = next(c for c in wrenches if c != stance)
        dy = sim.site_pose(stance)[0][1] - sim.site_pose(swing)[0][1]
        sign = -1.0 if p.away else 1.0
        return np.array([0.0, sign * np.sign(dy) * p.magnitude, 0.0])
