"""The gateway's safe stop, without Zenoh: its torque law, its timing, and what it does to G1 in
MuJoCo when it takes over from the controller."""

from concurrent.futures import ProcessPoolExecutor

import numpy as np
import pytest

from safewbc.control.controller import WholeBodyController
from safewbc.experiments import RunSetup, make_config, make_planner
from safewbc.physics import fall_reason
from safewbc.robot.description import DescriptionError, RobotDescription, load_description
from safewbc.robot.model import RobotModel
from safewbc.safety.balance_stop import BalanceStop
from safewbc.safety.safe_stop import SafeStop, StandingGravity, StopKind, make_safe_stop
from safewbc.sim.mujoco_sim import MujocoSimulator


def test_standing_gravity_holds_g1_still_in_mujoco(g1_desc):
    """τ_g alone (no PD) keeps the standing robot at rest: eq. (1) at zero velocity and
    acceleration, measured in MuJoCo; zero torque lets it sink at once."""
    robot = RobotModel(g1_desc)
    gravity = StandingGravity(RobotModel(g1_desc))
    speeds = {}
    for name, law in (("gravity", gravity), ("zero", lambda q: np.zeros(robot.nu))):
        sim = MujocoSimulator(g1_desc, robot.model, 1e-3)
        sim.reset(robot.standing_configuration())
        for _ in range(200):
            sim.set_torque(law(sim.state()[0]))
            sim.step(1)
        speeds[name] = float(np.max(np.abs(sim.state()[1][6:])))
    assert speeds["gravity"] < 0.02, speeds
    assert speeds["zero"] > 10 * speeds["gravity"], speeds


def test_the_stop_ramps_from_the_last_command_then_follows_its_law():
    n = 3
    limit = np.full(n, 10.0)
    kp, kd, crouch = np.full(n, 100.0), np.full(n, 2.0), np.array([0.5, -0.5, 0.0])
    hold = SafeStop(StopKind.HOLD, limit, 2.0, 0.02, kp, kd, crouch, hold_s=0.5, crouch_s=2.0)
    q0, last = np.zeros(n), np.array([3.0, -3.0, 1.0])
    hold.begin(1.0, last, q0)
    np.testing.assert_allclose(hold.torque(1.0, None, q0, np.zeros(n)), last)  # no torque step
    np.testing.assert_allclose(hold.reference(1.4), q0)  # holding the fault posture
    np.testing.assert_allclose(hold.reference(3.5), crouch)  # then at the crouch, and stays
    np.testing.assert_allclose(hold.reference(9.0), crouch)
    mid = hold.reference(2.5)  # halfway through the minimum-jerk move
    np.testing.assert_allclose(mid, 0.5 * crouch)
    q, qd = np.array([0.1, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])
    expect = np.clip(kp * (crouch - q) - kd * qd, -limit, limit)  # PD only (no gravity model given)
    np.testing.assert_allclose(hold.torque(5.0, None, q, qd), expect)
    damp = SafeStop(StopKind.DAMPING, limit, 2.0, 0.02)
    damp.begin(0.0, last, q0)
    np.testing.assert_allclose(damp.torque(0.01, None, q0, qd), 0.5 * last + 0.5 * (-2.0 * qd))
    np.testing.assert_allclose(damp.torque(1.0, None, q0, 10 * qd), np.clip(-20.0 * qd, -limit, limit))


@pytest.mark.parametrize("scenario, fault_s", [("squat", 3.3), ("arms", 6.5)])
def test_hold_takes_over_from_the_controller_and_g1_stays_up(scenario, fault_s):
    """The controller runs the experiment until the fault, then the stop alone for 3.5 s (the
    hold, the move to the crouch and a second in it): measured in MuJoCo."""
    cfg = make_config(scenario)
    setup = RunSetup.of(cfg)
    robot, desc = setup.robot, setup.desc
    planner = make_planner(cfg, robot)
    ctrl = WholeBodyController(desc, robot=robot, barriers=setup.specs)
    sim = MujocoSimulator(desc, robot.model, cfg.sim_dt)
    sim.reset(planner.q0)
    stop = make_safe_stop(RobotModel(desc), StopKind.HOLD, 0.02)
    qi, vi = robot.joint_q_indices(desc.actuated_joints), robot.actuated_v_index
    torque = np.zeros(robot.nu)
    while sim.time < fault_s:
        q, v = sim.state()
        refs = planner.references(sim.time, q, v, sim.foot_contacts()[0])
        torque = ctrl.compute(q, v, refs).torque
        sim.set_torque(torque)
        sim.step(cfg.decimation)
    q, _ = sim.state()
    stop.begin(sim.time, torque, q[qi])
    while sim.time < fault_s + 3.5:
        q, v = sim.state()
        sim.set_torque(stop.torque(sim.time, q, q[qi], v[vi]))
        sim.step(1)
        wrenches, others = sim.foot_contacts()
        assert others == 0, sim.time
    q, v = sim.state()
    assert q[2] > 0.8 * planner.q0[2]
    assert all(w[2] > 50.0 for w in wrenches.values())  # on both feet
    np.testing.assert_allclose(q[qi], stop.crouch, atol=0.1)  # settled near the crouch
    assert np.max(np.abs(v)) < 0.05  # and at rest


