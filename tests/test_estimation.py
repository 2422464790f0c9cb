"""The unitree-g1 backend's state estimate against the stand-in's ground truth (in process, lockstep).

The controller and the planner see only the backend's estimate (q, v, wrenches); the stand-in's
MuJoCo state judges it. No DDS here: the stand-in is behind `StandInLink`.
"""

import numpy as np
import pinocchio as pin
import pytest

from safewbc.control.controller import WholeBodyController
from safewbc.estimation import ContactDetector
from safewbc.experiments import RunSetup, experiment, make_config
from safewbc.gateway.unitree_backend import RobotSilent, UnitreeG1Backend
from safewbc.gateway.unitree_hg import LOW_STATE, seal
from safewbc.robot.conventions import StateMap
from safewbc.robot_sim.noise import ImuNoise
from safewbc.robot_sim.standin import StandIn, StandInLink

NOISE = ImuNoise(attitude_noise=0.002, gyro_noise=0.003, accel_noise=0.03, accel_bias=0.02, seed=3)


def closed_loop(scenario: str, duration: float, noise: ImuNoise | None = None) -> dict:
    """Run `scenario` on the estimate; per-tick errors against the truth."""
    cfg = make_config(scenario, [f"duration={duration}"])
    setup = RunSetup.of(cfg)
    desc, robot = setup.desc, setup.robot
    planner = experiment(scenario).planner(cfg, robot)
    ctrl = WholeBodyController(desc, robot=robot, barriers=setup.specs, **cfg.controller_options())
    standin = StandIn(desc, robot, cfg.sim_dt, imu_noise=noise)
    backend = UnitreeG1Backend(desc, StandInLink(standin, 1 / cfg.control_hz), cfg.control_hz)
    loaded = 0.1 * 9.81 * robot.mass
    pos, vel, ang, contact_ok, fz_err, base_z = [], [], [], [], [], []
    for _ in range(int(round(duration * cfg.control_hz))):
        q, v = backend.state()
        wrenches, _ = backend.foot_contacts()
        out = ctrl.compute(q, v, planner.references(backend.time, q, v, wrenches))
        assert out.ok
        backend.step(out.torque)
        truth = standin.ground_truth()
        R_t, R_e = StateMap.base_rotation(truth["q"]), StateMap.base_rotation(backend.q)
        pos.append(backend.q[:3] - truth["q"][:3])
        vel.append(R_t @ truth["v"][:3] - R_e @ backend.v[:3])
        ang.append(np.linalg.norm(pin.log3(R_t.T @ R_e)))
        for name, on in backend.contacts.items():
            contact_ok.append(on == (truth["wrenches"][name][2] > loaded))
            fz_err.append(backend.wrenches[name][2] - truth["wrenches"][name][2])
        base_z.append(truth["q"][2])
    pos, vel = np.array(pos), np.array(vel)
    return {
        "drift": np.abs(pos - pos[0]).max(axis=0),
        "vel_rms": np.sqrt((vel**2).mean(axis=0)),
        "ang_rms": float(np.sqrt(np.mean(np.square(ang)))),
        "contact_right": float(np.mean(contact_ok)),
        "fz_rms": float(np.sqrt(np.mean(np.square(fz_err)))),
        "weight": 9.81 * robot.mass,
        "min_base_z": float(min(base_z)),
        "rejected": dict(backend.rejected),
    }


def test_a_squat_on_the_estimate_tracks_the_truth():
    r = closed_loop("squat", 3.0, NOISE)
    assert r["min_base_z"] > 0.6  # up
    assert np.all(r["drift"] < 0.01), r
    assert np.all(r["vel_rms"] < 0.02), r
    assert r["ang_rms"] < 0.01, r
    assert r["contact_right"] == 1.0, r  # both feet loaded throughout
    assert r["fz_rms"] < 0.05 * r["weight"], r
    assert r["rejected"] == {}


def test_walking_on_the_estimate_does_not_fall_and_knows_its_contacts():
    r = closed_loop("walk", 4.0, NOISE)
    assert r["min_base_z"] > 0.6, r
    assert np.all(r["drift"] < 0.02), r
    assert np.all(r["vel_rms"] < 0.05), r
    assert r["contact_right"] > 0.98, r
    assert r["fz_rms"] < 0.1 * r["weight"], r


class QueueLink:
    """A robot link that replays prepared states and records the commands."""

    def __init__(self, states):
        self.states, self.sent = list(states), []

    def send(self, cmd):
        self.sent.append(cmd)

    def receive(self, timeout_s):
        return [self.states.pop(0)] if self.states else []


