"""Which ProxSuite build the controller uses: reproducible by default.

ProxSuite ships three builds (AVX-512, AVX2, plain) and picks the widest the CPU supports at
import. The vectorized builds give results that depend on memory addresses in the last bits
(the same QP solved by two solver objects can differ in the last bits of the torque), so two
processes fed the same inputs drift apart and a lockstep distributed run could not reproduce the
single-process run bit for bit. The plain build is bit-reproducible and somewhat slower
(`benchmarks/tick_benchmark.py` with and without `SAFEWBC_PROXSUITE_SIMD=1` measures the
difference). `SAFEWBC_PROXSUITE_SIMD=1` opts into the vectorized builds.

Import ProxSuite through this module (`from .solver_backend import proxsuite`, as `qp.py` does),
so the selection happens before the first import.
"""

from __future__ import annotations

import os
import sys
import types

SIMD = os.environ.get("SAFEWBC_PROXSUITE_SIMD", "0") not in ("0", "", "false", "no")


def select() -> str:
    """Make `import proxsuite` load the plain build unless SIMD was requested; returns its name."""
    if "proxsuite" in sys.modules:
        return sys.modules["proxsuite"]._submodule.__name__
    if not SIMD:
        # proxsuite/__init__.py asks proxsuite.instructionset which builds the CPU can run;
        # answering "none" makes it load the plain (non-vectorized) extension.
        stub = types.ModuleType("proxsuite.instructionset")
        stub.has_AVX512F = lambda: False
        stub.has_AVX2 = lambda: False
        sys.modules["proxsuite.instructionset"] = stub
    import proxsuite

    if not SIMD:
        del sys.modules["proxsuite.instructionset"]
    return proxsuite._submodule.__name__


BACKEND = select()
proxsuite = sys.modules["proxsuite"]
