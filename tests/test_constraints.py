"""Constraint families of the QP (paper eqs. 4-10, 13-14), checked row by row."""

import math

import numpy as np
import pinocchio as pin
import pytest

from safewbc.control.contacts import (
    contact_wrench_rows,
    convex_hull,
    signed_distance_inside,
    support_polygon,
    world_wrench_map,
    zmp_from_wrench,
    zmp_rows,
)
from safewbc.control.controller import WholeBodyController
from safewbc.control.references import References, TaskReference
from safewbc.robot.description import Friction, Sole

SOLE = Sole(x_min=-0.08, x_max=0.1, y_min=-0.03, y_max=0.025)
FRIC = Friction(mu=0.6, gamma=0.02, fz_min=5.0)


def satisfied(wrench):
    R, b = contact_wrench_rows(FRIC, SOLE)
    return bool(np.all(R @ wrench <= b + 1e-12))


def test_pyramid_accepts_inside_and_rejects_outside():
    fz = 100.0
    edge = FRIC.mu / math.sqrt(2) * fz
    assert satisfied(np.array([0.99 * edge, -0.99 * edge, fz, 0, 0, 0]))
    assert not satisfied(np.array([1.01 * edge, 0, fz, 0, 0, 0]))  # (4)
    assert not satisfied(np.array([0, -1.01 * edge, fz, 0, 0, 0]))  # (5)
    assert not satisfied(np.array([0, 0, 4.0, 0, 0, 0]))  # (6) below fz_min
    assert not satisfied(np.array([0, 0, -50.0, 0, 0, 0]))  # pulling on the floor
    assert satisfied(np.array([0, 0, fz, 0, 0, 0.019 * fz]))
    assert not satisfied(np.array([0, 0, fz, 0, 0, -0.021 * fz]))  # (7) torsion


def test_foot_cop_rows_match_the_sole_rectangle():
    fz = 200.0
    rng = np.random.default_rng(0)
    for _ in range(200):
        cop = rng.uniform([-0.12, -0.05], [0.14, 0.05])
        # a pure normal force at cop, expressed at the sole origin: m = cop x f
        w = np.array([0, 0, fz, cop[1] * fz, -cop[0] * fz, 0])
        inside = SOLE.x_min <= cop[0] <= SOLE.x_max and SOLE.y_min <= cop[1] <= SOLE.y_max
        assert satisfied(w) == inside, cop


def _poses():
    R1 = pin.rpy.rpyToMatrix(0, 0, 0.2)
    R2 = pin.rpy.rpyToMatrix(0, 0, -0.1)
    return [(R1, np.array([0.05, 0.12, 0.0])), (R2, np.array([-0.03, -0.11, 0.0]))]


def test_double_support_polygon_is_the_real_hull_not_a_box():
    poses = _poses()
    poly = support_polygon(poses, [SOLE, SOLE])
    corners = np.array([(p + R @ np.array([x, y, 0]))[:2] for R, p in poses for x, y in SOLE.corners()])
    # every corner is inside or on the hull, and the hull is strictly smaller than the bounding box
    assert all(signed_distance_inside(poly, c) >= -1e-12 for c in corners)
    lo, hi = corners.min(0), corners.max(0)
    box_corner_outside = [np.array([lo[0], hi[1]]), np.array([hi[0], lo[1]])]
    assert any(signed_distance_inside(poly, c) < -1e-3 for c in box_corner_outside)


def test_zmp_rows_agree_with_the_zmp_of_the_wrench():
    poses = _poses()
    poly = support_polygon(poses, [SOLE, SOLE])
    origin = np.array([0.01, 0.0, 0.0])
    A = world_wrench_map(poses, origin)
    Z = zmp_rows(poly, origin)
    rng = np.random.default_rng(1)
    n_in = n_out = 0
    for _ in range(500):
        lam = np.concatenate(
            [[*rng.normal(0, 20, 2), rng.uniform(50, 300), *rng.normal(0, 15, 3)] for _ in range(2)]
        )
        w = A @ lam
        zmp = zmp_from_wrench(w, origin)
        inside_rows = bool(np.all(Z @ w <= 0))
        inside_geom = signed_distance_inside(poly, zmp) >= 0
        assert inside_rows == inside_geom
        n_in += inside_geom
        n_out += not inside_geom
    assert n_in > 20 and n_out > 20  # both cases exercised


