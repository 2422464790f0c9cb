"""The gateway's robot backends behind one interface (safewbc.gateway)."""

import numpy as np
import pytest

from safewbc.experiments import make_config
from safewbc.experiments.base import PushSpec
from safewbc.gateway import BACKENDS, GatewayBackend, MujocoBackend
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.runtime.stack import StackConfig


@pytest.fixture(scope="module")
def g1():
    desc = load_description("g1")
    return desc, RobotModel(desc)


def test_every_configured_gateway_has_a_backend():
    assert set(BACKENDS) == {k.value for k in type(StackConfig(scenario="squat", run={}).gateway)}


def test_the_mujoco_backend_starts_standing_and_steps_the_held_torque(g1):
    desc, robot = g1
    cfg = make_config("squat")
    b = BACKENDS["mujoco"](None, cfg, desc, robot)
    assert isinstance(b, GatewayBackend) and b.step_s == cfg.sim_dt
    q, v = b.state()
    assert np.allclose(q, robot.standing_configuration()) and np.allclose(v, 0.0) and b.time == 0.0
    wrenches, others = b.foot_contacts()
    assert set(wrenches) == {c.name for c in desc.contacts} and others == 0
    tau = np.zeros(robot.nu)
    for _ in range(20):
        b.step(tau)
    assert b.time == pytest.approx(20 * cfg.sim_dt)
    q1, v1 = b.state()
    assert q1[2] < q[2] and np.linalg.norm(v1) > 0  # no torque: it starts to sag
    assert b.leg_contacts() == 0 and b.report() == {"pushes": []}
    with pytest.raises(ValueError):
        b.step(np.zeros(robot.nu - 1))  # a wrong command is an error, never applied in part


def test_the_mujoco_backend_applies_the_scenarios_pushes(g1):
    desc, robot = g1
    cfg = make_config(
        "squat", pushes=[PushSpec(t=0.005, body=desc.base_link, force=[30.0, 0, 0], duration=0.01)]
    )
    b = MujocoBackend.for_run(None, cfg, desc, robot)
    for _ in range(20):
        b.step(np.zeros(robot.nu))
    assert [p["force"] for p in b.report()["pushes"]] == [[30.0, 0.0, 0.0]]
