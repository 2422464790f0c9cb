"""Pinocchio (controller) and MuJoCo (simulator) describe the same robot, to 1e-9."""

import mujoco
import numpy as np
import pinocchio as pin
import pytest

from safewbc.robot.conventions import StateMap
from safewbc.robot.loader import build_mujoco
from safewbc.robot.model import LOCAL, WORLD_ALIGNED, RobotModel

TOL = 1e-9


@pytest.fixture(scope="module")
def pair(g1_desc):
    robot = RobotModel(g1_desc)
    mj = build_mujoco(g1_desc)
    return robot, mj, mujoco.MjData(mj), StateMap(robot.model, mj, g1_desc.actuated_joints)


def random_states(robot, n=5, seed=0):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = pin.randomConfiguration(robot.model, -np.ones(robot.nq), np.ones(robot.nq))
        q[:3] = rng.uniform(-1, 1, 3)
        yield q, rng.normal(size=robot.nv)


def test_state_round_trip(pair):
    robot, mj, d, sm = pair
    for q, v in random_states(robot):
        assert np.allclose(sm.q_from_qpos(sm.qpos_from_q(q)), q, atol=1e-15)
        assert np.allclose(sm.v_from_qvel(q, sm.qvel_from_v(q, v)), v, atol=1e-15)


def test_kinematics_and_dynamics_agree(pair):
    robot, mj, d, sm = pair
    for q, v in random_states(robot):
        d.qpos[:] = sm.qpos_from_q(q)
        d.qvel[:] = sm.qvel_from_v(q, v)
        d.qacc[:] = 0
        mujoco.mj_forward(mj, d)
        robot.update(q, v)
        T = sm.velocity_map(q)
        # bodies: every MuJoCo body has a Pinocchio BODY frame of the same name
        for b in range(1, mj.nbody):
            name = mujoco.mj_id2name(mj, mujoco.mjtObj.mjOBJ_BODY, b)
            fid = robot.frame_id(name)
            oMf = robot.placement(fid)
            assert np.allclose(oMf.translation, d.xpos[b], atol=TOL), name
            assert np.allclose(oMf.rotation, d.xmat[b].reshape(3, 3), atol=TOL), name
            # world-aligned Jacobian of the body origin: J_pin = J_mj T
            jp, jr = np.zeros((3, mj.nv)), np.zeros((3, mj.nv))
            mujoco.mj_jacBody(mj, d, jp, jr, b)
            J = robot.frame_jacobian(fid, WORLD_ALIGNED)
            assert np.allclose(J[:3], jp @ T, atol=TOL), name
            assert np.allclose(J[3:], jr @ T, atol=TOL), name
            # drift J̇ v: MuJoCo's qacc that corresponds to v̇_pin = 0 is qacc_lin = R (ω × v_lin)
            jdp, jdr = np.zeros((3, mj.nv)), np.zeros((3, mj.nv))
            mujoco.mj_jacDot(mj, d, jdp, jdr, d.xpos[b], b)
            qacc0 = np.zeros(mj.nv)
            qacc0[:3] = sm.base_rotation(q) @ np.cross(v[3:6], v[:3])
            qvel = d.qvel
            a_lin = jdp @ qvel + jp @ qacc0
            a_ang = jdr @ qvel + jr @ qacc0
            drift = robot.frame_drift(fid, WORLD_ALIGNED)
            assert np.allclose(drift[:3], a_lin, atol=1e-8 * max(1, np.abs(a_lin).max())), name
            assert np.allclose(drift[3:], a_ang, atol=1e-8 * max(1, np.abs(a_ang).max())), name
        # sole sites are the description's contact frames
        for c in robot.desc.contacts:
            sid = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_SITE, c.name)
            assert np.allclose(
                robot.placement(robot.frame_id(c.name)).translation, d.site_xpos[sid], atol=TOL
            )
        # centre of mass, mass matrix and nonlinear effects
        assert np.allclose(robot.com(), d.subtree_com[1], atol=TOL)
        Jc = np.zeros((3, mj.nv))
        mujoco.mj_jacSubtreeCom(mj, d, Jc, 1)
        assert np.allclose(robot.com_jacobian(), Jc @ T, atol=TOL)
        Mmj = np.zeros((mj.nv, mj.nv))
        mujoco.mj_fullM(mj, d, Mmj)
        assert np.allclose(robot.M, T.T @ Mmj @ T, atol=TOL)
        # nle: tau_pin = T^T tau_mj, plus M times the frame-rotation acceleration term
        nle_mj = T.T @ (d.qfrc_bias + Mmj @ qacc0)
        assert np.allclose(robot.h, nle_mj, atol=TOL * max(1, np.abs(nle_mj).max()))
        assert robot.h.shape == (robot.nv,)


def test_contact_drift_local_frame(pair):
    """The LOCAL spatial drift of a contact frame equals d/dt(J_local v) by finite differences."""
    robot, mj, d, sm = pair
    fid = robot.frame_id("left_sole")
    for q, v in random_states(robot, n=3, seed=3):
        a = np.random.default_rng(1).normal(size=robot.nv)
        dt = 1e-7
        robot.update(q, v)
        J0 = robot.frame_jacobian(fid, LOCAL).copy()
        pred = J0 @ a + robot.frame_drift(fid, LOCAL)
        q1 = pin.integrate(robot.model, q, v * dt + 0.5 * a * dt * dt)
        v1 = v + a * dt
        robot.update(q1, v1)
        fd = (robot.frame_jacobian(fid, LOCAL) @ v1 - J0 @ v) / dt
        assert np.allclose(pred, fd, atol=1e-4 * max(1, np.abs(fd).max()))
