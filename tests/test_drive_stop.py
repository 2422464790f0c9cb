"""The safe stop on a robot whose drives run PD loops (unitree-g1): the stop's PD law goes to the
drives, so it holds between states and after the gateway falls silent (in process, lockstep)."""

import numpy as np
import pytest

from safewbc.control.controller import WholeBodyController
from safewbc.experiments import RunSetup, experiment, make_config
from safewbc.gateway.backend import DrivePD
from safewbc.gateway.unitree_backend import UnitreeG1Backend
from safewbc.robot.model import RobotModel
from safewbc.robot_sim.standin import StandIn, StandInLink
from safewbc.safety.safe_stop import StopKind, make_safe_stop


def _squat_then_stop(kind: StopKind, to_drives: bool, squat_s: float = 1.0, stop_s: float = 0.5):
    """Squat for `squat_s` on the stand-in, then the gateway's safe stop for `stop_s` (its torque,
    with or without its PD law for the drives); returns the stand-in, to run on without commands."""
    cfg = make_config("squat", [f"duration={squat_s + stop_s}"])
    setup = RunSetup.of(cfg)
    desc, robot = setup.desc, setup.robot
    planner = experiment("squat").planner(cfg, robot)
    ctrl = WholeBodyController(desc, robot=robot, barriers=setup.specs, **cfg.controller_options())
    standin = StandIn(desc, robot, cfg.sim_dt)
    backend = UnitreeG1Backend(desc, StandInLink(standin, 1 / cfg.control_hz), cfg.control_hz)
    stop = make_safe_stop(RobotModel(desc), kind, ramp_s=0.02)
    joint_q, joint_v = robot.joint_q_indices(desc.actuated_joints), robot.actuated_v_index
    torque = np.zeros(robot.nu)
    for k in range(int(round((squat_s + stop_s) * cfg.control_hz))):
        q, v = backend.state()
        if k < squat_s * cfg.control_hz:
            wrenches, _ = backend.foot_contacts()
            torque = ctrl.compute(q, v, planner.references(backend.time, q, v, wrenches)).torque
            backend.step(torque)
            continue
        if k == int(squat_s * cfg.control_hz):
            stop.begin(backend.time, torque, q[joint_q])
        t = backend.time
        torque = stop.torque(t, q, q[joint_q], v[joint_v])
        backend.step(torque, stop.drive_pd(t, q[joint_q]) if to_drives else None)
    return standin, robot


def test_the_drives_apply_the_cores_torque_at_the_measured_state():
    cfg = make_config("squat", [])
    setup = RunSetup.of(cfg)
    desc, robot = setup.desc, setup.robot
    standin = StandIn(desc, robot, cfg.sim_dt)
    backend = UnitreeG1Backend(desc, StandInLink(standin, 1 / cfg.control_hz), cfg.control_hz)
    backend.step(np.zeros(robot.nu))  # a state with some motion
    rng = np.random.default_rng(0)
    torque = rng.uniform(-5, 5, robot.nu)
    pd = DrivePD(
        backend.motor_q + rng.uniform(-0.1, 0.1, robot.nu),
        rng.uniform(0, 100, robot.nu),
        rng.uniform(0, 5, robot.nu),
    )
    assert standin.bus.take(backend.command(torque, pd))
    np.testing.assert_allclose(standin.bus.torque(backend.motor_q, backend.motor_dq), torque, atol=1e-4)
    got = backend.command(torque, pd)["motor_cmd"]
    slots = desc.motor_slots()
    np.testing.assert_allclose(got["kp"][slots], pd.kp, rtol=1e-6)
    np.testing.assert_allclose(got["kd"][slots], pd.kd, rtol=1e-6)
    assert not np.any(backend.command(torque)["motor_cmd"]["kp"])  # torque control: no PD in the drives


@pytest.mark.parametrize("kind", [StopKind.HOLD, StopKind.DAMPING])
def test_damping_and_hold_are_the_drives_gains(kind):
    """Damping on the real protocol is kp = 0, kd = D per motor; a hold is the description's gains."""
    cfg = make_config("squat", [])
    desc = RunSetup.of(cfg).desc
    stop = make_safe_stop(RobotModel(desc), kind, ramp_s=0.02)
    q = np.zeros(len(desc.actuated_joints))
    stop.begin(0.0, np.zeros_like(q), q)
    pd = stop.drive_pd(1.0, q)
    if kind == StopKind.DAMPING:
        assert not np.any(pd.kp) and np.allclose(pd.kd, desc.damping_gain)
    else:
        kp, kd, _ = desc.safe_stop_arrays()
        np.testing.assert_allclose(pd.kp, kp)
        np.testing.assert_allclose(pd.kd, kd)
    assert not np.any(stop.drive_pd(0.0, q).kd)  # ramped in with the torque


def test_a_hold_in_the_drives_keeps_the_robot_up_after_the_gateway_falls_silent():
    """The gateway stops sending 0.5 s into a hold stop: the drives keep their last command. With
    the PD law in them, the robot still stands 3 s later; with a torque alone it does not."""
    results = {}
    for to_drives in (True, False):
        standin, robot = _squat_then_stop(StopKind.HOLD, to_drives)
        base0 = robot.standing_configuration()[2]
        lowest, others = np.inf, 0
        for _ in range(3000):  # 3 s of physics, no command
            standin.step()
            lowest = min(lowest, standin.sim.state()[0][2])
            others = max(others, standin.sim.foot_contacts()[1])
        results[to_drives] = (lowest, others)
        print(f"PD in the drives: {to_drives}: lowest base {lowest:.3f} m, other floor contacts {others}")
    lowest, others = results[True]
    assert lowest > 0.8 * base0 and others == 0
    lowest, others = results[False]
    assert lowest < 0.8 * base0 or others > 0  # the last torque alone, held, lets it fall
