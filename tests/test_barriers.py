"""A-ECBF machinery (paper eqs. 20-30): affine form, gains, Theorem 1, forward invariance."""

import math

import mujoco
import numpy as np
import pytest
from pydantic import TypeAdapter, ValidationError

from safewbc.barrier_specs import (
    AngularMomentumSpec,
    BarrierSpec,
    ComHeightSpec,
    FrameDistanceSpec,
    FramePositionSpec,
    JointLimitsSpec,
    SelfCollisionSpec,
    TorsoTiltSpec,
)
from safewbc.control import barriers as B
from safewbc.control.barriers import (
    BarrierConfigError,
    TheoremOneError,
    auto_poles,
    b_family,
    build_barriers,
    check_theorem1,
    ecbf_gains,
)
from safewbc.robot.conventions import StateMap
from safewbc.robot.loader import build_mujoco
from safewbc.robot.model import RobotModel

SPECS = [
    FramePositionSpec(
        name="fist_z_torso", frame="left_rubber_hand", relative_to="torso_link", axis="z", max=0.1
    ),
    FramePositionSpec(name="fist_x_world", frame="right_rubber_hand", axis="x", min=-0.5),
    FrameDistanceSpec(name="feet_y", frame="left_sole", from_frame="right_sole", axis="y", min=0.05),
    ComHeightSpec(name="com_floor", min=0.3),
    TorsoTiltSpec(name="tilt", max_tilt=1.0),
    JointLimitsSpec(name="knees", joints=["left_knee_joint", "right_knee_joint"]),
    AngularMomentumSpec(name="angmom", max_norm=5.0),
    SelfCollisionSpec(
        name="hands", frame_a="left_rubber_hand", frame_b="right_rubber_hand", radius_a=0.04, radius_b=0.04
    ),
]


@pytest.fixture(scope="module")
def trajectory(g1_desc):
    """A MuJoCo trajectory of G1 in free flight (no floor contact) under smooth random torques,
    stepped at 10 µs (light wrist links make accelerations change fast), with a smooth external
    wrench on the pelvis (so momentum changes): states q, v and Pinocchio accelerations a = v̇ at
    every step."""
    robot = RobotModel(g1_desc)
    mj = build_mujoco(g1_desc, timestep=1e-5)
    mj.opt.gravity[:] = [0, 0, -9.81]
    d = mujoco.MjData(mj)
    sm = StateMap(robot.model, mj, g1_desc.actuated_joints)
    q0 = robot.standing_configuration()
    q0[2] += 1.0
    d.qpos[:] = sm.qpos_from_q(q0)
    rng = np.random.default_rng(3)
    d.qvel[:] = sm.qvel_from_v(q0, rng.normal(0, 0.3, mj.nv))
    amp = rng.uniform(-3, 3, mj.nu)
    freq = rng.uniform(1, 4, mj.nu)
    out = []
    pelvis = mujoco.mj_name2id(mj, mujoco.mjtObj.mjOBJ_BODY, "pelvis")
    for k in range(400):
        d.ctrl[:] = amp * np.sin(freq * d.time * 2 * np.pi)
        d.xfrc_applied[pelvis] = [20 * np.sin(3 * d.time), 0, 0, 5.0, -3.0 * np.cos(5 * d.time), 2.0]
        mujoco.mj_forward(mj, d)
        q = sm.q_from_qpos(d.qpos)
        v = sm.v_from_qvel(q, d.qvel)
        out.append((q, v, sm.a_from_qacc(q, v, d.qacc)))
        mujoco.mj_step(mj, d)
    return robot, out, 1e-5


@pytest.mark.parametrize("spec", SPECS, ids=lambda s: s.type + ":" + s.name)
def test_affine_form_matches_finite_differences(trajectory, spec):
    """η and h^(r) = F + G q̈ (28) agree with finite differences of h along the trajectory."""
    robot, traj, dt = trajectory
    for _, barrier in build_barriers([spec], robot):
        states = []
        for q, v, a in traj:
            robot.update(q, v)
            st = barrier.evaluate(robot)
            states.append((st.eta.copy(), st.F + st.G @ a))
        r = barrier.relative_degree
        checked = 0
        for k in range(1, len(traj) - 1, 37):
            eta_prev, eta_k, eta_next = states[k - 1][0], states[k][0], states[k + 1][0]
            # lower derivatives: q_k = q_{k-1} + dt v_k in MuJoCo's semi-implicit Euler, so the
            # backward difference of η_i corresponds to η_{i+1} at step k
            for i in range(r - 1):
                fd = (eta_k[i] - eta_prev[i]) / dt
                assert abs(fd - eta_k[i + 1]) <= 1e-3 * max(1.0, abs(fd)), (barrier.name, i, fd, eta_k[i + 1])
            # top derivative: MuJoCo's semi-implicit Euler makes v_{k+1} = v_k + dt a_k, so the
            # forward difference of η_{r-1} is the one that corresponds to the acceleration a_k
            fd_top = (eta_next[r - 1] - eta_k[r - 1]) / dt
            pred = states[k][1]
            assert abs(fd_top - pred) <= 1e-2 * max(1.0, abs(fd_top)), (barrier.name, fd_top, pred)
            checked += 1
        assert checked >= 10


