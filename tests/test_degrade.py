"""When a hard barrier cannot hold together with the balance constraints, the controller gives
way on the barrier's decay (its slack) before anything else, names it, and still returns a
physically valid command; damping is the last resort."""

import numpy as np

from safewbc.barrier_specs import FramePositionSpec
from safewbc.control.controller import WholeBodyController
from safewbc.control.references import References, TaskReference
from safewbc.robot.model import RobotModel


def _standing(desc):
    robot = RobotModel(desc)
    q = robot.standing_configuration()
    robot.update(q, np.zeros(robot.nv))
    refs = References(
        contacts=tuple(c.name for c in desc.contacts),
        com=TaskReference(robot.com().copy()),
        torso=TaskReference(np.zeros(3)),
    )
    return robot, q, refs


def test_an_infeasible_hard_barrier_gives_way_by_its_slack(g1_desc):
    robot, q, refs = _standing(g1_desc)
    pelvis_z = float(robot.placement(robot.frame_id(g1_desc.base_link)).translation[2])
    # the pelvis 1 cm above a floor barrier and falling at 2 m/s: Theorem-1 poles (auto) ask for an
    # upward acceleration of hundreds of m/s², which no contact force within the limits can give
    spec = FramePositionSpec(
        name="pelvis_floor", frame=g1_desc.base_link, axis="z", min=pelvis_z - 0.01, auto_poles=True
    )
    ctrl = WholeBodyController(g1_desc, robot=robot, barriers=[spec])
    v = np.zeros(robot.nv)
    v[2] = -2.0  # base frame z = world z when upright
    out = ctrl.compute(q, v, refs)
    assert out.ok and not out.fallback and out.degraded == "barrier_slack", out.status
    assert out.binding == ["pelvis_floor"] and "barrier slack (pelvis_floor)" in out.status
    assert out.barriers["pelvis_floor"]["slack"] > 1.0  # it really gave way, by this much (m/s²)
    assert np.all(np.abs(out.torque) <= robot.torque_limit + 1e-9)
    assert out.dynamics_residual < 1e-4
    assert ctrl.degraded_ticks == 1 and ctrl.failures == 0


def test_a_feasible_hard_barrier_stays_nominal(g1_desc):
    robot, q, refs = _standing(g1_desc)
    pelvis_z = float(robot.placement(robot.frame_id(g1_desc.base_link)).translation[2])
    spec = FramePositionSpec(name="pelvis_floor", frame=g1_desc.base_link, axis="z", min=pelvis_z - 0.05)
    ctrl = WholeBodyController(g1_desc, robot=robot, barriers=[spec])
    out = ctrl.compute(q, np.zeros(robot.nv), refs)
    assert (
        out.ok
        and out.degraded == "nominal"
        and out.binding == []
        and out.barriers["pelvis_floor"]["slack"] == 0
    )
