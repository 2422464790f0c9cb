"""The controller's rigid-body model: one Pinocchio model, updated once per control tick.

`RobotModel.update(q, v)` runs the whole kinematic/dynamic pipeline once; everything a task,
constraint or barrier needs afterwards (mass matrix, nonlinear effects, frame Jacobians and their
drift terms J̇q̇, CoM quantities) is read from that cache, so a tick never repeats kinematics.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from .description import RobotDescription
from .loader import build_pinocchio, robot_source

LOCAL = pin.ReferenceFrame.LOCAL
WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED


class RobotModel:
    """Pinocchio model + data of a floating-base robot described by a `RobotDescription`."""

    def __init__(self, desc: RobotDescription):
        self.desc = desc
        built = build_pinocchio(desc)
        self.model: pin.Model = built.model
        from .closed_chain import JointLock, LoopClosure

        # loop closures add their anchor frames to the model, so they come before createData
        self.loops = [
            LoopClosure(self.model, lc.name, lc.body_a, lc.anchor_a, lc.body_b, lc.anchor_b)
            for lc in robot_source(desc)[1]
        ]
        self.locks = [JointLock(self.model, j) for j in desc.rigid_joints]
        self.constraints = [*self.loops, *self.locks]  # the rows of J_chain (eq. 2) after the contacts'
        self.data: pin.Data = self.model.createData()
        self.nq, self.nv = self.model.nq, self.model.nv
        self.nu = len(desc.actuated_joints)
        self.contact_frame_ids = {c.name: fid for c, fid in zip(desc.contacts, built.contact_frame_ids)}
        self.actuated_v_index = np.array(
            [self.model.joints[self.model.getJointId(j)].idx_v for j in desc.actuated_joints]
        )
        self.torque_limit = np.asarray(self.model.effortLimit)[self.actuated_v_index].copy()
        self.mass = float(sum(i.mass for i in self.model.inertias))
        # B maps motor torques (description order) to generalized forces (paper eq. 1)
        self.B = np.zeros((self.nv, self.nu))
        self.B[self.actuated_v_index, np.arange(self.nu)] = 1.0
        self._zero_v = np.zeros(self.nv)
        self.q = pin.neutral(self.model)
        self.v = np.zeros(self.nv)
        self._cache: dict = {}
        # Pinocchio's std::vector members, bound once (each `data.oMf` access builds a wrapper)
        self._oMf, self._com, self._vcom, self._acom = (
            self.data.oMf,
            self.data.com,
            self.data.vcom,
            self.data.acom,
        )
        # Two properties of the installed Pinocchio, checked once at a random state: whether crba
        # fills the whole mass matrix, and whether computeAllTerms leaves the accelerations at
        # q̈ = 0 in data.a (Pinocchio 4.1 does: then `update` needs no extra forwardKinematics).
        q_rand = pin.randomConfiguration(self.model, -np.ones(self.nq), np.ones(self.nq))
        v_rand = np.linspace(-1.0, 1.0, self.nv)
        M_held = self.data.M  # taken before the pass: a view of data.M follows it, a copy does not
        pin.computeAllTerms(self.model, self.data, q_rand, v_rand)
        self._symmetric_M = bool(np.allclose(self.data.M, self.data.M.T))
        reference = self.model.createData()
        pin.forwardKinematics(self.model, reference, q_rand, v_rand, self._zero_v)
        self._drift_from_all_terms = all(
            np.allclose(a.vector, b.vector, rtol=0.0, atol=1e-12) for a, b in zip(self.data.a, reference.a)
        )
        # M: with a full (symmetric) crba result, a view of Pinocchio's own matrix (no copy per
        # tick); like a copy filled in place, its values are those of the last `update`. A view
        # only if the bindings return Pinocchio's buffer itself: the array held across the pass
        # above shares memory with a fresh `data.M` and shows the pass's result.
        self._M_is_view = (
            self._symmetric_M
            and np.shares_memory(M_held, self.data.M)
            and np.array_equal(M_held, self.data.M)
        )
        self.M = self.data.M if self._M_is_view else np.zeros((self.nv, self.nv))
        self.h = self.data.nle  # a view of Pinocchio's buffer: C q̇ + G after every `update`

    # --- indices and frames ---------------------------------------------------------------
    def frame_id(self, name: str) -> int:
        if name in self.contact_frame_ids:
            return self.contact_frame_ids[name]
        if not self.model.existFrame(name):
            raise KeyError(f"robot {self.desc.name!r} has no frame {name!r}")
        return self.model.getFrameId(name)

    def _joint_indices(self, joints: list[str], attr: str) -> np.ndarray:
        out = []
        for j in joints:
            if not self.model.existJointName(j):
                raise KeyError(f"robot {self.desc.name!r} has no joint {j!r}")
            out.append(getattr(self.model.joints[self.model.getJointId(j)], attr))
        return np.array(out, dtype=int)

    def joint_v_indices(self, joints: list[str]) -> np.ndarray:
        return self._joint_indices(joints, "idx_v")

    def joint_q_indices(self, joints: list[str]) -> np.ndarray:
        return self._joint_indices(joints, "idx_q")

    # --- nominal state ----------------------------------------------------------------------
    def standing_configuration(self) -> np.ndarray:
        """Nominal posture of the description (its loops closed by the passive joints,
        `close_loops`), base lowered so the lowest sole touches z = 0."""
        q = pin.neutral(self.model)
        for j, val in self.desc.nominal_posture.items():
            q[self.joint_q_indices([j])[0]] = val
        q = self.close_loops(q)
        pin.framesForwardKinematics(self.model, self.data, q)
        q[2] -= min(self.data.oMf[fid].translation[2] for fid in self.contact_frame_ids.values())
        return q

    def close_loops(self, q: np.ndarray, tol: float = 1e-8, max_iter: int = 50) -> np.ndarray:
        """`q` with its passive joints (neither the floating base, actuated nor rigid) moved so that
        every loop closure holds, n(q) = 0 of eq. (2): Gauss-Newton on the loops' rows, each step
        the smallest move of those joints in the directions the loops fix (least squares, rows may
        be dependent), at most 0.2 rad and halved until the error falls; the base, the actuated
        and the rigid joints keep their values. Without loops, `q` itself (a copy). A ValueError
        names the residual it cannot close."""
        q = np.array(q, dtype=float)
        if not self.loops:
            return q
        m, d = self.model, self.model.createData()
        held = [lk.v_index for lk in self.locks]  # rigid joints keep their value too
        passive = np.setdiff1d(np.arange(6, self.nv), [*self.actuated_v_index, *held])
        dv = np.zeros(self.nv)

        def residual() -> np.ndarray:  # of the placements in `d`
            return np.concatenate([lp.error(d) for lp in self.loops])

        for _ in range(max_iter):
            pin.computeJointJacobians(m, d, q)
            pin.updateFramePlacements(m, d)
            err = residual()
            if np.linalg.norm(err) < tol:
                return q
            J = np.vstack([lp.jacobian(m, d) for lp in self.loops])[:, passive]
            dv[passive] = np.linalg.lstsq(J, -err, rcond=1e-6)[0]  # directions the loops fix
            if (n := np.linalg.norm(dv)) > 0.2:  # at most 0.2 rad a step, halved until the error falls
                dv *= 0.2 / n
            for _ in range(20):
                trial = pin.integrate(m, q, dv)
                pin.framesForwardKinematics(m, d, trial)
                if np.linalg.norm(residual()) < np.linalg.norm(err):
                    break
                dv *= 0.5
            q = trial
        raise ValueError(
            f"robot {self.desc.name!r}: the passive joints cannot close its loops from this posture "
            f"(residual {np.linalg.norm(err):.3g} m after {max_iter} steps)"
        )

    def standing_com(self) -> np.ndarray:
        """CoM of the standing configuration (scenario defaults such as a CoM floor refer to it)."""
        q = self.standing_configuration()
        return pin.centerOfMass(self.model, self.model.createData(), q).copy()

    # --- per-tick update ----------------------------------------------------------------------
    def update(self, q: np.ndarray, v: np.ndarray) -> None:
        """Run the full pipeline once: M, h = C q̇ + G, joint Jacobians, CoM, drift accelerations."""
        m, d = self.model, self.data
        self.q, self.v = q, v
        pin.computeAllTerms(m, d, q, v)  # M, nle, joint Jacobians, com, vcom, Jcom
        if not self._drift_from_all_terms:  # accelerations at q̈ = 0 -> drift terms
            pin.forwardKinematics(m, d, q, v, self._zero_v)
        pin.centerOfMass(m, d, pin.KinematicLevel.ACCELERATION, False)  # acom = J̇_com q̇ from d.a
        pin.updateFramePlacements(m, d)
        if not self._M_is_view:
            if self._symmetric_M:
                np.copyto(self.M, d.M)
            else:  # Pinocchio versions whose crba fills only the upper triangle
                self.M[:] = np.triu(d.M) + np.triu(d.M, 1).T
        self._cache.clear()

    def update_kinematics(self, q: np.ndarray) -> None:
        """Frame placements and Jacobians at q only (no dynamics pass): for a user of the kinematics
        alone (the base-state estimator). M, h, the CoM and the drifts are not computed: they are
        invalid until the next `update`."""
        m, d = self.model, self.data
        self.q, self.v = q, None
        pin.computeJointJacobians(m, d, q)  # forward kinematics and the joint Jacobians
        pin.updateFramePlacements(m, d)
        self._cache.clear()

    def com(self) -> np.ndarray:
        return self._com[0]

    def com_velocity(self) -> np.ndarray:
        return self._vcom[0]

    def com_jacobian(self) -> np.ndarray:
        return self.data.Jcom

    def com_drift(self) -> np.ndarray:
        """J̇_com q̇ (CoM acceleration at q̈ = 0)."""
        return self._acom[0]

    def placement(self, fid: int) -> pin.SE3:
        return self._oMf[fid]

    def frame_jacobian(self, fid: int, ref=WORLD_ALIGNED) -> np.ndarray:
        key = ("J", fid, ref)
        J = self._cache.get(key)
        if J is None:
            J = pin.getFrameJacobian(self.model, self.data, fid, ref)
            self._cache[key] = J
        return J

    def frame_drift(self, fid: int, ref=WORLD_ALIGNED) -> np.ndarray:
        """J̇ q̇ of a frame: its acceleration at q̈ = 0.

        LOCAL: spatial acceleration (derivative of the body twist; used for rigid contacts, eq. 3).
        LOCAL_WORLD_ALIGNED: classical acceleration of the origin + angular acceleration, i.e. the
        time derivative of [ṗ; ω] in world axes (used for task outputs, eq. 12).
        """
        key = ("dJ", fid, ref)
        a = self._cache.get(key)
        if a is None:
            if ref == LOCAL:
                a = pin.getFrameAcceleration(self.model, self.data, fid, LOCAL).vector
            else:
                a = pin.getFrameClassicalAcceleration(self.model, self.data, fid, ref).vector
            self._cache[key] = a
        return a
