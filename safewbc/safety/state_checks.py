"""The safety monitor's measured-state checks, as a library (no Zenoh): barrier values h from the
measured state through MuJoCo's kinematics (`measured_barriers`, not the controller's Pinocchio
barriers), the ZMP, per-foot CoP and friction from the measured contact wrenches against the
support polygon of the loaded feet, torque limits from the commands actually sent, and the
persistence that turns a violation into an e-stop (robot time). The monitor runs them on every
state; the dashboard runs them on the states it draws (`viz.foxglove_frames.overlay_of`)."""

from __future__ import annotations

import math
import time

import mujoco
import numpy as np

from ..control.contacts import halfplanes, support_polygon
from ..evaluation.metrics import measured_cop
from ..experiments import RunSetup
from ..physics import domain_of, loaded_feet, weight
from ..robot.conventions import StateMap
from ..robot.loader import build_mujoco
from ..runtime.stack import StackConfig
from ..runtime.wire import StateChecker
from ..sim.mujoco_sim import load_state
from .measured_barriers import MeasuredBarriers

# which checks read which field groups of the state: a gateway that estimates a group (a hardware
# gateway, `RobotState.estimated`) makes those checks judgements on estimates
CHECKS_OF_FIELDS = {
    "base_pose": ("barriers", "fall"),  # the monitor's kinematics place the robot by its base
    "base_velocity": (),  # no check reads velocities
    "wrenches": ("cop", "friction", "zmp"),
}


def checks_on_estimates(estimated) -> list[str]:
    """The monitor's checks whose inputs the gateway says are estimates."""
    return sorted({c for f in estimated for c in CHECKS_OF_FIELDS.get(f, ())})


class SafetyChecker:
    """Measured-state safety checks with persistence (robot time)."""

    def __init__(self, stack: StackConfig):
        cfg = stack.run_config()
        self.mon = stack.monitor
        setup = RunSetup.of(cfg)
        self.desc = setup.desc
        self.model = build_mujoco(self.desc, cfg.sim_dt)
        self.data = mujoco.MjData(self.model)
        self.map = StateMap(setup.robot.model, self.model, self.desc.actuated_joints)
        self.check_state = StateChecker(self.desc, setup.robot.nq, setup.robot.nv)
        self.specs = setup.specs
        self.measured = MeasuredBarriers.for_description(self.model, self.specs, self.desc)
        self.site = {
            c.name: mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, c.name)
            for c in self.desc.contacts
        }
        self.weight = weight(np.sum(self.model.body_mass))
        self.limit = np.abs(self.model.actuator_ctrlrange[:, 1])  # actuator order
        self.ctrl_index = self.map.ctrl_index_of_actuator
        self.limit_ctrl = self.limit[self.ctrl_index]  # torque limits in command order
        self.zmp_enforced = cfg.zmp_enforced
        self.control_hz = cfg.control_hz
        self.violation_since: float | None = None
        self.status: dict = {
            "ok": True,
            "violations": [],
            "barriers": {},
            "zmp_margin": None,
            "cop_margins": {},
            "friction_margin": None,
            "torque_ratio": None,
        }
        self.last_state_wall: float | None = None
        self.checks = 0
        self.view = (None, None, None, {})  # the last check's polygon, ZMP, its margin, loaded feet
        self._polygons: dict[tuple[str, ...], tuple[np.ndarray, np.ndarray]] = {}

    def _margin(self, contacts: tuple[str, ...], poses, keys: list[np.ndarray], point: np.ndarray) -> float:
        """Signed distance of `point` to the support polygon of the loaded soles (> 0 inside); the
        polygon's half-planes are rebuilt only when a sole moved > 1 mm / 1 mrad (`keys`: each
        sole's position and x axis)."""
        pose_key = keys[0] if len(keys) == 1 else np.concatenate(keys)
        cached = self._polygons.get(contacts)
        if cached is None or np.abs(cached[0] - pose_key).max() > 1e-3:
            polygon = support_polygon(poses, [self.desc.contact(c).sole for c in contacts])
            A, b = halfplanes(polygon)
            cached = self._polygons[contacts] = (pose_key.copy(), A, b, polygon)
        return float((cached[2] - cached[1] @ point).min())

    def on_command(self, torque: list[float]) -> None:
        u = np.asarray(torque)
        if u.shape == self.ctrl_index.shape:
            self.status["torque_ratio"] = float(np.max(np.abs(u) / self.limit_ctrl))

    def on_state(self, msg) -> bool:
        """Evaluate one measured state (checked by `check_state` first); True when the e-stop
        condition is reached."""
        d = self.data
        load_state(self.model, d, self.map, np.asarray(msg.q), np.asarray(msg.v))
        self.status["on_estimates"] = checks_on_estimates(msg.estimated)
        self.last_state_wall = time.monotonic()
        self.checks += 1
        violations = []
        feet = {c: w for c, w in msg.wrenches.items() if c in self.site}
        loaded = loaded_feet(feet, self.weight)
        hs = self.measured.evaluate(d, tuple(loaded))
        domain = domain_of(loaded)
        for s in self.specs:
            if (
                s.enforce
                and domain in s.domains
                and s.name in hs
                and hs[s.name] < -self.mon.barrier_tolerance
            ):
                violations.append(f"barrier {s.name}: h = {hs[s.name]:.4f}")
        zmp_margin, cop_margins, fric, cop = None, {}, None, None
        if loaded:
            poses = [(d.site_xmat[self.site[c]].reshape(3, 3), d.site_xpos[self.site[c]]) for c in loaded]
            keys = [np.concatenate((p, R[:, 0])) for R, p in poses]
            wr = {c: np.asarray(msg.wrenches[c]) for c in loaded}
            cop = measured_cop(wr, {c: p for c, (_R, p) in zip(loaded, poses)})
            if cop is not None:
                zmp_margin = self._margin(tuple(loaded), poses, keys, cop)
                if zmp_margin < -self.mon.zmp_tolerance and self.zmp_enforced:
                    violations.append(f"ZMP outside support polygon by {-zmp_margin:.4f} m")
            fric = math.inf
            for c, (R, p), k in zip(loaded, poses, keys):
                w = wr[c]
                cop_c = measured_cop({c: w}, {c: p})
                if cop_c is not None:
                    cop_margins[c] = self._margin((c,), [(R, p)], [k], cop_c)
                fric = min(fric, self.desc.friction.mu - math.hypot(w[0], w[1]) / w[2])
            if fric < -self.mon.friction_tolerance:
                violations.append(f"friction cone exceeded (margin {fric:.3f})")
        tr = self.status.get("torque_ratio")
        if tr is not None and tr > 1.0 + 1e-6:
            violations.append(f"torque command beyond limits ({tr:.3f} x limit)")
        # what the Foxglove overlay draws (`safety_overlay`): the polygon, the ZMP, the forces
        polygon = self._polygons[tuple(loaded)][3] if loaded and cop is not None else None
        self.view = (polygon, cop, zmp_margin, {c: feet[c] for c in loaded})
        self.status.update(
            ok=not violations,
            violations=violations,
            barriers=hs,
            zmp_margin=zmp_margin,
            cop_margins=cop_margins,
            friction_margin=fric,
        )
        t = msg.header.t
        if violations:
            if self.violation_since is None:
                self.violation_since = t
            return (t - self.violation_since) * 1e3 >= self.mon.estop_after_ms
        self.violation_since = None
        return False
