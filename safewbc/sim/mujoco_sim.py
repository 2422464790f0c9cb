"""MuJoCo simulation of a described robot with torque actuation.

The simulator speaks the controller's convention (Pinocchio q, v; torques in the description's
actuated-joint order); `StateMap` does every conversion. Measurements used to judge a run (CoM,
frame poses, contact wrenches, floor contacts) are read from MuJoCo's own data here, never from the
controller.
"""

from __future__ import annotations

import collections

import mujoco
import numpy as np
import pinocchio as pin

from ..robot.conventions import StateMap
from ..robot.description import RobotDescription
from ..robot.loader import FLOOR_GEOM, build_mujoco
from .perturbation import perturb


def sync_kinematics(model: mujoco.MjModel, data: mujoco.MjData) -> None:
    """Positions, CoM and velocities of every body for the current qpos/qvel (no dynamics)."""
    mujoco.mj_kinematics(model, data)
    mujoco.mj_comPos(model, data)
    mujoco.mj_comVel(model, data)


def load_state(model: mujoco.MjModel, data: mujoco.MjData, smap, q: np.ndarray, v: np.ndarray) -> None:
    """Write a (Pinocchio-convention) measured state into MuJoCo and update the kinematics."""
    data.qpos[:] = smap.qpos_from_q(q)
    data.qvel[:] = smap.qvel_from_v(q, v)
    sync_kinematics(model, data)


