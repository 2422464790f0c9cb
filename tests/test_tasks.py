"""Task Jacobians and drifts: ÿ = J q̈ + J̇ q̇ (paper eq. 12), checked by finite differences."""

import numpy as np
import pinocchio as pin
import pytest

from safewbc.control.rotations import euler_zyx
from safewbc.control.tasks import ComTask, EulerZYXTask, FramePoseTask
from safewbc.robot.model import RobotModel


@pytest.fixture(scope="module")
def robot(g1_desc):
    return RobotModel(g1_desc)


def _outputs(robot, task, q):
    robot.update(q, np.zeros(robot.nv))
    if isinstance(task, ComTask):
        return robot.com().copy()
    if isinstance(task, EulerZYXTask):
        return euler_zyx(robot.placement(task.frame_id).rotation)
    return robot.placement(task.frame_id).translation.copy()


@pytest.mark.parametrize("kind", ["com", "torso", "foot"])
def test_second_derivative_matches_jacobian_and_drift(robot, kind):
    rng = np.random.default_rng(7)
    q0 = robot.standing_configuration()
    fid = robot.frame_id("left_sole") if kind == "foot" else robot.frame_id("torso_link")
    task = {
        "com": ComTask(1, 1, 1),
        "torso": EulerZYXTask(fid, 1, 1, 1),
        "foot": FramePoseTask(fid, 1, 1, 1),
    }[kind]
    for _ in range(3):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.2, robot.nv))
        v = rng.normal(0, 0.5, robot.nv)
        a = rng.normal(0, 1.0, robot.nv)
        robot.update(q, v)
        term = task.compute(robot)
        dim = 3
        pred = (term.J @ a + term.drift)[:dim]
        h = 1e-4
        ys = [
            _outputs(robot, task, pin.integrate(robot.model, q, v * s * h + 0.5 * a * (s * h) ** 2))
            for s in (-1, 0, 1)
        ]
        fd = (ys[2] - 2 * ys[1] + ys[0]) / h**2
        assert np.allclose(pred, fd, atol=2e-3 * max(1.0, np.abs(fd).max())), (kind, pred, fd)