def test_world_wrench_map_is_the_adjoint_of_eq8():
    """A point force on a sole produces the world moment r x f about the origin."""
    poses = _poses()
    origin = np.zeros(3)
    A = world_wrench_map(poses, origin)
    f_local = np.array([3.0, -2.0, 80.0])
    lam = np.zeros(12)
    lam[6:9] = f_local
    w = A @ lam
    R, p = poses[1]
    assert np.allclose(w[:3], R @ f_local)
    assert np.allclose(w[3:], np.cross(p, R @ f_local))


def test_convex_hull_drops_interior_and_collinear_points():
    pts = np.array([[0, 0], [1, 0], [2, 0], [2, 1], [0, 1], [1, 0.5]])
    hull = convex_hull(pts)
    assert len(hull) == 4


@pytest.fixture(scope="module")
def solved(g1_desc):
    ctrl = WholeBodyController(g1_desc)
    r = ctrl.robot
    q = r.standing_configuration()
    rng = np.random.default_rng(2)
    v = rng.normal(0, 0.05, r.nv)
    r.update(q, v)
    c = r.com().copy()
    refs = References(
        contacts=("left_sole", "right_sole"),
        com=TaskReference(c + [0.01, 0.01, -0.02]),
        torso=TaskReference(np.array([0.0, 0.1, 0.0])),
    )
    out = ctrl.compute(q, v, refs)
    return ctrl, q, v, out


def test_solution_satisfies_dynamics_and_contacts(solved):
    ctrl, q, v, out = solved
    r = ctrl.robot
    assert out.ok and not out.fallback
    r.update(q, v)
    lhs = r.M @ out.qdd + r.h
    rhs = r.B @ out.torque
    for k, name in enumerate(("left_sole", "right_sole")):
        J = r.frame_jacobian(r.frame_id(name), pin.ReferenceFrame.LOCAL)
        rhs = rhs + J.T @ out.wrenches[6 * k : 6 * k + 6]
        acc = J @ out.qdd + r.frame_drift(r.frame_id(name), pin.ReferenceFrame.LOCAL)
        assert np.max(np.abs(acc)) < 1e-6  # (3): feet do not accelerate
    assert np.max(np.abs(lhs - rhs)) < 1e-6  # (13)
    assert np.all(np.abs(out.torque) <= r.torque_limit + 1e-9)  # torque limits
    for k in range(2):
        assert satisfied_desc(ctrl, out.wrenches[6 * k : 6 * k + 6])


def satisfied_desc(ctrl, w):
    R, b = contact_wrench_rows(ctrl.desc.friction, ctrl.desc.contacts[0].sole)
    return bool(np.all(R @ w <= b + 1e-6))


def test_failed_solve_falls_back_to_damping(g1_desc):
    """A solver stopped after one iteration is a failed solve: a finite damping command is sent."""
    ctrl = WholeBodyController(g1_desc)
    r = ctrl.robot
    q = r.standing_configuration()
    v = np.full(r.nv, 0.1)
    r.update(q, v)
    refs = References(
        contacts=("left_sole", "right_sole"),
        com=TaskReference(r.com() + 0.05),
        torso=TaskReference(np.zeros(3)),
    )
    ctrl.domain(refs.contacts).qp.settings.max_iter = 1
    out = ctrl.compute(q, v, refs)
    assert not out.ok and out.fallback and out.status != "PROXQP_SOLVED"
    assert np.all(np.isfinite(out.torque))
    assert np.allclose(
        out.torque, np.clip(-g1_desc.damping_gain * v[r.actuated_v_index], -r.torque_limit, r.torque_limit)
    )
    assert ctrl.failures == 1


def test_non_finite_state_never_reaches_the_solver(g1_desc):
    ctrl = WholeBodyController(g1_desc)
    r = ctrl.robot
    q = r.standing_configuration()
    q[10] = np.nan
    v = np.zeros(r.nv)
    v[7] = np.inf
    refs = References(
        contacts=("left_sole", "right_sole"), com=TaskReference(np.zeros(3)), torso=TaskReference(np.zeros(3))
    )
    out = ctrl.compute(q, v, refs)
    assert out.fallback and out.status == "INVALID_STATE"
    assert np.all(np.isfinite(out.torque))