class MujocoSimulator:
    def __init__(
        self,
        desc: RobotDescription,
        pin_model: pin.Model,
        timestep: float = 1e-3,
        floor_friction: float = 1.0,
        perturbation=None,
        command_delay_steps: int = 0,
    ):
        """`perturbation` (a `SimPerturbation`): the simulated robot differs from the description.
        `command_delay_steps`: each torque command takes effect this many physics steps after
        `set_torque` (a real gateway's measure-to-apply latency, here deterministic)."""
        if int(command_delay_steps) != command_delay_steps or command_delay_steps < 0:
            raise ValueError(f"command_delay_steps must be a whole number >= 0, got {command_delay_steps!r}")
        self.command_delay_steps = int(command_delay_steps)
        self._pending: collections.deque = collections.deque()  # (physics step due, torque)
        self._steps = 0  # physics steps taken since reset
        self.desc = desc
        self.model = build_mujoco(desc, timestep, floor_friction)
        self.perturbation = perturb(self.model, desc, perturbation) if perturbation else None
        self.data = mujoco.MjData(self.model)
        self.map = StateMap(pin_model, self.model, desc.actuated_joints)
        self.timestep = timestep
        m = self.model
        self.floor_id = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, FLOOR_GEOM)
        self.foot_body = {
            c.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, c.parent_link) for c in desc.contacts
        }
        self.site_id = {c.name: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, c.name) for c in desc.contacts}
        self.base_body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, desc.base_link)
        self.ctrl_low, self.ctrl_high = m.actuator_ctrlrange[:, 0].copy(), m.actuator_ctrlrange[:, 1].copy()
        groups = desc.collision_groups or [[], []]
        group_of_body = {
            mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, link): i
            for i, g in enumerate(groups)
            for link in g
        }
        self._group_of_geom = np.array([group_of_body.get(int(b), -1) for b in m.geom_bodyid])  # -1: no group

    # --- state -------------------------------------------------------------------------
    def reset(self, q: np.ndarray, v: np.ndarray | None = None) -> None:
        mujoco.mj_resetData(self.model, self.data)
        self._pending.clear()
        self._steps = 0
        self.data.qpos[:] = self.map.qpos_from_q(q)
        self.data.qvel[:] = self.map.qvel_from_v(q, np.zeros(self.model.nv) if v is None else v)
        mujoco.mj_forward(self.model, self.data)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def state(self) -> tuple[np.ndarray, np.ndarray]:
        q = self.map.q_from_qpos(self.data.qpos)
        return q, self.map.v_from_qvel(q, self.data.qvel)

    # --- actuation ---------------------------------------------------------------------
    def set_torque(self, torque: np.ndarray) -> None:
        if torque.shape != (self.model.nu,) or not np.all(np.isfinite(torque)):
            raise ValueError(f"torque command must be {self.model.nu} finite numbers")
        if self.command_delay_steps == 0:
            self.data.ctrl[self.map.ctrl_index_of_actuator] = torque
        else:  # applied by `step` when it is due; until then the previous command acts
            self._pending.append((self._steps + self.command_delay_steps, np.array(torque, float)))

    def set_external_force(self, body: str, force_world: np.ndarray) -> None:
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, body)
        if bid < 0:
            raise KeyError(f"no body {body!r}")
        self.data.xfrc_applied[bid, :3] = force_world

    def step(self, n: int = 1) -> None:
        """Advance n physics steps, then bring positions, CoM and velocities in `data` up to the new
        state (mj_step leaves them at the state before integration), so every measurement read
        afterwards refers to the state the controller will see. With a command delay, each step
        first applies the commands that have become due."""
        if self.command_delay_steps == 0:
            mujoco.mj_step(self.model, self.data, nstep=n)
            self._steps += n
        else:
            for _ in range(n):
                while self._pending and self._pending[0][0] <= self._steps:
                    self.data.ctrl[self.map.ctrl_index_of_actuator] = self._pending.popleft()[1]
                mujoco.mj_step(self.model, self.data)
                self._steps += 1
        self.sync_kinematics()

    def sync_kinematics(self) -> None:
        sync_kinematics(self.model, self.data)

    # --- measurements ------------------------------------------------------------------
    def com(self) -> np.ndarray:
        return self.data.subtree_com[self.base_body].copy()

    def body_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        bid = mujoco.mj_name2id(self.model, mujoco.mjtObj.mjOBJ_BODY, name)
        return self.data.xpos[bid].copy(), self.data.xmat[bid].reshape(3, 3).copy()

    def site_pose(self, name: str) -> tuple[np.ndarray, np.ndarray]:
        sid = self.site_id[name]
        return self.data.site_xpos[sid].copy(), self.data.site_xmat[sid].reshape(3, 3).copy()

    def leg_contacts(self) -> int:
        """Number of active MuJoCo contacts between the two collision groups (legs)."""
        n = self.data.ncon
        if n == 0:
            return 0
        group = self._group_of_geom
        a, b = group[self.data.contact.geom1], group[self.data.contact.geom2]
        return int(np.count_nonzero((a >= 0) & (b >= 0) & (a != b)))

    def foot_contacts(self) -> tuple[dict[str, np.ndarray], int]:
        """Measured floor contacts: (per-contact world wrench [f; m about the sole site], number of
        floor contacts on bodies that are not feet). Vectorized over MuJoCo's contact list (this
        runs at the control rate in the gateway)."""
        m, d = self.model, self.data
        wrenches = {name: np.zeros(6) for name in self.foot_body}
        n = d.ncon
        if n == 0:
            return wrenches, 0
        con = d.contact
        g1, g2 = con.geom1, con.geom2  # MuJoCo's contact list has ncon rows
        on_floor = (g1 == self.floor_id) | (g2 == self.floor_id)
        if not on_floor.any():
            return wrenches, 0
        idx = np.flatnonzero(on_floor)
        f6 = np.empty((idx.size, 6))
        for row, i in enumerate(idx):
            mujoco.mj_contactForce(m, d, int(i), f6[row])
        sign = np.where(g1[idx] == self.floor_id, 1.0, -1.0)  # force on the robot
        robot_geom = np.where(g1[idx] == self.floor_id, g2[idx], g1[idx])
        frames = con.frame[idx].reshape(-1, 3, 3)
        f_world = sign[:, None] * np.einsum(
            "kij,ki->kj", frames, f6[:, :3]
        )  # frame rows are the contact axes
        body = m.geom_bodyid[robot_geom]
        pos = con.pos[idx]
        others = idx.size
        for name, bid in self.foot_body.items():
            mine = body == bid
            if not mine.any():
                continue
            others -= int(np.count_nonzero(mine))
            f, r = f_world[mine], pos[mine] - d.site_xpos[self.site_id[name]]
            moment = np.column_stack(
                (
                    r[:, 1] * f[:, 2] - r[:, 2] * f[:, 1],
                    r[:, 2] * f[:, 0] - r[:, 0] * f[:, 2],
                    r[:, 0] * f[:, 1] - r[:, 1] * f[:, 0],
                )
            )
            wrenches[name][:3] = f.sum(axis=0)
            wrenches[name][3:] = moment.sum(axis=0)
        return wrenches, others
