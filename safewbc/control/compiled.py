"""Which implementation of the controller's compiled parts runs.

Parts of the tick have a C++ twin (pybind11 over Eigen, built by setup.py as optional
extensions; all but the first are submodules of `_kernels`, one translation unit that includes
their files): the warm active-set solve (`active_set.py`, `_active_set.cpp`), the reduced QP's
assembly (`qp.py`, `_reduced_assembly.cpp`), the task outputs' arithmetic (`tasks.py`,
`_tasks.cpp`), the frame-axis barriers' and the self-collision sphere pairs' (`barriers.py`,
`_barriers.cpp`), the swing legs' joint-loop step (`joint_feedback.py`, `_joint_feedback.cpp`)
and the contact rows of the domain update (`controller.py`, `_contacts.cpp`). The Python code
is the reference and the fallback where no compiler was found at install time; tests hold each
pair to the same answers.

`SAFEWBC_COMPILED=python` (environment, read at import) selects the Python references everywhere;
`compiled` (the default) selects each twin that is built. `BACKENDS` says, per part, which runs.
"""

from __future__ import annotations

import os

CHOICE = os.environ.get("SAFEWBC_COMPILED", "compiled")
if CHOICE not in ("compiled", "python"):
    raise ValueError(f"SAFEWBC_COMPILED must be 'compiled' or 'python', got {CHOICE!r}")


def use(compiled_class):
    """The compiled class if it is built and selected, else None (the caller's Python reference)."""
    return compiled_class if compiled_class is not None and CHOICE == "compiled" else None


def backend(compiled_class) -> str:
    return "compiled" if use(compiled_class) is not None else "python"
