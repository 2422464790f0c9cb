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
    return np.array([
        math.atan2(R[1, 0], R[0, 0]),
        math.atan2(-R[2, 0], math.hypot(R[2, 1], R[2, 2])),
        math.atan2(R[2, 1], R[2, 2]),
    ])


def matrix_from_euler_zyx(theta) -> np.ndarray:
    y, p, r = theta
    cy, sy, cp, sp, cr, sr = math.cos(y), math.sin(y), math.cos(p), math.sin(p), math.cos(r), math.sin(r)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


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
    return np.array([
        [0.0, -cy * yd, -sy * yd * cp - cy * sp * pd],
        [0.0, -sy * yd, cy * yd * cp - sy * sp * pd],
        [0.0, 0.0, -cp * pd],
    ])


def wrap_angle(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi
