"""A simulated robot that is not its model: seeded changes to the MuJoCo model only.

The controller keeps the nominal description; the simulator's model is changed after it is built:
every body's mass and inertia scaled by (1 + e), e ~ U(−mass_scale, mass_scale); every body's
centre of mass moved by U(−com_offset_m, com_offset_m) per axis; every actuated joint given dry
friction U(0, joint_friction_nm) N m; the drives' armature (the description's `drive_armature`,
which the controller knows, plus, with `unmodeled_armature`, its `unmodeled_drive_armature`:
G1's rotor inertia, which its URDF and so the controller's model lack) scaled by
U(1 − armature_scale, 1 + armature_scale); optionally every drive's torque constant scaled by
U(1 − torque_constant_scale, 1 + torque_constant_scale) (its actuator gear: the torque it makes
for the one commanded, which is what a robot's `tau_est` reports). The same seed gives the same
robot. Measurements that judge the run (the summary's CoM, contact wrenches) come from this
perturbed model: it is the robot.
"""

from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field


class SimPerturbation(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)
    seed: int = Field(0, ge=0)
    mass_scale: float = Field(0.1, ge=0, le=0.5, description="relative, per body")
    com_offset_m: float = Field(0.01, ge=0, le=0.05, description="per body and axis, m")
    joint_friction_nm: float = Field(0.2, ge=0, le=5.0, description="dry friction per actuated joint, N m")
    unmodeled_armature: bool = Field(
        True, description="add the description's unmodeled_drive_armature (G1: its drives' rotor inertia)"
    )
    armature_scale: float = Field(0.2, ge=0, le=1.0, description="relative, per drive")
    torque_constant_scale: float = Field(
        0.0, ge=0, le=0.3, description="relative, per drive: the torque it makes for the one commanded"
    )


def perturb(model, desc, p: SimPerturbation) -> dict:
    """Apply `p` to a MuJoCo model built from the description `desc`, in place; returns what was
    applied (for the log)."""
    import mujoco

    rng = np.random.default_rng(p.seed)
    bodies = np.arange(1, model.nbody)  # not the world
    scale = 1.0 + rng.uniform(-p.mass_scale, p.mass_scale, len(bodies))
    model.body_mass[bodies] *= scale
    model.body_inertia[bodies] *= scale[:, None]
    model.body_ipos[bodies] += rng.uniform(-p.com_offset_m, p.com_offset_m, (len(bodies), 3))
    dofs = np.array(
        [
            model.jnt_dofadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]
            for j in desc.actuated_joints
        ]
    )
    model.dof_frictionloss[dofs] = rng.uniform(0.0, p.joint_friction_nm, len(dofs))
    if p.unmodeled_armature:  # no draw: the seeds give the same robot with and without it
        dof_of = dict(zip(desc.actuated_joints, dofs))
        for j, a in desc.unmodeled_armature().items():
            model.dof_armature[dof_of[j]] += a
    model.dof_armature[dofs] *= rng.uniform(1.0 - p.armature_scale, 1.0 + p.armature_scale, len(dofs))
    if p.torque_constant_scale:  # drawn last: the draws above stay those of the same seed without it
        kt = rng.uniform(1.0 - p.torque_constant_scale, 1.0 + p.torque_constant_scale, model.nu)
        model.actuator_gear[:, 0] *= kt
    data = mujoco.MjData(model)
    mujoco.mj_setConst(model, data)
    return {
        "seed": p.seed,
        "mass_kg": round(float(model.body_mass.sum()), 4),
        "mass_scale_range": [round(float(scale.min()), 4), round(float(scale.max()), 4)],
    }
