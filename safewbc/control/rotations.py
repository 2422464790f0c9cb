"""Euler ZYX angles (the paper's torso orientation output, eq. 31) and their kinematics.

theta = (yaw psi, pitch th, roll phi) with R = Rz(psi) Ry(th) Rx(phi). The world angular velocity
is omega = E(theta) theta_dot; hence theta_dot = E^-1 omega and
theta_ddot = E^-1 (omega_dot - E_dot theta_dot). E is singular at pitch = +-pi/2.
"""

from __future__ import annotations

import math

import numpy as np


def euler_zyx(R: np.ndarray) -> np.ndarray:
    """(yaw, pitch, roll) of a rotation matrix."""
    return np.array(
        [
            math.atan2(R[1, 0], R[0, 0]),
            math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
            math.atan2(R[2, 1], R[2, 2]),
        ]
    )


def matrix_from_euler_zyx(theta) -> np.ndarray:
    y, p, r = theta
    cy, sy, cp, sp, cr, sr = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
    return np.array(
        [
            [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
            [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
            [-sp, cp * sr, cp * cr],
        ]
    )


def euler_rate_matrix(theta) -> np.ndarray:
    """E(theta): omega_world = E theta_dot (columns: yaw, pitch, roll rates)."""
    y, p, _ = theta
    cy, sy, cp, sp = math.cos(y), math.sin(y), math.cos(p), math.sin(p)
    return np.array([[0.0, -sy, cy * cp], [0.0, cy, sy * cp], [1.0, 0.0, -sp]])


def euler_rate_matrix_inv(theta) -> np.ndarray:
    """E(theta)^-1 in closed form: theta_dot = E^-1 omega_world."""
    y, p, _ = theta
    cy, sy, cp = math.cos(y), math.sin(y), math.cos(p)
    tp = math.tan(p)
    return np.array([[cy * tp, sy * tp, 1.0], [-sy, cy, 0.0], [cy / cp, sy / cp, 0.0]])


def euler_rate_matrix_dot(theta, theta_dot) -> np.ndarray:
    y, p, _ = theta
    yd, pd, _ = theta_dot
    cy, sy, cp, sp = math.cos(y), math.sin(y), math.cos(p), math.sin(p)
    return np.array(
        [
            [0.0, -cy * yd, -sy * yd * cp - cy * sp * pd],
            [0.0, -sy * yd, cy * yd * cp - sy * sp * pd],
            [0.0, 0.0, -cp * pd],
        ]
    )


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def euler_zyx_kinematics(R, omega, omega_dot_drift):
    """Angles, rates and acceleration drift of eq. (31) in plain floats (no numpy temporaries).

    With theta = euler_zyx(R), omega = J_omega q̇ and omega_dot_drift = J̇_omega q̇ (world axes):
    theta_dot = E^-1 omega and theta_ddot = E^-1 J_omega q̈ + E^-1 (J̇_omega q̇ - Ė theta_dot).
    R, omega, omega_dot_drift: nested lists / sequences of floats. Returns (theta, theta_dot,
    drift, E_inv) as tuples and a nested list, drift being the second term; the same quantities
    as euler_zyx, euler_rate_matrix_inv and euler_rate_matrix_dot.
    """
    (r00, _, _), (r10, _, _), (r20, r21, r22) = R
    yaw = math.atan2(r10, r00)
    pitch = math.atan2(-r20, math.hypot(r21, r22))
    roll = math.atan2(r21, r22)
    cy, sy, cp, sp = math.cos(yaw), math.sin(yaw), math.cos(pitch), math.sin(pitch)
    tp = math.tan(pitch)
    # E^-1 = [[cy tp, sy tp, 1], [-sy, cy, 0], [cy / cp, sy / cp, 0]]
    e00, e01, e20, e21 = cy * tp, sy * tp, cy / cp, sy / cp
    wx, wy, wz = omega
    yaw_dot, pitch_dot, roll_dot = e00 * wx + e01 * wy + wz, -sy * wx + cy * wy, e20 * wx + e21 * wy
    # c = J̇_omega q̇ - Ė theta_dot, Ė as in euler_rate_matrix_dot
    ax, ay, az = omega_dot_drift
    c0 = ax - (-cy * yaw_dot * pitch_dot + (-sy * yaw_dot * cp - cy * sp * pitch_dot) * roll_dot)
    c1 = ay - (-sy * yaw_dot * pitch_dot + (cy * yaw_dot * cp - sy * sp * pitch_dot) * roll_dot)
    c2 = az + cp * pitch_dot * roll_dot
    drift = (e00 * c0 + e01 * c1 + c2, -sy * c0 + cy * c1, e20 * c0 + e21 * c1)  # E^-1 c
    E_inv = [[e00, e01, 1.0], [-sy, cy, 0.0], [e20, e21, 0.0]]
    return (yaw, pitch, roll), (yaw_dot, pitch_dot, roll_dot), drift, E_inv


def wrap_angle_float(a: float) -> float:
    """wrap_angle for one Python float (same result, in [-pi, pi))."""
    return (a + math.pi) % (2 * math.pi) - math.pi


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a × b of two 3-vectors, the same arithmetic as `np.cross` without its generality, which
    costs several times more per call (timed in benchmarks/results/tick-history.md)."""
    return np.array((a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]))
