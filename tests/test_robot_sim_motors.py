"""The stand-in's drives (safewbc.robot_sim.motors): Unitree's drive law per motor slot, and only
whole, genuine commands."""

import numpy as np
import pytest

from safewbc.gateway.unitree_hg import LOW_CMD, LOW_STATE, crc_ok, seal
from safewbc.robot.description import load_description
from safewbc.robot_sim.motors import MotorBus


@pytest.fixture
def g1_bus():
    desc = load_description("g1")
    limit = np.linspace(5.0, 139.0, len(desc.actuated_joints))
    return desc, MotorBus(desc.motor_slots(), limit, mode_machine=5)


def _command(desc, tau=0.0, kp=0.0, kd=0.0, q=0.0, dq=0.0, mode=1, mode_machine=5):
    cmd = np.zeros((), LOW_CMD)
    cmd["mode_machine"] = mode_machine
    slots = desc.motor_slots()
    mc = cmd["motor_cmd"]
    for field, value in (("tau", tau), ("kp", kp), ("kd", kd), ("q", q), ("dq", dq), ("mode", mode)):
        mc[field][slots] = value
    return seal(cmd)


def test_each_slot_runs_the_drive_law_clipped_to_its_limit(g1_bus):
    desc, bus = g1_bus
    n = len(desc.actuated_joints)
    q_des, q = np.linspace(-0.5, 0.5, n), np.zeros(n)
    assert bus.take(_command(desc, tau=1.0, kp=40.0, kd=2.0, q=q_des, dq=0.1))
    dq = np.full(n, 0.3)
    expected = np.clip(1.0 + 40.0 * (q_des.astype(np.float32) - q) + 2.0 * (0.1 - dq), -bus.limit, bus.limit)
    np.testing.assert_allclose(bus.torque(q, dq), expected, rtol=1e-6)
    assert np.any(np.abs(expected) == bus.limit)  # some slots hit their limit
    assert bus.take(_command(desc, tau=3.0, mode=0))
    np.testing.assert_array_equal(bus.torque(q, dq), 0.0)  # mode 0: no torque


def _changed_after_sealing(cmd):
    cmd["motor_cmd"]["tau"][0] = 50.0


def _another_robots(cmd):
    cmd["mode_machine"] = 6
    seal(cmd)


def _not_a_number(cmd):
    cmd["motor_cmd"]["kp"][3] = np.nan
    seal(cmd)


@pytest.mark.parametrize(
    "spoil, reason",
    [
        (_changed_after_sealing, "bad_crc"),
        (_another_robots, "wrong_mode_machine"),
        (_not_a_number, "non_finite"),
    ],
)
def test_a_command_that_is_not_whole_and_genuine_is_dropped_and_the_last_one_kept(g1_bus, spoil, reason):
    desc, bus = g1_bus
    n = len(desc.actuated_joints)
    assert bus.take(_command(desc, tau=2.0))
    bad = _command(desc, tau=-7.0)
    spoil(bad)
    assert not bus.take(bad)
    assert bus.rejected == {reason: 1} and bus.taken == 1
    np.testing.assert_allclose(bus.torque(np.zeros(n), np.zeros(n)), 2.0)
    assert not bus.take(np.zeros(2, LOW_CMD)) and bus.rejected["wrong_type"] == 1


def test_the_readings_land_in_each_joints_slot_sealed(g1_bus):
    desc, bus = g1_bus
    n = len(desc.actuated_joints)
    bus.take(_command(desc))
    state = np.zeros((), LOW_STATE)
    q, dq, tau = np.arange(n) * 0.01, np.arange(n) * -0.02, np.arange(n) * 0.5
    bus.fill_state(state, q, dq, tau)
    assert crc_ok(state) and int(state["mode_machine"]) == 5
    for j, slot in enumerate(desc.motor_slots()):
        assert state["motor_state"]["q"][slot] == pytest.approx(q[j], abs=1e-6)
        assert state["motor_state"]["tau_est"][slot] == pytest.approx(tau[j], abs=1e-5)
    assert np.all(state["motor_state"]["q"][29:] == 0)  # the unused slots stay empty


def test_a_command_counter_that_does_not_advance_is_a_replay(g1_bus):
    desc, bus = g1_bus
    n = len(desc.actuated_joints)

    def counted(counter, tau):
        cmd = _command(desc, tau=tau)
        cmd["reserve"][0] = counter
        return seal(cmd)

    assert bus.take(counted(7, 1.0))
    assert not bus.take(counted(7, 9.0)) and not bus.take(counted(3, 9.0))  # again, older
    assert bus.rejected == {"replayed": 2}
    np.testing.assert_allclose(bus.torque(np.zeros(n), np.zeros(n)), 1.0)
    assert bus.take(counted(8, 2.0))
    assert bus.take(counted(0, 3.0))  # no counter (Unitree's SDK): taken as the robot takes it
    assert bus.take(counted(2**32 - 1, 4.0)) is False  # far behind 8 in the uint32 window
    assert bus.take(counted(9, 5.0)) and bus.taken == 4
