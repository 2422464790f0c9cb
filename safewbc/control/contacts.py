"""Contact wrench constraints: friction pyramid, unilaterality, torsion, CoP and ZMP (eqs. 4-10).

A contact wrench lambda_c = [fx, fy, fz, mx, my, mz] is expressed in the contact (sole) frame at
its origin. All rows are written as `rows @ wrench <= bound`.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin

from ..robot.description import Friction, Sole


def contact_wrench_rows(friction: Friction, sole: Sole) -> tuple[np.ndarray, np.ndarray]:
    """Rows R (11 x 6) and bounds b with R lambda_c <= b, in the contact frame.

    - friction pyramid |fx|, |fy| <= mu/sqrt(2) fz                    (4), (5)
    - positive normal force fz >= fz_min                              (6)
    - torsional friction |mz| <= gamma fz                             (7)
    - centre of pressure of the foot inside its sole rectangle:
      cop_x = -my/fz in [x_min, x_max], cop_y = mx/fz in [y_min, y_max]
    """
    mu = friction.mu / math.sqrt(2.0)
    g = friction.gamma
    R = np.array(
        [
            [1, 0, -mu, 0, 0, 0],
            [-1, 0, -mu, 0, 0, 0],
            [0, 1, -mu, 0, 0, 0],
            [0, -1, -mu, 0, 0, 0],
            [0, 0, -1, 0, 0, 0],
            [0, 0, -g, 0, 0, 1],
            [0, 0, -g, 0, 0, -1],
            [0, 0, -sole.x_max, 0, -1, 0],  # -my <= x_max fz
            [0, 0, sole.x_min, 0, 1, 0],  # -my >= x_min fz
            [0, 0, -sole.y_max, 1, 0, 0],  # mx <= y_max fz
            [0, 0, sole.y_min, -1, 0, 0],  # mx >= y_min fz
        ],
        dtype=float,
    )
    b = np.zeros(11)
    b[4] = -friction.fz_min
    return R, b


def convex_hull(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise convex hull (Andrew's monotone chain) of 2-D points, collinear removed."""
    pts = sorted(map(tuple, np.asarray(points, dtype=float)))
    if len(pts) < 3:
        return np.array(pts)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower, upper = [], []
    for p in pts:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], p) <= 1e-12:
            lower.pop()
        lower.append(p)
    for p in reversed(pts):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], p) <= 1e-12:
            upper.pop()
        upper.append(p)
    return np.array(lower[:-1] + upper[:-1])


def halfplanes(polygon: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) with A p <= b exactly inside a counter-clockwise convex polygon; rows of A unit-norm."""
    nxt = np.roll(polygon, -1, axis=0)
    edge = nxt - polygon
    normal = np.stack([edge[:, 1], -edge[:, 0]], axis=1)  # outward for CCW
    normal /= np.linalg.norm(normal, axis=1, keepdims=True)
    return normal, np.einsum("ij,ij->i", normal, polygon)


def support_polygon(sole_poses: list[tuple[np.ndarray, np.ndarray]], soles: list[Sole]) -> np.ndarray:
    """Convex hull (world xy) of the sole rectangles of the active contacts, paper Fig. 4."""
    corners = []
    for (R, p), sole in zip(sole_poses, soles):
        for cx, cy in sole.corners():
            corners.append((p + R @ np.array([cx, cy, 0.0]))[:2])
    return convex_hull(np.array(corners))


def signed_distance_inside(polygon: np.ndarray, point: np.ndarray) -> float:
    """Distance from `point` to the boundary of a convex polygon: > 0 inside, < 0 outside."""
    A, b = halfplanes(polygon)
    return float(np.min(b - A @ point))


def world_wrench_map(
    sole_poses: list[tuple[np.ndarray, np.ndarray]], origin: np.ndarray, out: np.ndarray | None = None
) -> np.ndarray:
    """A(q) of eq. (8): [f_w; m_w(origin)] = sum_c Ad^T lambda_c, a 6 x 6N matrix.

    Contact c's block [[R, 0], [[p - origin]x R, R]] is the dual action matrix of the sole pose
    taken about the origin (Pinocchio builds it in one call). `out`: a 6 x 6N array to fill."""
    if out is None:
        out = np.zeros((6, 6 * len(sole_poses)))
    for k, (R, p) in enumerate(sole_poses):
        out[:, 6 * k : 6 * k + 6] = pin.SE3(R, p - origin).toDualActionMatrix()
    return out


def zmp_rows(polygon: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """Rows Z (k x 6) on the world wrench about `origin` with Z w <= 0  <=>  ZMP in polygon.

    With the ZMP p = origin_xy + (-m_y / f_z, m_x / f_z) (the paper's eqs. 9-10 for a general
    polygon), a p <= b becomes a_y m_x - a_x m_y - (b - a . origin_xy) f_z <= 0.
    """
    A, b = halfplanes(polygon)
    rows = np.zeros((len(A), 6))
    rows[:, 2] = -(b - A @ origin[:2])
    rows[:, 3] = A[:, 1]
    rows[:, 4] = -A[:, 0]
    return rows


def zmp_from_wrench(wrench: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """ZMP (world xy) of a world wrench [f; m] taken about `origin` (on the ground plane)."""
    _, _, fz, mx, my, _ = np.asarray(wrench, dtype=float).tolist()
    return np.array([origin[0] + -my / fz, origin[1] + mx / fz])
