"""A gateway that applies commands late: the simulator's deterministic delay, the controller's
prediction of the state its command meets, and what both do to G1 in MuJoCo."""

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pinocchio as pin
import pytest

from safewbc.control.prediction import CommandDelayPredictor
from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import ConfigError, make_config
from safewbc.robot.model import RobotModel
from safewbc.sim.mujoco_sim import MujocoSimulator


def test_a_command_takes_effect_the_configured_number_of_physics_steps_later(g1_desc):
    robot = RobotModel(g1_desc)
    sim = MujocoSimulator(g1_desc, robot.model, 1e-3, command_delay_steps=3)
    sim.reset(robot.standing_configuration())
    tau = np.linspace(-1.0, 1.0, robot.nu)
    sim.set_torque(tau)
    applied = []
    for _ in range(5):
        sim.step(1)
        applied.append(bool(np.any(sim.data.ctrl != 0.0)))
    assert applied == [False, False, False, True, True]  # steps 0-2 still ran the previous command
    assert np.allclose(sorted(sim.data.ctrl), sorted(tau))
    with pytest.raises(ValueError, match="whole number"):
        MujocoSimulator(g1_desc, robot.model, 1e-3, command_delay_steps=-1)


def test_the_predictor_integrates_the_last_commanded_acceleration(g1_desc):
    model = RobotModel(g1_desc).model
    q = pin.neutral(model)
    v = np.linspace(-0.5, 0.5, model.nv)
    a = np.linspace(1.0, -1.0, model.nv)
    p = CommandDelayPredictor(model, 0.004)
    assert p.predict(q, v) == (q, v)  # nothing executed yet: the measured state
    p.executed(a)
    qh, vh = p.predict(q, v)
    assert np.allclose(vh, v + 0.004 * a)
    assert np.allclose(pin.difference(model, q, qh), 0.004 * v + 0.5 * 0.004**2 * a)
    p.executed(None)  # a fallback: its acceleration is unknown
    assert p.predict(q, v) == (q, v)
    with pytest.raises(ValueError, match="seconds"):
        CommandDelayPredictor(model, float("nan"))
    with pytest.raises(ConfigError):
        make_config("squat", [], command_delay_steps=-2)


def test_a_delay_learnt_at_run_time_is_compensated_as_a_configured_one(g1_desc):
    """`set_command_delay` (the wbc follows the gateway's measurement): from then on the same
    commands as a controller built with that delay; back to 0, nothing predicted."""
    from safewbc.control.controller import WholeBodyController
    from safewbc.control.references import References, TaskReference

    built = WholeBodyController(g1_desc, control_dt=0.002, command_delay_s=0.004)
    learnt = WholeBodyController(g1_desc, control_dt=0.002)
    plain = WholeBodyController(g1_desc, control_dt=0.002)
    r = built.robot
    q, v = r.standing_configuration(), np.linspace(-0.05, 0.05, r.nv)
    r.update(q, v)
    refs = References(("left_sole", "right_sole"), TaskReference(r.com() + 0.01), TaskReference(np.zeros(3)))
    learnt.set_command_delay(0.004)
    for _ in range(3):
        a, b = built.compute(q, v, refs), learnt.compute(q, v, refs)
        assert np.array_equal(a.torque, b.torque)
    assert learnt.swing_joint_feedback.latency == built.swing_joint_feedback.latency == 0.001 + 0.004
    learnt.set_command_delay(0.0)  # the state passes unpredicted, the joint loops at dt/2
    assert learnt.predictor.predict(q, v) == (q, v)
    assert learnt.swing_joint_feedback.latency == plain.swing_joint_feedback.latency == 0.001
    for bad in (-0.001, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="command delay"):
            learnt.set_command_delay(bad)


def _delayed_push(case):
    delay, compensate = case
    cfg = make_config("push", [], push_force=30.0, command_delay_steps=delay, delay_compensation=compensate)
    return run_scenario(cfg, None, plots=False).summary


def test_control_periods_of_delay_are_survived_with_the_prediction():
    """The tuned 30 N push, commands 4 and 6 physics steps (2 and 3 control periods) late:
    solving at the predicted state keeps G1 up with no QP failure and no leg contact at both;
    solving at the measured one, it falls at one of them at least (which one is ragged: at 4
    steps it has stood since touchdowns accept a light landing, at 6 it falls)."""

    # two processes: the compensated pair, then the uncompensated 6 steps (it falls within 2 s)
    with ProcessPoolExecutor(2) as pool:
        runs = list(pool.map(_delayed_push, [(4, True), (6, True), (6, False)]))
    for s in runs[:2]:
        assert not s.fell and s.qp_failures == 0 and s.leg_collisions == 0
    assert runs[2].fell or _delayed_push((4, False)).fell  # 4 steps only if 6 stood (a full run)


def test_references_held_over_an_age_follow_their_own_trajectory():
    """`References.advanced(dt)` (the realtime wbc holds the planner's newest references from
    the state they answered to its own): exact for a trajectory of constant acceleration; a
    reference without derivatives, the swing foot's rotation, the contact schedule and the force
    bounds are held as they are; no age, the same object."""
    from safewbc.control.references import References, TaskReference

    p0, v0, a = np.array([0.1, -0.2, 0.7]), np.array([0.3, 0.05, -0.1]), np.array([-1.0, 2.0, 0.5])
    at = lambda t: TaskReference(p0 + v0 * t + 0.5 * a * t * t, v0 + a * t, a)  # noqa: E731
    rot = pin.utils.rpyToMatrix(0.1, 0.2, 0.3)
    refs = References(
        contacts=("left_sole",),
        com=at(0.0),
        torso=TaskReference(np.array([0.0, 0.1, 0.0])),  # no derivatives: a set point
        arms=TaskReference(np.ones(4), np.full(4, 0.5)),  # no acceleration: a ramp
        swing_foot={"right_sole": (at(0.0), rot)},
        contact_force_max={"right_sole": 40.0},
    )
    dt = 0.004
    held = refs.advanced(dt)
    for got in (held.com, held.swing_foot["right_sole"][0]):
        want = at(dt)
        assert np.allclose(got.pos, want.pos, atol=1e-15) and np.allclose(got.vel, want.vel, atol=1e-15)
        assert np.array_equal(got.acc, a)
    assert held.torso is refs.torso
    assert np.allclose(held.arms.pos, 1.0 + 0.5 * dt) and np.array_equal(held.arms.vel, refs.arms.vel)
    assert held.swing_foot["right_sole"][1] is rot and held.contacts == refs.contacts
    assert held.contact_force_max == refs.contact_force_max
    assert refs.advanced(0.0) is refs
    assert np.array_equal(refs.com.pos, p0)  # the original is left as it was