def test_euler_zyx_kinematics_against_finite_differences():
    from safewbc.control.rotations import (
        euler_rate_matrix,
        euler_rate_matrix_dot,
        euler_rate_matrix_inv,
        euler_zyx,
        matrix_from_euler_zyx,
    )

    rng = np.random.default_rng(5)
    for _ in range(50):
        th = rng.uniform([-3, -1.2, -3], [3, 1.2, 3])
        thd = rng.normal(size=3)
        assert np.allclose(euler_zyx(matrix_from_euler_zyx(th)), th)
        assert np.allclose(euler_rate_matrix_inv(th), np.linalg.inv(euler_rate_matrix(th)))
        dt = 1e-6
        R0, R1 = matrix_from_euler_zyx(th), matrix_from_euler_zyx(th + dt * thd)
        omega = pin.log3(R1 @ R0.T) / dt  # world angular velocity
        assert np.allclose(euler_rate_matrix(th) @ thd, omega, atol=1e-5)
        Ed = (euler_rate_matrix(th + dt * thd) - euler_rate_matrix(th)) / dt
        assert np.allclose(euler_rate_matrix_dot(th, thd), Ed, atol=1e-5)


def test_full_and_reduced_formulations_give_the_same_solution(g1_desc):
    """Eq. (16) over X = [q̈, u, λ] as written, and with u substituted from the actuated rows of
    (13): the same optimum, on G1 in double and single support, with a barrier row."""
    from safewbc.barrier_specs import ComHeightSpec

    specs = [ComHeightSpec(name="floor", min=0.60)]
    outs = {}
    for form in ("full", "reduced"):
        ctrl = WholeBodyController(g1_desc, formulation=form, barriers=specs)
        r = ctrl.robot
        q = r.standing_configuration()
        v = np.random.default_rng(3).normal(0, 0.05, r.nv)
        r.update(q, v)
        c = r.com().copy()
        res = []
        for contacts in (("left_sole", "right_sole"), ("left_sole",)):
            refs = References(
                contacts=contacts,
                com=TaskReference(c + [0.01, -0.01, -0.02]),
                torso=TaskReference(np.array([0.0, 0.05, 0.0])),
            )
            out = ctrl.compute(q, v, refs)
            assert out.ok, (form, contacts, out.status)
            res.append((out.qdd, out.torque, out.wrenches))
        outs[form] = res
    for (qa, ua, la), (qb, ub, lb) in zip(outs["full"], outs["reduced"]):
        assert np.allclose(qa, qb, atol=1e-5)
        assert np.allclose(ua, ub, atol=1e-4)
        assert np.allclose(la, lb, atol=1e-4)


def test_the_centre_of_pressure_stays_a_margin_inside_the_sole(g1_desc, standing_problem):
    """A forward CoM acceleration larger than the feet can give drives the CoP to the heels: to
    the cop_margin inside the sole, not to its edge (where the foot starts to roll)."""
    ctrl, q, v, refs = standing_problem(com_acc=np.array([3.0, 0.0, 0.0]))  # the CoP far behind the CoM
    out = ctrl.compute(q, v, refs)
    assert out.ok
    cops = []
    for k, c in enumerate(g1_desc.contacts):
        fx, fy, fz, mx, my, mz = out.wrenches[6 * k : 6 * k + 6]
        region = c.cop_region
        assert c.cop_margin > 0 and region.x_max == pytest.approx(c.sole.x_max - c.cop_margin)
        cop = np.array([-my / fz, mx / fz])
        assert region.x_min - 1e-6 <= cop[0] <= region.x_max + 1e-6
        assert region.y_min - 1e-6 <= cop[1] <= region.y_max + 1e-6
        cops.append(cop)
    assert min(c[0] for c in cops) == pytest.approx(g1_desc.contacts[0].cop_region.x_min, abs=1e-4)


def test_a_cop_margin_that_leaves_no_sole_is_refused(g1_desc):
    data = g1_desc.model_dump()
    data["contacts"][0]["cop_margin"] = 0.03  # the sole's half-width is 0.025
    with pytest.raises(Exception, match="cop_margin"):
        type(g1_desc).model_validate(data)
