"""A simulated robot that is not its model: seeded, bounded, only in the simulator; and drive
armature from the description in both the simulator and the controller's model."""

import numpy as np
import pytest

from safewbc.experiments import make_config
from safewbc.robot.description import RobotDescription
from safewbc.robot.loader import build_mujoco
from safewbc.robot.model import RobotModel
from safewbc.sim.mujoco_sim import MujocoSimulator
from safewbc.sim.perturbation import SimPerturbation


def test_the_perturbation_is_seeded_bounded_and_simulator_only(g1_desc):
    robot = RobotModel(g1_desc)
    nominal = build_mujoco(g1_desc)
    p = SimPerturbation(seed=3, mass_scale=0.1, com_offset_m=0.01, joint_friction_nm=0.2)
    a = MujocoSimulator(g1_desc, robot.model, perturbation=p).model
    b = MujocoSimulator(g1_desc, robot.model, perturbation=p).model
    c = MujocoSimulator(g1_desc, robot.model, perturbation=SimPerturbation(seed=4)).model
    np.testing.assert_array_equal(a.body_mass, b.body_mass)  # same seed, same robot
    assert not np.array_equal(a.body_mass, c.body_mass)
    heavy = nominal.body_mass > 0  # massless bodies stay massless
    ratio = a.body_mass[heavy] / nominal.body_mass[heavy]
    assert np.all((ratio >= 0.9 - 1e-12) & (ratio <= 1.1 + 1e-12)) and np.ptp(ratio) > 0.05
    assert np.max(np.abs(a.body_ipos - nominal.body_ipos)) <= 0.01 + 1e-12
    friction = a.dof_frictionloss[6:]
    assert np.all((friction >= 0) & (friction <= 0.2)) and friction.max() > 0.1
    # the controller's model is untouched
    assert robot.mass == pytest.approx(float(nominal.body_mass.sum()), rel=1e-9)


def test_perturbation_is_a_run_setting():
    cfg = make_config("squat", ["sim_perturbation={seed: 2, mass_scale: 0.05}"])
    assert cfg.sim_perturbation == SimPerturbation(seed=2, mass_scale=0.05)
    with pytest.raises(Exception, match="mass_scale"):
        make_config("squat", ["sim_perturbation={mass_scale: 2}"])


def test_drive_armature_reaches_both_models_alike(g1_desc):
    data = g1_desc.model_dump()
    data["drive_armature"] = [{"joints": ["left_knee_joint", "right_knee_joint"], "armature": 0.02}]
    desc = RobotDescription.model_validate(data)
    robot, mj = RobotModel(desc), build_mujoco(desc)
    knee_v = robot.joint_v_indices(["left_knee_joint"])[0]
    assert robot.model.armature[knee_v] == 0.02 and mj.dof_armature[knee_v] == 0.02
    assert np.count_nonzero(robot.model.armature) == np.count_nonzero(mj.dof_armature) == 2


def test_torque_constants_change_only_when_asked_and_leave_the_other_draws(g1_desc):
    robot = RobotModel(g1_desc)
    plain = MujocoSimulator(g1_desc, robot.model, perturbation=SimPerturbation(seed=5)).model
    kt = MujocoSimulator(
        g1_desc, robot.model, perturbation=SimPerturbation(seed=5, torque_constant_scale=0.05)
    ).model
    np.testing.assert_array_equal(plain.actuator_gear[:, 0], 1.0)  # off by default
    gear = kt.actuator_gear[:, 0]
    assert np.all((gear >= 0.95 - 1e-12) & (gear <= 1.05 + 1e-12)) and np.ptp(gear) > 0.02
    np.testing.assert_array_equal(plain.body_mass, kt.body_mass)  # the same robot otherwise
    np.testing.assert_array_equal(plain.dof_frictionloss, kt.dof_frictionloss)


def test_the_unmodeled_armature_reaches_the_simulator_only(g1_desc):
    """G1's rotor inertia (the description's unmodeled_drive_armature) is in a perturbed simulator,
    scaled per drive, and in neither the nominal simulator nor the controller's model."""
    robot = RobotModel(g1_desc)
    extra = g1_desc.unmodeled_armature()
    assert extra and all(0.003 <= a <= 0.03 for a in extra.values())
    knee_v = robot.joint_v_indices(["left_knee_joint"])[0]
    nominal = MujocoSimulator(g1_desc, robot.model).model
    p = SimPerturbation(seed=1, armature_scale=0.2)
    perturbed = MujocoSimulator(g1_desc, robot.model, perturbation=p).model
    without = MujocoSimulator(
        g1_desc, robot.model, perturbation=p.model_copy(update={"unmodeled_armature": False})
    )
    assert nominal.dof_armature[knee_v] == 0.0 and robot.model.armature[knee_v] == 0.0
    ratio = perturbed.dof_armature[knee_v] / extra["left_knee_joint"]
    assert 0.8 - 1e-12 <= ratio <= 1.2 + 1e-12 and ratio != 1.0
    assert np.count_nonzero(perturbed.dof_armature) == len(extra)
    assert np.count_nonzero(without.model.dof_armature) == 0
    # the same seed draws the same masses with and without it
    np.testing.assert_array_equal(perturbed.body_mass, without.model.body_mass)
