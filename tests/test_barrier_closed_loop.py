"""Barriers in closed loop on G1 in MuJoCo (paper IV-B), judged from the simulated state."""

import numpy as np
import pinocchio as pin

from safewbc.barrier_specs import ComHeightSpec
from safewbc.control.barriers import ecbf_gains
from safewbc.control.controller import WholeBodyController
from safewbc.control.references import References, TaskReference
from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import make_config
from safewbc.safety.measured_barriers import MeasuredBarriers
from safewbc.sim.mujoco_sim import MujocoSimulator


def test_arms_left_fist_held_right_fist_crosses(tmp_path):
    res = run_scenario(make_config("arms", duration=5.0), tmp_path)
    s = res.summary
    b = s.barriers
    assert not s.fell and s.qp_failures == 0
    assert b["left_fist_height"].h_min >= -0.001  # enforced: held within 1 mm (MuJoCo)
    assert b["right_fist_height"].h_min <= -0.02  # observed: the reference carries it past
    assert max(s.tasks.com.rmse) <= 0.005
    assert max(s.tasks.torso.rmse) <= 0.02
    assert (tmp_path / "barriers.png").exists()


def test_arms_reference_crosses_threshold_by_3cm(g1_desc):
    """The chosen fist limit is such that the reference alone would carry the fist >= 3 cm past it."""
    cfg = make_config("arms")
    from safewbc.experiments.arms import ArmsPlanner
    from safewbc.robot.model import RobotModel

    robot = RobotModel(g1_desc)
    planner = ArmsPlanner(cfg, robot)
    q = planner.q0.copy()
    idx = robot.joint_q_indices(g1_desc.arm_joints)
    fist, base = robot.frame_id(cfg.fist_frame_left), robot.frame_id(cfg.base_frame)
    zmax = -np.inf
    for t in np.linspace(cfg.settle_s, cfg.settle_s + cfg.period, 200):
        q[idx] = planner.arms_reference(t).pos
        pin.framesForwardKinematics(robot.model, robot.data, q)
        zmax = max(zmax, robot.data.oMf[base].actInv(robot.data.oMf[fist].translation)[2])
    assert zmax >= cfg.fist_limit + 0.03


def test_squat_with_com_floor(tmp_path):
    res = run_scenario(make_config("squat_com_floor", duration=6.0), tmp_path)
    s = res.summary
    assert not s.fell and s.qp_failures == 0
    floor = s.barriers["com_floor"]
    assert floor.h_min >= -0.001
    # the reference really goes below the floor
    spec_floor = res.recorder.specs[0].min
    assert min(x.com_ref[2] for x in res.recorder.samples) < spec_floor - 0.01
    away = s.tasks.com_away_from_floor
    assert away.samples > 100 and max(away.rmse) <= 0.005


def _feet_nullspace(robot, rng):
    J = np.vstack(
        [
            robot.frame_jacobian(robot.frame_id(c), pin.ReferenceFrame.LOCAL)
            for c in ("left_sole", "right_sole")
        ]
    )
    N = np.eye(robot.nv) - np.linalg.pinv(J) @ J
    return N @ rng.normal(0, 0.1, robot.nv)


def test_forward_invariance_on_the_robot(g1_desc):
    """From random initial states inside {h >= 0} (CoM above a floor, moving), with a CoM reference
    that pulls through the floor, the measured h stays >= 0 and above the Theorem-1 bound."""
    rng = np.random.default_rng(4)
    dt_ctrl = 0.002
    for trial in range(4):
        ctrl0 = WholeBodyController(g1_desc)
        r = ctrl0.robot
        q0 = r.standing_configuration()
        r.update(q0, np.zeros(r.nv))
        v0 = _feet_nullspace(r, rng)
        r.update(q0, v0)
        z0, vz0 = r.com()[2], r.com_velocity()[2]
        floor = z0 - rng.uniform(0.01, 0.04)
        spec = ComHeightSpec(name="floor", min=float(floor), poles=[8.0, 8.0], auto_poles=True)
        ctrl = WholeBodyController(g1_desc, robot=r, barriers=[spec])
        sim = MujocoSimulator(g1_desc, r.model)
        sim.reset(q0, v0)
        measured = MeasuredBarriers(
            sim.model,
            [spec],
            g1_desc.torso_frame,
            g1_desc.base_link,
            g1_desc.actuated_joints,
            [c.name for c in g1_desc.contacts],
        )
        c0 = r.com().copy()
        hs, bounds = [], []
        eta0 = np.array([z0 - floor, vz0])
        for k in range(300):
            q, v = sim.state()
            refs = References(
                contacts=("left_sole", "right_sole"),
                com=TaskReference(c0 - [0, 0, 0.12]),
                torso=TaskReference(np.zeros(3)),
            )
            out = ctrl.compute(q, v, refs)
            assert out.ok, out.status
            if k == 0:
                poles = ctrl.barriers[0].poles
                K = ecbf_gains(poles)
                Acl = np.array([[0, 1.0], [-K[0], -K[1]]])
            sim.set_torque(out.torque)
            sim.step(2)
            t = (k + 1) * dt_ctrl
            hs.append(measured.evaluate(sim.data)["floor"])
            w, V = np.linalg.eig(Acl)
            bounds.append((V @ np.diag(np.exp(w * t)) @ np.linalg.inv(V) @ eta0)[0].real)
        hs, bounds = np.array(hs), np.array(bounds)
        assert hs.min() >= -0.001, (trial, hs.min())
        assert np.all(hs >= bounds - 0.001), (trial, (hs - bounds).min())
        assert hs[-1] < 0.01  # the reference did push the CoM to the floor
