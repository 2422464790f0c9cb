"""The controller's fast per-tick code paths equal their plain reference formulas
(stacked least-squares cost incl. buffer growth, float Euler ZYX kinematics, wrench map)."""

import importlib.util
from pathlib import Path

import numpy as np

_spec = importlib.util.spec_from_file_location(
    "check_assembly", Path(__file__).parents[1] / "benchmarks" / "check_assembly.py"
)
check = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(check)


def test_least_squares_cost_matches_add_task_costs():
    check.check_cost(np.random.default_rng(0))


def test_euler_fast_path_matches_reference():
    check.check_euler(np.random.default_rng(1))


def test_wrench_map_matches_eq8_blocks():
    check.check_wrench_map(np.random.default_rng(2))
