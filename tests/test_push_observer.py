"""The push estimate (`ExternalForceObserver`) and how the walking planner's prediction uses it."""

import math

import numpy as np
import pytest

from safewbc.estimation.external_force import ExternalForceObserver
from safewbc.experiments import make_config
from safewbc.experiments.alip import WalkPlanner
from safewbc.physics import GRAVITY
from safewbc.robot.model import RobotModel

M, DT = 35.0, 0.002


def _run(obs, force_at, contact_at, steps, v0=np.zeros(3)):
    """Integrate m v̇ = f_contact + m g + F_ext over each interval and feed the observer the state
    at its end with the contact force of the interval (as a simulator reports it); its estimates."""
    v, out = v0.astype(float).copy(), [obs.update(0.0, v0, contact_at(0.0))]
    for k in range(steps):
        t = k * DT
        f_c = contact_at(t)
        v = v + DT * (f_c + np.array([0.0, 0.0, -M * GRAVITY]) + force_at(t)) / M
        out.append(obs.update(t + DT, v, f_c))
    return np.array(out)


def test_no_push_gives_no_estimate_whatever_the_motion():
    """Contact forces that explain the motion (here a swaying robot's) leave F̂ at zero."""
    obs = ExternalForceObserver(M, 0.02)

    def sway(t):
        return np.array([20 * math.sin(5 * t), -35 * math.cos(3 * t), M * GRAVITY + 10 * math.sin(t)])

    est = _run(obs, lambda t: np.zeros(3), sway, 1000)
    assert np.abs(est).max() < 1e-6


def test_a_step_push_is_followed_with_the_first_order_lag():
    tau = 0.02
    obs = ExternalForceObserver(M, tau)
    push = np.array([0.0, -70.0, 0.0])
    est = _run(obs, lambda t: push if t >= 0.1 else np.zeros(3), lambda t: np.array([0, 0, M * GRAVITY]), 300)
    k_tau = int(round((0.1 + tau) / DT))  # the sample one τ (10 samples) after the step
    assert est[k_tau, 1] == pytest.approx(push[1] * (1 - math.exp(-1)), rel=1e-9)
    assert est[-1] == pytest.approx(push, abs=0.05)  # z is never estimated
    assert np.abs(est[: int(0.1 / DT)]).max() < 1e-9


def test_the_vertical_residual_is_not_a_push():
    """A mass error (the contacts carry 5 % more than m g) changes nothing horizontally."""
    obs = ExternalForceObserver(M, 0.02)
    est = _run(obs, lambda t: np.zeros(3), lambda t: np.array([0, 0, 1.05 * M * GRAVITY]), 200)
    assert np.abs(est).max() == 0.0


def test_repeated_or_old_samples_are_ignored_and_bad_settings_refused():
    obs = ExternalForceObserver(M, 0.02)
    obs.update(0.0, np.zeros(3), np.zeros(3))
    obs.update(0.002, np.array([0.0, 0.1, 0.0]), np.array([0, 0, M * GRAVITY]))
    before = obs.force.copy()
    obs.update(0.002, np.array([0.0, 5.0, 0.0]), np.zeros(3))
    obs.update(0.001, np.array([0.0, -5.0, 0.0]), np.zeros(3))
    assert np.array_equal(obs.force, before)
    for bad in ({"mass": 0.0}, {"mass": 35.0, "time_constant": 0.0}):
        with pytest.raises(ValueError):
            ExternalForceObserver(**bad)


def test_a_held_push_moves_the_alip_prediction_as_the_forced_pendulum(g1_desc):
    """With F̂ the prediction integrates ẏ = L'/(m H), L̇' = m g y + H F: compare with the ODE."""
    cfg = make_config("walk")
    robot = RobotModel(g1_desc)
    p = WalkPlanner(cfg, robot)
    robot.update(p.q0, np.zeros(robot.model.nv))
    m, H, ell = p.m, p.H, p.ell
    F, y0, L0, T = -60.0, 0.04, -1.5, 0.3
    raw = np.array([0.0, F - cfg.push_force_threshold, 0.0])  # the planner uses it shrunk: F
    p.push_observer.update = lambda t, v, total: raw.copy()
    p._observe_push(0.0, {"left_sole": np.zeros(6)})
    assert p.push_estimate == pytest.approx([0.0, F, 0.0])
    dx, dy = p._push_shift()
    assert dx == 0.0 and dy == pytest.approx(F / (m * ell**2))
    y, L = p._predict(y0, L0, T, dy)
    ys, Ls, dt = y0, L0, 1e-5
    for _ in range(int(T / dt)):
        ys, Ls = ys + dt * Ls / (m * H), Ls + dt * (m * 9.81 * ys + H * F)
    assert y == pytest.approx(ys, rel=1e-3) and L == pytest.approx(Ls, rel=1e-3)
    assert y < p._predict(y0, L0, T)[0]  # pushed toward -y, the CoM ends further that way


def test_the_planner_uses_the_estimate_shrunk_by_the_threshold(g1_desc):
    """|F_used| = |F̂| − F_th along F̂ (0 below F_th): continuous where the push starts and ends."""
    cfg = make_config("walk")
    robot = RobotModel(g1_desc)
    p = WalkPlanner(cfg, robot)
    robot.update(p.q0, np.zeros(robot.model.nv))
    th = cfg.push_force_threshold
    for f in ([0.0, -0.5 * th, 0.0], [0.0, -th - 5.0, 0.0], [30.0, -40.0, 0.0]):
        f = np.array(f)
        p.push_observer.update = lambda t, v, total, f=f: f.copy()
        p._observe_push(0.0, {"left_sole": np.zeros(6), "right_sole": np.zeros(6)})
        size = np.linalg.norm(f[:2])
        assert p.push_estimate == pytest.approx(f * max(0.0, 1 - th / size), abs=1e-12)
    p._observe_push(0.0, None)  # no wrenches: no estimate
    assert not p.push_estimate.any()
