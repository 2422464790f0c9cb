"""Joint feedback on the swing legs around the QP's integrated accelerations (joint_feedback.py)."""

import numpy as np
import pytest

from safewbc.control import joint_feedback as JF
from safewbc.control.joint_feedback import SwingJointFeedback
from safewbc.robot.description import JointFeedbackGains
from safewbc.robot.model import RobotModel

DT = 0.002
GAINS = JointFeedbackGains(kp=25.0, kd=0.1, torque_limit=1.0)


@pytest.fixture(scope="module")
def robot(g1_desc):
    return RobotModel(g1_desc)


def test_the_chain_of_a_foot_is_its_leg_root_to_sole(robot):
    fb = SwingJointFeedback(robot, GAINS, DT)
    _, _, u = fb.chain("left_sole")
    names = [robot.desc.actuated_joints[i] for i in u]
    assert names == [
        "left_hip_pitch_joint",
        "left_hip_roll_joint",
        "left_hip_yaw_joint",
        "left_knee_joint",
        "left_ankle_pitch_joint",
        "left_ankle_roll_joint",
    ]


def test_a_joint_that_follows_the_qp_gets_no_correction(robot):
    """When the measured motion is the integrated q̈*, both errors stay zero."""
    fb = SwingJointFeedback(robot, GAINS, DT)
    q, v = robot.standing_configuration(), np.zeros(robot.nv)
    qdd = np.zeros(robot.nv)
    qdd[6:12] = [3.0, -2.0, 1.0, 4.0, -5.0, 2.0]
    for _ in range(50):
        out = fb.torque(["left_sole"], q, v, qdd)
        assert np.max(np.abs(out)) < 1e-9
        v = v + qdd * DT  # the plant realizes q̈* exactly (semi-implicit Euler, as integrated)
        q = q.copy()
        q[7:] = q[7:] + v[6:] * DT


def test_a_stuck_joint_gets_a_growing_bounded_push_and_stance_legs_none(robot):
    """A swing joint held by friction (no motion while q̈* > 0) gets a correction that grows in the
    direction asked for up to the bound; the other leg and the upper body get nothing."""
    fb = SwingJointFeedback(robot, GAINS, DT)
    q, v = robot.standing_configuration(), np.zeros(robot.nv)
    qdd = np.zeros(robot.nv)
    qdd[11] = 50.0  # left ankle roll (v index 11)
    _, _, u = fb.chain("left_sole")
    roll = u[-1]
    history = [fb.torque(["left_sole"], q, v, qdd)[roll] for _ in range(200)]
    assert all(b >= a - 1e-12 for a, b in zip(history, history[1:]))
    assert history[5] > 0 and history[-1] == pytest.approx(GAINS.torque_limit)
    out = fb.torque(["left_sole"], q, v, qdd)
    assert np.count_nonzero(out) == 1


def test_a_landed_foot_drops_its_targets(robot):
    fb = SwingJointFeedback(robot, GAINS, DT)
    q, v = robot.standing_configuration(), np.zeros(robot.nv)
    qdd = np.zeros(robot.nv)
    qdd[6:12] = 40.0
    for _ in range(20):
        fb.torque(["left_sole"], q, v, qdd)
    assert fb.torque([], q, v, qdd) is None  # touchdown: no swing foot
    again = fb.torque(["left_sole"], q, v, np.zeros(robot.nv))
    assert np.max(np.abs(again)) == 0.0  # a new swing starts from the measurement


def test_the_gains_are_checked():
    with pytest.raises(Exception, match="kp"):
        JointFeedbackGains(kp=0.0, kd=0.1, torque_limit=1.0)
    with pytest.raises(ValueError, match="dt"):
        SwingJointFeedback(None, GAINS, 0.0)


