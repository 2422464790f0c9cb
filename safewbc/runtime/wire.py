"""The codec between the library's objects and the wire messages (`schemas`).

One place converts `References` to a `TaskReferences` message (planner) and back (wbc), with the
checks the schema cannot make because they need the robot (contact and joint names, sizes).
A message that fails them raises `WireError(reason, detail)`; the receiver drops and counts it.
"""

from __future__ import annotations

from dataclasses import fields

import numpy as np

from schemas import GaitMsg, TaskReferences

from ..control.references import GaitState, References, TaskReference
from ..robot.description import RobotDescription


class WireError(ValueError):
    """A schema-valid message that does not fit this robot; `reason` is a drop-reason key."""

    def __init__(self, reason: str, detail: str):
        super().__init__(f"{reason}: {detail}")
        self.reason, self.detail = reason, detail


def _task_ref_fields(r: TaskReference) -> dict:
    pos = np.asarray(r.pos, float)
    zero = np.zeros_like(pos)
    vel = zero if r.vel is None else np.asarray(r.vel, float)
    acc = zero if r.acc is None else np.asarray(r.acc, float)
    return {"pos": pos.tolist(), "vel": vel.tolist(), "acc": acc.tolist()}


def _gait_fields(gait: GaitState) -> dict:
    """The fields of a `GaitMsg` (what `dataclasses.asdict` gives, without its deep copy of every
    list: 250 us a tick of the planner's CPU; the message copies them when it is built)."""
    out = {f.name: getattr(gait, f.name) for f in fields(gait)}
    out["x_anchor"] = list(gait.x_anchor)
    return out


def references_fields(refs: References, touchdown: str | None = None, gait: GaitState | None = None) -> dict:
    """The fields of a `TaskReferences` message (all but header and tick) for `refs`."""
    return {
        "gait": None if gait is None else _gait_fields(gait),
        "contacts": list(refs.contacts),
        "com": _task_ref_fields(refs.com),
        "torso": _task_ref_fields(refs.torso),
        "arms": _task_ref_fields(refs.arms) if refs.arms is not None else None,
        "swing_feet": [
            {"frame": f, "ref": _task_ref_fields(r), "rotation": np.asarray(rot, float).ravel().tolist()}
            for f, (r, rot) in refs.swing_foot.items()
        ],
        "com_axes": [bool(a) for a in refs.com_axes],
        "contact_force_max": {k: float(f) for k, f in refs.contact_force_max.items()},
        "touchdown": touchdown,
        "torque_fraction": {k: float(f) for k, f in refs.torque_fraction.items()},
    }


def _task_ref(name: str, r, n: int) -> TaskReference:
    if not (len(r.pos) == len(r.vel) == len(r.acc) == n):
        raise WireError("wrong_schema", f"{name} reference must have {n} entries")
    return TaskReference(np.asarray(r.pos), np.asarray(r.vel), np.asarray(r.acc))


class ReferencesDecoder:
    """`TaskReferences` -> `References` for one robot, checking names and sizes against it."""

    def __init__(self, desc: RobotDescription):
        self.contacts = {c.name for c in desc.contacts}
        self.n_arms = len(desc.arm_joints)
        self.joints = set(desc.actuated_joints)

    def __call__(self, msg: TaskReferences) -> References:
        if bad := [c for c in msg.contacts if c not in self.contacts]:
            raise WireError("wrong_schema", f"unknown contacts {bad}")
        com, torso = _task_ref("com", msg.com, 3), _task_ref("torso", msg.torso, 3)
        arms = _task_ref("arms", msg.arms, self.n_arms) if msg.arms is not None else None
        swing = {}
        for sf in msg.swing_feet:
            if sf.frame not in self.contacts:
                raise WireError("wrong_schema", f"bad swing foot reference {sf.frame!r}")
            ref = _task_ref(f"swing foot {sf.frame}", sf.ref, 3)
            swing[sf.frame] = (ref, np.asarray(sf.rotation).reshape(3, 3))
        forces = msg.contact_force_max
        if any(not (f >= 0) for f in forces.values()) or set(forces) - self.contacts:
            raise WireError("wrong_schema", "contact_force_max must be >= 0 on known contacts")
        if unknown := sorted(set(msg.torque_fraction) - self.joints):
            raise WireError("wrong_schema", f"torque_fraction names joints that are not actuated: {unknown}")
        return References(
            contacts=tuple(msg.contacts),
            com=com,
            torso=torso,
            arms=arms,
            swing_foot=swing,
            com_axes=tuple(msg.com_axes),
            contact_force_max=dict(msg.contact_force_max),
            torque_fraction=dict(msg.torque_fraction),
        )


def decode_gait(msg: GaitMsg | None, desc: RobotDescription) -> GaitState | None:
    """The gait of a `TaskReferences` message, checked against the robot's contacts."""
    if msg is None:
        return None
    contacts = {c.name for c in desc.contacts}
    if msg.stance not in contacts or msg.previous_stance not in contacts:
        raise WireError("wrong_schema", f"gait names unknown feet {msg.stance!r}, {msg.previous_stance!r}")
    return GaitState(**{**msg.model_dump(), "x_anchor": tuple(msg.x_anchor)})


class StateChecker:
    """What every consumer of `state` checks beyond the schema, before the state reaches
    Pinocchio, MuJoCo or a planner: the sizes of q and v, wrenches only for known contacts, and
    a unit base quaternion (|‖quat‖ − 1| ≤ 1e-3). Raises `WireError`."""

    QUAT_TOL = 1e-3

    def __init__(self, desc: RobotDescription, nq: int, nv: int):
        self.contacts = {c.name for c in desc.contacts}
        self.nq, self.nv = nq, nv

    def __call__(self, msg) -> None:
        if len(msg.q) != self.nq or len(msg.v) != self.nv:
            raise WireError("wrong_size", f"q/v sizes {len(msg.q)}/{len(msg.v)} != {self.nq}/{self.nv}")
        if unknown := sorted(set(msg.wrenches) - self.contacts):
            raise WireError("wrong_schema", f"wrenches for unknown contacts {unknown}")
        with np.errstate(over="ignore"):  # a huge entry: an infinite norm, refused below
            norm = float(np.linalg.norm(msg.q[3:7]))
        if abs(norm - 1.0) > self.QUAT_TOL:
            raise WireError("out_of_range", f"base quaternion norm {norm:.6g} is not 1")
