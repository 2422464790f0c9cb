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