def _settle_amplitude(m: float, kp: float, kd: float, latency: float, limit: float) -> float:
    """A joint of inertia m under the correction's PD, the torque acting `latency` s after the
    state it was computed from (held over 2 ms ticks, 0.1 ms integration), bounded by `limit`:
    its largest |q| over the last 0.2 s of 1 s after a 10 mrad offset."""
    h, n_tick = 1e-4, 20
    delay = int(round((latency - 0.5 * DT) / h))
    q, v, pending, u, peak = 0.01, 0.0, [], 0.0, 0.0
    for k in range(10000):
        if k % n_tick == 0:
            pending.append((k + delay, float(np.clip(-kp * q - kd * v, -limit, limit))))
        while pending and pending[0][0] <= k:
            u = pending.pop(0)[1]
        v += h * u / m
        q += h * v
        if k >= 8000:
            peak = max(peak, abs(q))
    return peak


@pytest.mark.parametrize("delay_s", [0.004, 0.006])
def test_a_command_delay_slows_the_light_joints_so_their_loop_stays_stable(robot, delay_s):
    """G1's ankle roll (M_jj 4e-4 kg m²) with the nominal gains: a limit cycle at the bound once
    the command comes 4-6 ms late; with the gains the latency leaves (`latency_scale`) it settles.
    Without a delay nothing is scaled."""
    q = robot.standing_configuration()
    robot.update(q, np.zeros(robot.nv))
    _, vi, ui = SwingJointFeedback(robot, GAINS, DT).chain("left_sole")
    assert (SwingJointFeedback(robot, GAINS, DT).latency_scale(vi) == 1.0).all()
    fb = SwingJointFeedback(robot, GAINS, DT, delay_s)
    s = fb.latency_scale(vi)
    ankle = robot.desc.actuated_joints.index("left_ankle_roll_joint")
    j = int(np.flatnonzero(ui == ankle)[0])
    m = float(robot.M[vi[j], vi[j]])
    assert s[j] < 0.5
    nominal = _settle_amplitude(m, GAINS.kp, GAINS.kd, fb.latency, GAINS.torque_limit)
    scaled = _settle_amplitude(m, GAINS.kp * s[j] ** 2, GAINS.kd * s[j], fb.latency, GAINS.torque_limit)
    assert nominal > 1e-3  # oscillates: at least 1 mrad after 0.8 s
    assert scaled < 1e-4  # settled


def test_a_negative_delay_is_refused(robot):
    with pytest.raises(ValueError, match="delay"):
        SwingJointFeedback(robot, GAINS, DT, -0.001)


@pytest.mark.skipif(JF.BACKEND != "compiled", reason="the _joint_feedback extension is not built")
def test_compiled_and_python_steps_agree(robot, monkeypatch):
    """Both legs swinging over ticks of random states and accelerations, with a command delay that
    scales the gains: the compiled step and the Python one give the same corrections."""
    rng = np.random.default_rng(5)
    fbs = [SwingJointFeedback(robot, GAINS, DT, delay_s=0.004) for _ in range(2)]
    q0 = robot.standing_configuration()
    for k in range(30):
        q = q0.copy()
        q[7:] += rng.normal(0, 0.05, robot.nq - 7)
        v, qdd = rng.normal(0, 0.5, robot.nv), rng.normal(0, 20.0, robot.nv)
        frames = ["left_sole", "right_sole"] if k % 10 < 7 else ["left_sole"]
        fast = fbs[0].torque(frames, q, v, qdd)
        monkeypatch.setattr(JF, "_fast", None)
        ref = fbs[1].torque(frames, q, v, qdd)
        monkeypatch.undo()
        assert np.allclose(fast, ref, rtol=1e-13, atol=1e-13), k
        assert k == 0 or fast[fbs[0].chain("left_sole")[2]].any()  # a swing's first tick: none


@pytest.mark.skipif(JF.BACKEND != "compiled", reason="the _joint_feedback extension is not built")
def test_compiled_step_refuses_bad_indices(robot):
    qi, vi, ui = SwingJointFeedback(robot, GAINS, DT).chain("left_sole")
    q, v = robot.standing_configuration(), np.zeros(robot.nv)
    with pytest.raises(ValueError, match="out of range"):
        JF._compiled_feedback.step(
            q,
            v,
            v,
            qi,
            vi + robot.nv,
            ui,
            None,
            np.ones(6),
            np.ones(6),
            0.9,
            0.9,
            DT,
            1.0,
            np.zeros(robot.nu),
        )
