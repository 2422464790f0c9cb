import numpy as np
import pytest

from safewbc.robot.description import load_description


@pytest.fixture(scope="session")
def g1_desc():
    return load_description("g1")


@pytest.fixture
def standing_problem(g1_desc):
    """A factory of one control tick of G1 standing on both soles at rest: (controller, q, v,
    references) with the CoM reference `com_offset` from the standing CoM and the torso upright."""
    from safewbc.control.controller import WholeBodyController
    from safewbc.control.references import References, TaskReference

    def make(barriers=(), com_offset=(0.0, 0.0, 0.0), com_acc=None):
        ctrl = WholeBodyController(g1_desc, barriers=barriers)
        r = ctrl.robot
        q = r.standing_configuration()
        v = np.zeros(r.nv)
        r.update(q, v)
        refs = References(
            contacts=("left_sole", "right_sole"),
            com=TaskReference(r.com() + np.asarray(com_offset), acc=com_acc),
            torso=TaskReference(np.zeros(3)),
        )
        return ctrl, q, v, refs

    return make
