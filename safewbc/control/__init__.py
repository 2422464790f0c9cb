"""Control math: tasks, contacts, barriers, the QP and the controller.

Importing this package first selects the ProxSuite build (see `solver_backend`).
"""

from . import solver_backend  # noqa: F401  (must run before proxsuite is imported)
