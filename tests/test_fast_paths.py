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


def test_compiled_contact_update_matches_the_python_one(g1_desc):
    """The domain update's contact rows, wrench map, ZMP rows and polygon rebuilds with the
    compiled contact kinematics and with the Python reference, over ticks in which the feet move
    (a rebuild every few ticks) and stand still."""
    import pinocchio as pin
    import pytest

    from safewbc.control import controller as C

    if C.CompiledContactKinematics is None:
        pytest.skip("the _contacts extension is not built (test_active_set checks the build)")
    ctrl = C.WholeBodyController(g1_desc)
    r = ctrl.robot
    contacts = ("left_sole", "right_sole")
    fast = C._Domain(r, g1_desc, contacts, "reduced", [])
    ref = C._Domain(r, g1_desc, contacts, "reduced", [])
    ref._contact_kinematics = None
    assert fast._contact_kinematics is not None
    rng = np.random.default_rng(3)
    q0 = r.standing_configuration()
    rebuilds = 0
    for k in range(40):
        step = rng.normal(0, 0.01 if k % 4 == 0 else 1e-5, r.nv)
        q0 = pin.integrate(r.model, q0, step)
        r.update(q0, rng.normal(0, 0.3, r.nv))
        before = fast.polygon
        fast.update(r)
        ref.update(r)
        rebuilds += before is not fast.polygon
        for name in ("J", "drift", "rows", "wrench_map", "polygon", "origin"):
            a, b = getattr(fast, name), getattr(ref, name)
            assert np.allclose(a, b, rtol=0, atol=1e-13), (k, name)
    assert 5 <= rebuilds < 40  # the moves rebuilt the polygon, the still ticks did not
    with pytest.raises(ValueError, match="one J"):
        fast._contact_kinematics.update([], [], [], [], fast.J, fast.drift)
