"""Barriers of one kind evaluated together (`Barrier.group`) give what each gives alone."""

import numpy as np
import pinocchio as pin
import pytest

from safewbc.barrier_specs import JointLimitsSpec, SelfCollisionSpec
from safewbc.control.barriers import build_barriers
from safewbc.robot.model import RobotModel

PAIRS = [
    ("left_knee_link", "right_knee_link"),
    ("left_rubber_hand", "torso_link"),
    ("left_rubber_hand", "right_rubber_hand"),
]


@pytest.mark.parametrize("seed", [0, 1])
def test_a_group_matches_its_barriers_one_by_one(g1_desc, seed):
    robot = RobotModel(g1_desc)
    rng = np.random.default_rng(seed)
    q = pin.integrate(robot.model, robot.standing_configuration(), 0.2 * rng.standard_normal(robot.nv))
    robot.update(q, rng.standard_normal(robot.nv))
    specs = [JointLimitsSpec(name="limits")] + [
        SelfCollisionSpec(name=f"pair{i}", frame_a=a, frame_b=b, radius_a=0.03, radius_b=0.04)
        for i, (a, b) in enumerate(PAIRS)
    ]
    barriers = [b for _, b in build_barriers(specs, robot)]
    kinds = {type(b) for b in barriers}
    assert len(kinds) == 2 and all(k.group is not None for k in kinds)
    for kind in kinds:
        mine = [b for b in barriers if type(b) is kind]
        eta, F, G = kind.group(mine).evaluate(robot)
        for k, b in enumerate(mine):
            st = b.evaluate(robot)
            np.testing.assert_allclose(eta[k], st.eta, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(F[k], st.F, rtol=1e-12, atol=1e-12)
            np.testing.assert_allclose(G[k], st.G, rtol=1e-12, atol=1e-12)


def _group_and_robot(g1_desc, seed):
    robot = RobotModel(g1_desc)
    rng = np.random.default_rng(seed)
    q = pin.integrate(robot.model, robot.standing_configuration(), 0.2 * rng.standard_normal(robot.nv))
    robot.update(q, rng.standard_normal(robot.nv))
    specs = [
        SelfCollisionSpec(name=f"pair{i}", frame_a=a, frame_b=b, radius_a=0.03, radius_b=0.04)
        for i, (a, b) in enumerate(PAIRS)
    ]
    mine = [b for _, b in build_barriers(specs, robot)]
    return type(mine[0]).group(mine), robot


@pytest.mark.parametrize("seed", [2, 3])
def test_compiled_sphere_pairs_match_the_python_reference(g1_desc, seed):
    from safewbc.control import barriers as B

    if B._fast is None:
        pytest.skip("the _kernels extension is not built (test_active_set checks the build)")
    group, robot = _group_and_robot(g1_desc, seed)
    fast = [x.copy() for x in group.evaluate(robot)]
    ref = group._evaluate_python(robot)
    for a, b in zip(fast, ref):
        np.testing.assert_allclose(a, b, rtol=0, atol=1e-13)


def test_compiled_sphere_pairs_refuse_what_does_not_fit(g1_desc):
    from safewbc.control import barriers as B

    if B._fast is None:
        pytest.skip("the _kernels extension is not built (test_active_set checks the build)")
    group, robot = _group_and_robot(g1_desc, 0)
    J = [np.zeros((6, robot.nv))] * 2
    p, a = [np.zeros(3), np.ones(3)], [np.zeros(6)] * 2
    eta, F, G = np.empty((1, 2)), np.empty(1), np.empty((1, robot.nv))
    clr = np.ones(1)
    with pytest.raises(ValueError, match="sphere pairs: pair frame index out of range"):
        B._fast.sphere_pairs(J, p, a, [0], [2], clr, robot.v, eta, F, G)
    with pytest.raises(ValueError, match="sphere pairs: each frame"):
        B._fast.sphere_pairs([np.zeros((3, robot.nv))] * 2, p, a, [0], [1], clr, robot.v, eta, F, G)
    with pytest.raises(ValueError, match="must agree"):
        B._fast.sphere_pairs(J, p, a, [0], [1], clr, robot.v, eta, F, np.empty((2, robot.nv)))
    with pytest.raises(ValueError, match="same centre"):
        B._fast.sphere_pairs(J, [np.zeros(3)] * 2, a, [0], [1], clr, robot.v, eta, F, G)
