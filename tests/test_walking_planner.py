"""ALIP walking planner pieces that do not need a stable gait: velocity commands, foot placement."""

import math

import numpy as np
import pytest

from safewbc.experiments import ConfigError, make_config
from safewbc.experiments.alip import WalkPlanner
from safewbc.robot.model import RobotModel


@pytest.fixture(scope="module")
def planner(g1_desc):
    return WalkPlanner(make_config("walk"), RobotModel(g1_desc))


def test_bad_velocity_commands_are_rejected_and_the_last_valid_one_kept(planner):
    assert planner.set_velocity(0.1, 0.0, 0.0) is None
    for bad, why in (
        ((math.nan, 0, 0), "not finite"),
        ((0.9, 0, 0), "exceeds the limit"),
        ((0, -0.5, 0), "vy"),
        ((0, 0, math.inf), "yaw_rate"),
    ):
        reason = planner.set_velocity(*bad)
        assert reason is not None and why in reason
        assert np.allclose(planner.vel_cmd, [0.1, 0.0, 0.0])


def test_walk_config_errors():
    with pytest.raises(ConfigError, match="vx"):
        make_config("walk", ["vx=3"])
    with pytest.raises(ConfigError, match="push_time"):
        make_config("push", ["push_time=9", "duration=5"])


def test_alip_prediction_is_the_closed_form(planner):
    """x(T), L(T) of the ALIP closed form; a deadbeat placement reaches the desired L."""
    x0, L0, T = 0.03, 2.0, 0.4
    x, L = planner._predict(x0, L0, T)
    m, H, ell = planner.m, planner.H, planner.ell
    assert x == pytest.approx(math.cosh(ell * T) * x0 + math.sinh(ell * T) / (m * H * ell) * L0)
    assert L == pytest.approx(m * H * ell * math.sinh(ell * T) * x0 + math.cosh(ell * T) * L0)
    # integrate the ALIP ODE numerically and compare
    xs, Ls, dt = x0, L0, 1e-5
    for _ in range(int(T / dt)):
        xs, Ls = xs + dt * Ls / (m * H), Ls + dt * m * 9.81 * xs
    assert xs == pytest.approx(x, rel=1e-3) and Ls == pytest.approx(L, rel=1e-3)


def test_ankle_assist_puts_the_cop_at_the_outer_edge_of_the_sole(g1_desc):
    """The ankle strategy's CoM reference: c̈_y = ℓ² (c_y − p_y) with p_y on the stance sole's
    edge away from the swing side (90 % of the half-width the controller's CoP may use),
    c̈_x = ℓ² x_c (CoP at the pivot)."""
    robot = RobotModel(g1_desc)
    p = WalkPlanner(make_config("walk"), robot)
    robot.update(p.q0, np.zeros(robot.model.nv))
    for stance, outer in ((p.right, -1.0), (p.left, +1.0)):  # swing left: outer edge is -y
        p.stance = stance
        p.stance_pos = p.pivot(stance)
        sole = g1_desc.contact(stance).cop_region  # where the controller lets the CoP go
        half = 0.9 * min(-sole.y_min, sole.y_max)
        ref = p._ankle_assist_com(0.7)
        rel = robot.com() - p.stance_pos
        assert ref.acc[1] == pytest.approx(p.ell**2 * (rel[1] - outer * half), abs=1e-9)
        assert ref.acc[0] == pytest.approx(p.ell**2 * rel[0], abs=1e-9)
        assert ref.pos[2] == 0.7 and ref.vel[2] == 0.0


def test_a_light_landing_needs_the_sole_at_the_ground(g1_desc):
    """Once the step's time is up, a swing foot counts as landed with a light load
    (`touchdown_light_ratio`) when the legs put its sole at the ground; a force estimate's error
    while the foot is in the air does not count."""
    robot = RobotModel(g1_desc)
    p = WalkPlanner(make_config("walk"), robot)
    light = p.cfg.touchdown_light_ratio * p.weight
    robot.update(p.q0, np.zeros(robot.model.nv))
    assert p._landed_lightly(p.left, 1.5 * light)  # at the ground, a light load
    assert not p._landed_lightly(p.left, 0.5 * light)  # at the ground, no load to speak of
    q = p.q0.copy()
    q[2] += 2 * p.cfg.touchdown_height  # both soles in the air
    robot.update(q, np.zeros(robot.model.nv))
    assert not p._landed_lightly(p.left, 0.3 * p.weight)
