"""Control math: tasks, contacts, barriers, the QP and the controller.

`references` is plain data (no solver); `qp` selects the ProxSuite build (`solver_backend`)
before it imports ProxSuite.
"""
