"""Barrier values h evaluated from a MuJoCo state — a code path independent of the controller.

The controller evaluates its barriers with Pinocchio (`control/barriers.py`); this module reads
the same safe sets (`BarrierSpec`) from MuJoCo's own kinematics (xpos/xmat, site poses,
subtree CoM and angular momentum, qpos and joint ranges). Used by the run summary and by the
safety monitor, so a wrong controller barrier cannot hide a violation.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

_AXES = {"x": 0, "y": 1, "z": 2}


class MeasuredBarriers:
    """h for each spec from (MjModel, MjData) after mj_forward / mj_step."""

    @classmethod
    def for_description(cls, model: mujoco.MjModel, specs, desc) -> "MeasuredBarriers":
        """The usual construction: frames and joints named by a RobotDescription."""
        return cls(
            model,
            specs,
            desc.torso_frame,
            desc.base_link,
            desc.actuated_joints,
            [c.name for c in desc.contacts],
        )

    def __init__(
        self,
        model: mujoco.MjModel,
        specs,
        torso_frame: str,
        root_body: str,
        actuated_joints: list[str],
        contact_frames: list[str] | None = None,
    ):
        self.model = model
        self.specs = list(specs)
        self.torso = torso_frame
        self.root = self._id(mujoco.mjtObj.mjOBJ_BODY, root_body, "root body")
        self.actuated = actuated_joints
        self.contact_frames = list(contact_frames or [])
        # resolve every frame name once (fail early on names MuJoCo does not know); evaluate()
        # runs on the monitor's per-state path
        self._sources: dict[str, tuple[str, int]] = {}
        names = list(self.contact_frames[:2]) + [torso_frame]
        for s in self.specs:
            names += [
                getattr(s, a, None) for a in ("frame", "relative_to", "from_frame", "frame_a", "frame_b")
            ]
        for name in names:
            if name is not None and name not in self._sources:
                self._sources[name] = self._find(name)
        self._joint_ranges = {}
        for s in self.specs:
            if s.type == "joint_limits":
                ids = [
                    self._id(mujoco.mjtObj.mjOBJ_JOINT, j, "joint")
                    for j in (actuated_joints if s.joints == "all" else s.joints)
                ]
                self._joint_ranges[s.name] = (
                    model.jnt_qposadr[ids],
                    model.jnt_range[ids, 0],
                    model.jnt_range[ids, 1],
                )

    def _id(self, kind, name: str, what: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, name)
        if i < 0:
            raise ValueError(f"MuJoCo model has no {what} {name!r}")
        return i

    def _find(self, name: str) -> tuple[str, int]:
        b = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        if b >= 0:
            return "body", b
        s = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_SITE, name)
        if s >= 0:
            return "site", s
        raise ValueError(f"MuJoCo model has no body or site {name!r}")

    def _pose(self, data, name: str) -> tuple[np.ndarray, np.ndarray]:
        kind, i = self._sources[name]
        if kind == "body":
            return data.xpos[i], data.xmat[i].reshape(3, 3)
        return data.site_xpos[i], data.site_xmat[i].reshape(3, 3)

    def _axis_position(self, data, frame: str, ref: str | None, axis: str) -> float:
        p, _ = self._pose(data, frame)
        if ref is None:
            return float(p[_AXES[axis]])
        pb, Rb = self._pose(data, ref)
        return float(Rb[:, _AXES[axis]] @ (p - pb))

    def _swing_stance(self, contacts: tuple[str, ...] | None) -> tuple[str, str, float] | None:
        """(swing foot, stance foot, side of the swing foot: +1 left) in single support, else None."""
        if not contacts or len(contacts) != 1 or len(self.contact_frames) < 2:
            return None
        stance = contacts[0]
        swing = next(c for c in self.contact_frames[:2] if c != stance)
        return swing, stance, 1.0 if swing == self.contact_frames[0] else -1.0

    def boundary_planes(
        self, data: mujoco.MjData, contacts: tuple[str, ...] | None = None
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """The boundary h = 0 of each barrier that is a plane (frame_position, frame_distance,
        swing_clearance, com_height), as (point, unit normal) in world: the point is where the
        guarded frame (the CoM) projects onto the plane, the normal e_a of the axis the bound is
        taken along. Drawn by the Foxglove overlay; swing_clearance only in single support."""
        out = {}
        for s in self.specs:
            t = s.type
            if t == "swing_clearance":
                if (legs := self._swing_stance(contacts)) is None:
                    continue
                swing, stance, side = legs
                frame, ref, axis, bound = swing, stance, "y", side * s.min
            elif t in ("frame_position", "frame_distance"):
                ref = s.relative_to if t == "frame_position" else s.from_frame
                if t == "frame_position":
                    bound = s.max if s.max is not None else s.min
                else:
                    bound = s.side * s.min
                frame, axis = s.frame, s.axis
            elif t == "com_height":
                p = np.array(data.subtree_com[self.root])
                z = s.max if s.max is not None else s.min
                out[s.name] = (np.array([p[0], p[1], z]), np.array([0.0, 0.0, 1.0]))
                continue
            else:
                continue
            p, _ = self._pose(data, frame)
            if ref is None:
                origin, e = np.zeros(3), np.eye(3)[_AXES[axis]]
            else:
                origin, R = self._pose(data, ref)
                e = R[:, _AXES[axis]].copy()
            out[s.name] = (p - (float(e @ (p - origin)) - bound) * e, e)
        return out

    def evaluate(self, data: mujoco.MjData, contacts: tuple[str, ...] | None = None) -> dict[str, float]:
        """h per barrier; `contacts` (the feet in contact) selects stance and swing for
        swing_clearance, which is absent from the result outside single support."""
        out = {}
        m = self.model
        for s in self.specs:
            t = s.type
            if t == "swing_clearance":
                if (legs := self._swing_stance(contacts)) is None:
                    continue
                swing, stance, side = legs
                h = side * self._axis_position(data, swing, stance, "y") - s.min
            elif t == "frame_position":
                y = self._axis_position(data, s.frame, s.relative_to, s.axis)
                h = (s.max - y) if s.max is not None else (y - s.min)
            elif t == "frame_distance":
                h = s.side * self._axis_position(data, s.frame, s.from_frame, s.axis) - s.min
            elif t == "com_height":
                z = float(data.subtree_com[self.root][2])
                h = (s.max - z) if s.max is not None else (z - s.min)
            elif t == "torso_tilt":
                _, R = self._pose(data, s.frame or self.torso)
                h = float(R[2, 2]) - math.cos(s.max_tilt)
            elif t == "joint_limits":
                adr, lo, hi = self._joint_ranges[s.name]
                q = data.qpos[adr]
                h = float(min(np.min(q - (lo + s.margin)), np.min((hi - s.margin) - q)))
            elif t == "angular_momentum":
                mujoco.mj_subtreeVel(m, data)
                k = data.subtree_angmom[self.root]
                h = s.max_norm**2 - float(k @ k)
            elif t == "self_collision":
                pa, _ = self._pose(data, s.frame_a)
                pb, _ = self._pose(data, s.frame_b)
                h = float(np.linalg.norm(pa - pb)) - (s.radius_a + s.radius_b + s.margin)
            else:  # pragma: no cover
                raise ValueError(f"unknown barrier type {t!r}")
            out[s.name] = h
        return out