@pytest.mark.skipif(B.BACKEND != "compiled", reason="the _barriers extension is not built")
@pytest.mark.parametrize("name", ["fist_z_torso", "fist_x_world", "feet_y"])
def test_compiled_and_python_frame_axis_barriers_agree(trajectory, name, monkeypatch):
    """The frame-axis barriers' η, F, G from the compiled arithmetic and the Python reference."""
    robot, traj, _ = trajectory
    spec = next(s for s in SPECS if s.name == name)
    for _, barrier in build_barriers([spec], robot):
        for q, v, _ in traj[::40]:
            robot.update(q, v)
            fast = barrier.evaluate(robot)
            monkeypatch.setattr(B, "_fast", None)
            ref = barrier.evaluate(robot)
            monkeypatch.undo()
            assert np.allclose(fast.eta, ref.eta, rtol=1e-12, atol=1e-12)
            assert np.isclose(fast.F, ref.F, rtol=1e-12, atol=1e-10)
            assert np.allclose(fast.G, ref.G, rtol=1e-12, atol=1e-12)


def test_gains_place_the_poles():
    for poles in ([3.0], [2.0, 5.0], [1.0, 2.0, 3.0], [1.5, 2.0, 4.0, 8.0]):
        K = ecbf_gains(poles)
        r = len(poles)
        A = np.zeros((r, r))
        A[:-1, 1:] = np.eye(r - 1)
        A[-1] = -K  # F_b - G_b K_α (21)
        assert np.allclose(sorted(np.linalg.eigvals(A).real), sorted(-np.array(poles)), atol=1e-8)


def test_b_family_is_the_recursion_of_eq25():
    eta = np.array([0.3, -0.2, 0.5, 1.0])
    p = [1.0, 2.0, 3.0, 4.0]
    B = b_family(eta, p)
    assert np.isclose(B[0], 0.3)
    assert np.isclose(B[1], -0.2 + 1.0 * 0.3)  # ḣ + p1 h
    assert np.isclose(B[2], 0.5 + (1 + 2) * -0.2 + 1 * 2 * 0.3)  # ḧ + (p1+p2) ḣ + p1p2 h


def test_theorem1_errors_name_the_barrier_and_bound():
    with pytest.raises(TheoremOneError, match=r"'fist'.*p_1 = -1.*> 0"):
        check_theorem1("fist", np.array([0.1, 0.0]), [-1.0, 5.0])
    # h = 0.1 approaching at 2 m/s: p_1 >= -ḣ/h = 20
    with pytest.raises(TheoremOneError, match=r"'fist'.*p_1 = 10.*>= -dB_0/B_0 = 20"):
        check_theorem1("fist", np.array([0.1, -2.0]), [10.0, 10.0])
    with pytest.raises(TheoremOneError, match="outside the safe set"):
        check_theorem1("fist", np.array([-0.01, 0.0]), [10.0, 10.0])
    with pytest.raises(TheoremOneError, match="needs 2 poles"):
        check_theorem1("fist", np.array([0.1, 0.0]), [10.0])
    fixed = auto_poles(np.array([0.1, -2.0]), [10.0, 10.0])
    check_theorem1("fist", np.array([0.1, -2.0]), fixed)
    assert fixed[0] >= 20.0 and fixed[1] == 10.0