def test_hold_needs_the_description_gains(g1_desc):
    data = g1_desc.model_dump()
    data["safe_stop"] = None
    bare = RobotModel(RobotDescription.model_validate(data))
    with pytest.raises(ValueError, match="safe_stop=damping"):
        make_safe_stop(bare, StopKind.HOLD, 0.02)
    assert make_safe_stop(bare, StopKind.DAMPING, 0.02).kind == StopKind.DAMPING


def test_the_description_gives_every_joint_exactly_one_gain(tmp_path):
    import yaml

    data = load_description("g1").model_dump(mode="json")
    data["safe_stop"]["gains"][1]["joints"] = ["left_knee_joint"]  # right knee left out
    path = tmp_path / "robot.yaml"
    path.write_text(yaml.safe_dump(data))
    with pytest.raises(DescriptionError, match="no gains for \\['right_knee_joint'\\]"):
        load_description(path)


def _walk_until(cfg, setup, planner, ctrl, sim, fault_s):
    while sim.time < fault_s:
        q, v = sim.state()
        torque = ctrl.compute(q, v, planner.references(sim.time, q, v, sim.foot_contacts()[0])).torque
        sim.set_torque(torque)
        sim.step(cfg.decimation)
    return torque


def _stop_from(case):
    """Walk to `fault_s`, then the stop `law` (hold or balance) for 4 s: (fall reason, the foot
    wrenches, (q, v), still balancing, the planner's phase at the fault)."""
    fault_s, law = case
    cfg = make_config("walk")
    setup = RunSetup.of(cfg)
    robot, desc = setup.robot, setup.desc
    qi, vi = robot.joint_q_indices(desc.actuated_joints), robot.actuated_v_index
    planner = make_planner(cfg, robot)
    ctrl = WholeBodyController(desc, robot=robot, barriers=setup.specs, control_dt=1 / cfg.control_hz)
    sim = MujocoSimulator(desc, robot.model, cfg.sim_dt)
    sim.reset(planner.q0)
    torque = _walk_until(cfg, setup, planner, ctrl, sim, fault_s)
    phase = str(planner.phase)
    stop = make_safe_stop(RobotModel(desc), StopKind.HOLD, 0.02)
    q, v = sim.state()
    balancing = law == "balance"
    if balancing:
        balance = BalanceStop(cfg, desc, setup.specs)
        balance.begin(sim.time, q, v, sim.foot_contacts()[0], planner.gait_state())
    else:
        stop.begin(sim.time, torque, q[qi])
    fell = None
    while sim.time < fault_s + 4.0 and fell is None:
        q, v = sim.state()
        if balancing:
            tau = balance.torque(sim.time, q, v, sim.foot_contacts()[0])
            assert tau is not None, balance.failed
            if balance.done(sim.time):
                balancing = False
                stop.begin(sim.time, torque, q[qi], crouch=False)
            else:
                torque = tau
                sim.set_torque(torque)
                sim.step(cfg.decimation)
                continue
        sim.set_torque(stop.torque(sim.time, q, q[qi], v[vi]))
        sim.step(1)
        fell = fall_reason(sim.foot_contacts()[1], float(sim.state()[0][2]), float(planner.q0[2]))
    return fell, sim.foot_contacts()[0], sim.state(), balancing, phase


@pytest.mark.parametrize("fault_s, phase", [(0.8, "start"), (2.43, "ss"), (3.31, "ss")])
def test_balance_stop_finishes_the_step_and_stands_where_the_hold_falls(fault_s, phase):
    """Mid-step (single support), or in the CoM shift that starts the walk, the controller
    stops. The hold alone from that state falls; the balance stop (its own planner and QP, from
    the planner's gait) lands the swing foot (or none is in the air), brings the CoM to rest and
    hands over to the hold, which keeps G1 up: measured in MuJoCo (the two in two processes)."""
    with ProcessPoolExecutor(2) as pool:
        laws = ("hold", "balance")
        results = dict(zip(laws, pool.map(_stop_from, [(fault_s, law) for law in laws])))
    assert results["hold"][4] == results["balance"][4] == phase  # the fault comes in this phase
    assert results["hold"][0] is not None  # the hold alone cannot keep a stepping robot up
    fell, wrenches, (q, v), still_balancing, _ = results["balance"]
    assert fell is None and not still_balancing
    assert all(w[2] > 50.0 for w in wrenches.values())  # on both feet
    assert np.max(np.abs(v)) < 0.05  # at rest


def test_the_gateway_starts_the_balance_stop_in_every_walking_phase():
    """Which stop the gateway begins (`Gateway._stepping`): the balance stop for any phase of a
    walking gait (the start's CoM shift included: the hold alone falls there, the test above);
    without a gait, when fewer than two feet carry load; never for a run without walking."""
    from types import SimpleNamespace

    from services.sim.gateway import Gateway

    walking = SimpleNamespace(balance=object(), loaded_force=30.0)
    both = {"left_sole": np.array([0, 0, 150.0, 0, 0, 0]), "right_sole": np.array([0, 0, 150.0, 0, 0, 0])}
    one = {**both, "right_sole": np.zeros(6)}
    for phase in ("start", "ss", "ds", "stand"):
        assert Gateway._stepping(walking, both, SimpleNamespace(phase=phase)), phase
    assert not Gateway._stepping(walking, both, None) and Gateway._stepping(walking, one, None)
    assert not Gateway._stepping(SimpleNamespace(balance=None, loaded_force=0.0), one, None)
