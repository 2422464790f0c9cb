"""Checks that the fast per-tick code paths equal their plain reference formulas (run by hand).

- `_LeastSquaresCost` (one stacked product, buffer growth included) vs `add_task_costs`;
- `euler_zyx_kinematics` (plain floats) vs euler_zyx / euler_rate_matrix_inv / euler_rate_matrix_dot;
- `wrap_angle_float` vs `wrap_angle`;
- `world_wrench_map` (Pinocchio dual action matrices) vs the block formula of eq. (8).

    .venv/bin/python benchmarks/check_assembly.py
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from safewbc.control.contacts import world_wrench_map
from safewbc.control.qp import _LeastSquaresCost, add_task_costs
from safewbc.control.rotations import (
    euler_rate_matrix_dot,
    euler_rate_matrix_inv,
    euler_zyx,
    euler_zyx_kinematics,
    matrix_from_euler_zyx,
    wrap_angle,
    wrap_angle_float,
)
from safewbc.control.tasks import TaskTerm


def check_cost(rng: np.random.Generator, nv: int = 35, n: int = 47) -> None:
    for trial in range(30):
        n_fixed = int(rng.integers(0, 5))
        H, g, diagonal = np.zeros((n, n)), np.zeros(n), rng.uniform(0.1, 1.0, n)
        cost = _LeastSquaresCost(n, nv, n_fixed, H, g, diagonal)
        for _ in range(3):
            terms = []
            for _ in range(int(rng.integers(0, 7))):
                if rng.random() < 0.4:
                    idx = rng.choice(nv, size=int(rng.integers(1, 8)), replace=False)
                    terms.append(
                        TaskTerm(
                            None,
                            idx,
                            rng.normal(size=len(idx)),
                            rng.normal(size=len(idx)),
                            float(rng.uniform(0.1, 3)),
                        )
                    )
                else:
                    k = int(rng.integers(1, 7))
                    terms.append(
                        TaskTerm(
                            rng.normal(size=(k, nv)),
                            None,
                            rng.normal(size=k),
                            rng.normal(size=k),
                            float(rng.uniform(0.1, 3)),
                        )
                    )
            F, f = rng.normal(size=(n_fixed, n)), rng.normal(size=n_fixed)
            cost.fixed_rows[...] = F
            cost.fixed_offsets[...] = f
            cost.assemble(terms)
            H_ref, g_ref = F.T @ F + np.diag(diagonal), F.T @ f
            add_task_costs(terms, H_ref[:nv, :nv], g_ref[:nv])
            assert np.allclose(H, H_ref, rtol=1e-12, atol=1e-12), trial
            assert np.allclose(g, g_ref, rtol=1e-12, atol=1e-12), trial


def check_euler(rng: np.random.Generator) -> None:
    for _ in range(2000):
        theta_true = rng.uniform([-3.0, -1.4, -3.0], [3.0, 1.4, 3.0])
        R, omega, alpha = matrix_from_euler_zyx(theta_true), rng.normal(size=3), rng.normal(size=3)
        theta = euler_zyx(R)
        E_inv = euler_rate_matrix_inv(theta)
        theta_dot = E_inv @ omega
        drift = E_inv @ (alpha - euler_rate_matrix_dot(theta, theta_dot) @ theta_dot)
        th, thd, dr, Ei = euler_zyx_kinematics(R.tolist(), omega.tolist(), alpha.tolist())
        for fast, ref in ((th, theta), (thd, theta_dot), (dr, drift), (Ei, E_inv)):
            assert np.allclose(fast, ref, rtol=1e-13, atol=1e-13)
        for a in rng.normal(size=4) * 10:
            assert wrap_angle_float(float(a)) == float(wrap_angle(a))


def check_wrench_map(rng: np.random.Generator) -> None:
    for n in (1, 2, 3):
        poses = [(pin.SE3.Random().rotation, rng.normal(size=3)) for _ in range(n)]
        origin = rng.normal(size=3)
        ref = np.zeros((6, 6 * n))
        for k, (R, p) in enumerate(poses):
            r = p - origin
            r_cross = np.array([[0, -r[2], r[1]], [r[2], 0, -r[0]], [-r[1], r[0], 0]])
            ref[0:3, 6 * k : 6 * k + 3] = R
            ref[3:6, 6 * k : 6 * k + 3] = r_cross @ R
            ref[3:6, 6 * k + 3 : 6 * k + 6] = R
        assert np.allclose(world_wrench_map(poses, origin), ref, rtol=0, atol=1e-14)


if __name__ == "__main__":
    rng = np.random.default_rng(1)
    check_cost(rng)
    check_euler(rng)
    check_wrench_map(rng)
    print("fast assembly paths match their reference formulas")