def test_config_errors(g1_desc):
    robot = RobotModel(g1_desc)
    with pytest.raises(BarrierConfigError, match="unknown frame 'no_hand'"):
        build_barriers([FramePositionSpec(name="x", frame="no_hand", max=0.0)], robot)
    with pytest.raises(BarrierConfigError, match="unknown joint"):
        build_barriers([JointLimitsSpec(name="j", joints=["elbow_of_doom"])], robot)
    adapter = TypeAdapter(BarrierSpec)
    with pytest.raises(ValidationError, match="does not match any of the expected tags"):
        adapter.validate_python({"type": "force_field", "name": "f"})
    with pytest.raises(ValidationError, match="exactly one of min or max"):
        adapter.validate_python({"type": "com_height", "name": "c"})
    with pytest.raises(ValidationError, match="needs 2 poles"):
        adapter.validate_python({"type": "com_height", "name": "c", "min": 0.5, "poles": [1.0]})


# --- forward invariance on chains of integrators (r = 1..4) ------------------------------------


def _simulate_chain(r, eta0, poles, u_des, T=4.0, dt=1e-4):
    """x^(r) = u with the A-ECBF filter u >= -K_α η (F = 0, G = 1): the QP min (u - u_des)^2
    subject to (30) has the closed form u = max(u_des, -K_α η). Exact zero-order-hold integration."""
    K = ecbf_gains(poles)
    eta = np.array(eta0, float)
    A = np.zeros((r, r))
    A[:-1, 1:] = np.eye(r - 1)
    Bv = np.zeros(r)
    Bv[-1] = 1.0
    # ZOH discretization of the chain via the matrix exponential (nilpotent A: finite series)
    Ad = np.eye(r)
    term = np.eye(r)
    for i in range(1, r):
        term = term @ A * dt / i
        Ad = Ad + term
    Bd = np.array([dt ** (r - j) / math.factorial(r - j) for j in range(r)])
    hs, t = [], 0.0
    for _ in range(int(T / dt)):
        u = max(u_des(t), -K @ eta)
        eta = Ad @ eta + Bd * u
        t += dt
        hs.append(eta[0])
    return np.array(hs), K, A, Bv


@pytest.mark.parametrize("r", [1, 2, 3, 4])
def test_forward_invariance_chain_of_integrators(r):
    rng = np.random.default_rng(10 + r)
    runs = 0
    while runs < 15:
        eta0 = np.concatenate([[rng.uniform(0.05, 1.0)], rng.normal(0, 1.0, r - 1)])
        poles = auto_poles(eta0, list(rng.uniform(0.5, 4.0, r)))
        check_theorem1("chain", eta0, poles)
        hs, K, A, Bv = _simulate_chain(r, eta0, poles, u_des=lambda t: -50.0)  # pushes h down hard
        assert hs.min() >= -1e-6, (r, eta0, poles, hs.min())
        # comparison lemma: h(t) >= C e^{(F - G K) t} η0 (Theorem 1 lower bound)
        Acl = A - np.outer(Bv, K)
        w, V = np.linalg.eig(Acl)
        Vinv = np.linalg.inv(V)
        for k in range(0, len(hs), 500):
            t = (k + 1) * 1e-4
            bound = (V @ np.diag(np.exp(w * t)) @ Vinv @ eta0)[0].real
            # zero-order hold between filter samples: O(dt) slack against the continuous-time bound
            assert hs[k] >= bound - 1e-4 * max(1.0, abs(bound)), (r, t, hs[k], bound)
        runs += 1


def test_conflicting_hard_barriers_are_named_and_the_command_is_safe(standing_problem):
    """The CoM rises at 0.5 m/s 1 mm below a hard ceiling: the barrier demands a downward
    acceleration far beyond gravity, which unilateral contacts (fz >= fz_min) cannot produce. The
    QP is infeasible; the command degrades by the barriers' slack (balance rows kept), names the
    binding barrier and stays within the torque limits: no damping (which would drop the robot)."""
    z0 = 0.690
    specs = [
        ComHeightSpec(name="up", min=z0 - 1e-3, poles=[400.0, 400.0], auto_poles=True),
        ComHeightSpec(name="down", max=z0 + 1e-3, poles=[400.0, 400.0], auto_poles=True),
    ]
    ctrl, q, v, refs = standing_problem(specs, com_offset=(0, 0, -0.05))
    v = v.copy()
    v[2] = 0.5  # base moving up fast: 'down' (max height) needs a large downward acceleration
    out = ctrl.compute(q, v, refs)
    assert not out.fallback and out.degraded == "barrier_slack" and np.all(np.isfinite(out.torque))
    assert np.all(np.abs(out.torque) <= ctrl.robot.torque_limit + 1e-9)
    assert "barrier slack" in out.status and out.binding and set(out.binding) <= {"up", "down"}


def test_soft_barrier_reports_slack_every_tick(standing_problem):
    z0 = 0.690
    soft = [
        ComHeightSpec(name="up", min=z0 - 1e-3, poles=[400.0, 400.0], auto_poles=True, mode="soft"),
        ComHeightSpec(name="down", max=z0 + 1e-3, poles=[400.0, 400.0], auto_poles=True, mode="soft"),
    ]
    ctrl, q, v, refs = standing_problem(soft, com_offset=(0, 0, -0.05))
    v = v.copy()
    v[2] = 0.5
    out = ctrl.compute(q, v, refs)
    assert out.ok and not out.fallback
    assert set(out.barriers) == {"up", "down"}
    assert out.barriers["down"]["slack"] > 0.0  # the soft constraint gave way, and says how much
    for d in out.barriers.values():
        assert {"h", "hdot", "margin", "slack"} <= set(d)
        assert d["margin"] >= -d["slack"] - 1e-6  # (30) holds up to the reported slack


def test_mid_run_activation_outside_the_set_leaves_it_unarmed_until_certified(g1_desc, standing_problem):
    """A barrier that becomes active at a domain switch from outside its set: the tick is solved
    with its row open and says so (before: damping for every such tick, a fall for a walking
    robot); it arms at the first tick its state can be certified. The first tick raises, as a
    configuration error."""
    from safewbc.control.controller import WholeBodyController
    from safewbc.control.references import References, TaskReference

    spec = ComHeightSpec(name="high_floor", min=0.80, domains=["single"])  # CoM is at 0.69 m
    ctrl, q, v, both = standing_problem([spec])
    r = ctrl.robot
    one = References(
        contacts=("left_sole",), com=TaskReference(r.com().copy()), torso=TaskReference(np.zeros(3))
    )
    assert ctrl.compute(q, v, both).ok  # barrier not in the double-support domain
    for _ in range(3):
        out = ctrl.compute(q, v, one)
        assert out.ok and not out.fallback and "unarmed: high_floor" in out.status, out.status
        assert np.isnan(out.barriers["high_floor"]["margin"]) and out.barriers["high_floor"]["h"] < 0
    assert sum("unarmed" in e for e in ctrl.barrier_log) == 1  # logged once, not per tick
    high = q.copy()
    high[2] += 0.2  # the same posture 0.2 m higher: the CoM above the floor, at rest
    out = ctrl.compute(high, v, one)
    assert out.ok and "unarmed" not in out.status
    assert np.isfinite(out.barriers["high_floor"]["margin"]) and out.barriers["high_floor"]["margin"] >= -1e-6
    assert any("'high_floor' armed (3 ticks unarmed)" in e for e in ctrl.barrier_log), ctrl.barrier_log
    with pytest.raises(Exception, match="outside the safe set"):
        WholeBodyController(g1_desc, barriers=[spec]).compute(q, v, one)


def test_the_barrier_report_is_the_ticks_columns_by_name(standing_problem):
    """`ControlOutput.barriers` reads as name -> {h, hdot, margin, slack} of this tick (made on
    reading from the tick's columns), and a later tick does not change an earlier report."""
    z0 = 0.690
    specs = [
        ComHeightSpec(name="up", min=z0 - 0.05, poles=[20.0, 20.0], auto_poles=True),
        ComHeightSpec(name="down", max=z0 + 0.05, poles=[20.0, 20.0], auto_poles=True),
    ]
    ctrl, q, v, refs = standing_problem(specs)
    first = ctrl.compute(q, v, refs).barriers
    frozen = {k: dict(d) for k, d in first.items()}
    assert list(first) == ["up", "down"] and len(first) == 2 and "up" in first and "side" not in first
    com_z = ctrl.robot.com()[2]
    assert first["up"]["h"] == pytest.approx(com_z - (z0 - 0.05), abs=1e-9)
    assert first["down"]["h"] == pytest.approx(z0 + 0.05 - com_z, abs=1e-9)
    with pytest.raises(KeyError):
        first["side"]
    with pytest.raises(TypeError):
        first["up"] = {}  # read-only
    v = v.copy()
    v[2] = 0.3
    ctrl.compute(q, v, refs)
    assert {k: dict(d) for k, d in first.items()} == frozen and first == frozen
    assert first.wire() == frozen  # the wire's plain dicts, in one pass
    from safewbc.control.controller import BarrierReport

    nan = BarrierReport({"a": 0}, [float("nan")], [1.0], [float("inf")], [0.0]).wire()
    assert nan == {"a": {"h": None, "hdot": 1.0, "margin": None, "slack": 0.0}}  # JSON has no NaN
