"""Task Jacobians and drifts: ÿ = J q̈ + J̇ q̇ (paper eq. 12), checked by finite differences."""

import numpy as np
import pinocchio as pin
import pytest

from safewbc.control import tasks as T
from safewbc.control.rotations import euler_zyx
from safewbc.control.tasks import ComTask, EulerZYXTask, FramePoseTask, JointTask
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


def test_integral_action_integrates_clamps_and_resets_free_axes():
    from safewbc.control.tasks import IntegralAction

    ia = IntegralAction(3, ki=100.0, limit=0.01, dt=0.002)
    out = ia.update(np.array([1.0, -1.0, 0.5]))
    np.testing.assert_allclose(out, -100.0 * np.array([0.002, -0.002, 0.001]))
    for _ in range(100):  # anti-windup: never beyond the limit
        out = ia.update(np.array([1.0, -1.0, 0.5]))
    np.testing.assert_allclose(ia.value, [0.01, -0.01, 0.01])
    ia.update(np.ones(3), active=(False, True, True))  # an axis that is not a task starts again
    assert ia.value[0] == 0.0 and ia.value[1] == pytest.approx(-0.008)


def test_torso_integral_needs_the_control_period(g1_desc):
    from safewbc.control.controller import WholeBodyController

    assert g1_desc.gains.torso.ki > 0
    assert WholeBodyController(g1_desc).torso_task.integral is None  # no dt: pure PD (eq. 15)
    ctrl = WholeBodyController(g1_desc, control_dt=0.002)
    assert ctrl.torso_task.integral is not None and ctrl.com_task.integral is None


@pytest.mark.skipif(T.BACKEND != "compiled", reason="the _tasks extension is not built")
@pytest.mark.parametrize("kind", ["com", "torso", "foot", "joints"])
def test_compiled_and_python_task_outputs_agree(robot, kind, monkeypatch):
    """Each task's (J, drift, y*, y, ẏ) from the compiled arithmetic and from the Python reference,
    at random states and references (including a foot orientation error near pi)."""
    rng = np.random.default_rng(11)
    q0 = robot.standing_configuration()
    torso, foot = robot.frame_id("torso_link"), robot.frame_id("left_sole")
    task = {
        "com": lambda: ComTask(30, 5, 1),
        "torso": lambda: EulerZYXTask(torso, 40, 6, 1),
        "foot": lambda: FramePoseTask(foot, 400, 40, 10),
        "joints": lambda: JointTask(robot, ["left_knee_joint", "right_hip_roll_joint"], 20, 3, 1, "posture"),
    }[kind]()
    for k in range(6):
        q = pin.integrate(robot.model, q0, rng.normal(0, 0.3, robot.nv))
        robot.update(q, rng.normal(0, 0.5, robot.nv))
        if kind == "foot":
            angle = np.pi - 1e-5 if k == 0 else rng.uniform(0, np.pi)
            axis = rng.normal(size=3)
            rot = robot.placement(foot).rotation @ pin.exp3(angle * axis / np.linalg.norm(axis)).T
            task.set_pose_reference(rng.normal(size=3), rot, rng.normal(size=6), rng.normal(size=6))
        else:
            task.set_reference(
                rng.normal(size=task.dim), rng.normal(size=task.dim), rng.normal(size=task.dim)
            )
        fast = task.compute(robot)
        fast_err = (task.error.copy(), task.error_rate.copy())
        monkeypatch.setattr(T, "_fast", None)
        ref = task.compute(robot)
        monkeypatch.undo()
        for a, b in zip(
            (fast.J, fast.drift, fast.target, *fast_err),
            (ref.J, ref.drift, ref.target, task.error, task.error_rate),
        ):
            if a is None:
                assert b is None
                continue
            rtol = (
                1e-9 if kind == "foot" and k == 0 else 1e-12
            )  # near pi: log3's axis from R's symmetric part
            assert np.allclose(a, b, rtol=rtol, atol=1e-9), (kind, k, a, b)
        assert np.array_equal(
            fast.indices if fast.indices is not None else [], ref.indices if ref.indices is not None else []
        )


@pytest.mark.skipif(T.BACKEND != "compiled", reason="the _tasks extension is not built")
def test_compiled_tasks_refuse_wrong_shapes():
    with pytest.raises(ValueError, match="one size"):
        T._compiled_tasks.pd(np.zeros(3), np.zeros(2), np.zeros(3), np.zeros(3), np.zeros(3), 1.0, 1.0)
    with pytest.raises(ValueError, match="6 x nv"):
        T._compiled_tasks.frame_pose(
            np.zeros(3), np.eye(3), np.zeros((5, 4)), np.zeros(4), np.zeros(6), np.eye(3), np.zeros(6),
            np.zeros(6), 1.0, 1.0,
        )  # fmt: skip