@pytest.fixture(scope="module")
def g1_states():
    """A few genuine consecutive lowstates of the standing stand-in."""
    cfg = make_config("squat", [])
    setup = RunSetup.of(cfg)
    standin = StandIn(setup.desc, setup.robot, cfg.sim_dt)
    out = []
    for _ in range(4):
        standin.step()
        standin.step()
        out.append(standin.lowstate())
    return setup.desc, out


def test_bad_states_are_dropped_counted_and_the_next_genuine_one_taken(g1_states):
    desc, states = g1_states
    s0, s1, s2, s3 = (s.copy() for s in states)
    bad_crc = s1.copy()
    bad_crc["crc"] ^= 1
    other_machine = s1.copy()
    other_machine["mode_machine"] = 9
    seal(other_machine)
    nan = s1.copy()
    nan["motor_state"]["q"][3] = np.nan
    seal(nan)
    garbage = np.zeros(3)
    link = QueueLink([s0, bad_crc, other_machine, nan, garbage, s0.copy(), s2, s1, s3])
    backend = UnitreeG1Backend(desc, link, 500.0)
    backend.step(np.zeros(len(desc.actuated_joints)))
    assert backend.time == pytest.approx(0.004)  # s2: two states after s0
    assert dict(backend.rejected) == {
        "bad_crc": 1,
        "wrong_mode_machine": 1,
        "non_finite": 1,
        "wrong_type": 1,
    }
    assert backend.skipped == 1  # s0 again: a repeat, not a replay
    backend.step(np.zeros(len(desc.actuated_joints)))  # s1 is older than s2: a replay
    assert backend.rejected["not_newer"] == 1 and backend.time == pytest.approx(0.006)
    with pytest.raises(RobotSilent):
        backend.step(np.zeros(len(desc.actuated_joints)))


def test_the_command_makes_the_drives_apply_the_torque_and_nothing_else(g1_states):
    desc, states = g1_states
    backend = UnitreeG1Backend(desc, QueueLink([states[0]]), 500.0)
    cfg = make_config("squat", [])
    setup = RunSetup.of(cfg)
    standin = StandIn(desc, setup.robot, cfg.sim_dt)
    torque = np.linspace(-5.0, 5.0, len(desc.actuated_joints))
    assert standin.bus.take(backend.command(torque))
    applied = standin.bus.torque(np.full(torque.size, 0.3), np.full(torque.size, -1.0))
    np.testing.assert_allclose(applied, torque, atol=1e-6)  # no PD: kp = kd = 0
    assert standin.bus.mode_machine == int(states[0]["mode_machine"])


def test_no_state_from_the_robot_is_a_clear_error(g1_states):
    desc, _ = g1_states
    with pytest.raises(RobotSilent, match="no genuine rt/lowstate"):
        UnitreeG1Backend(desc, QueueLink([np.zeros((), LOW_STATE)]), 500.0)  # unsealed: bad CRC


def test_contacts_switch_with_hysteresis():
    det = ContactDetector(10.0, ["l"], on_fraction=0.2, off_fraction=0.1)
    w = 9.81 * 10.0
    seq = [0.15, 0.05, 0.15, 0.25, 0.15, 0.09]
    got = [det.update({"l": np.array([0, 0, f * w, 0, 0, 0])})["l"] for f in seq]
    assert got == [True, False, False, True, True, False]


def test_the_estimators_kinematics_only_update_matches_the_full_one(g1_desc):
    """`RobotModel.update_kinematics` (what the base-state estimator runs) gives the frame
    placements and world-aligned Jacobians of the full `update`, at a random configuration."""
    from safewbc.robot.model import RobotModel

    full, kin = RobotModel(g1_desc), RobotModel(g1_desc)
    rng = np.random.default_rng(3)
    q = pin.randomConfiguration(full.model, -np.ones(full.nq), np.ones(full.nq))
    full.update(q, rng.normal(size=full.nv))
    kin.update_kinematics(q)
    for fid in [*full.contact_frame_ids.values(), full.frame_id(g1_desc.imu_link)]:
        assert np.allclose(kin.placement(fid).homogeneous, full.placement(fid).homogeneous, atol=1e-12)
        assert np.allclose(kin.frame_jacobian(fid), full.frame_jacobian(fid), atol=1e-12)
    assert kin.v is None  # the dynamics were not computed: using them fails loudly
