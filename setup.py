"""The compiled parts of safewbc (everything else is in pyproject.toml).

Two optional C++ extensions (pybind11 over Eigen), whose parts are each the twin of a Python
reference that documents it and runs where the extension is not built
(`safewbc/control/compiled.py`): `safewbc.control._active_set` (the QP's warm active-set solve,
`active_set.py`) and `safewbc.control._kernels`, one translation unit with a submodule per twin:
`reduced_assembly` (the reduced QP's per-tick assembly, `qp.py`), `tasks` (the task outputs'
arithmetic, `tasks.py`), `barriers` (the frame-axis barriers', `barriers.py`), `joint_feedback`
(a swing leg's joint-loop step, `joint_feedback.py`) and `contacts` (the contact rows of the
controller's domain update, `controller.py`). Their build
needs a C++17 compiler; pybind11 and Eigen's headers (cmeel-eigen) come from the build
requirements. Without a compiler the install still succeeds (the extensions are optional) and
`python3 dev.py test` reports it.

Code generation: for the CPU the install runs on (`-march=native`, where the compiler takes it;
AVX2/FMA make Eigen's small dense products ~2x faster here), since the install builds from source
on the machine it runs on. An image built for other machines sets SAFEWBC_CXX_ARCH to a portable
target (e.g. `x86-64-v2`), or to `none` for the compiler's default.
"""

import os
from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from setuptools import Extension, setup
from setuptools.command.build_ext import build_ext

ARCH = os.environ.get("SAFEWBC_CXX_ARCH", "native")
# _kernels.cpp includes _reduced_assembly, _tasks, _barriers, _joint_feedback and _contacts.cpp
EXTENSIONS = ("_active_set", "_kernels")


def _eigen_include() -> str:
    try:
        root = Path(distribution("cmeel-eigen").locate_file("cmeel.prefix/include/eigen3"))
    except PackageNotFoundError as e:
        raise RuntimeError("building safewbc needs cmeel-eigen (a build requirement)") from e
    if not (root / "Eigen" / "Dense").exists():
        raise RuntimeError(f"cmeel-eigen installed without Eigen's headers at {root}")
    return str(root)


class _BuildExt(build_ext):
    """Adds -march=$SAFEWBC_CXX_ARCH when the compiler accepts it (said on the build log); builds
    the extensions in parallel."""

    def finalize_options(self):
        super().finalize_options()
        if self.parallel is None:  # the extensions are independent: compile them side by side
            self.parallel = os.cpu_count() or 1

    def build_extensions(self):
        if ARCH != "none":
            from pybind11.setup_helpers import has_flag

            flag = f"-march={ARCH}"
            if has_flag(self.compiler, flag):
                for ext in self.extensions:
                    ext.extra_compile_args.append(flag)
            else:
                print(f"safewbc: the compiler rejects {flag}; building for its default target")
        super().build_extensions()


def _extension(name: str) -> Extension:
    import pybind11

    return Extension(
        f"safewbc.control.{name}",
        [f"safewbc/control/{name}.cpp"],
        include_dirs=[pybind11.get_include(), _eigen_include()],
        extra_compile_args=["-std=c++17", "-O2", "-fvisibility=hidden", "-DNDEBUG"],
        language="c++",
        optional=True,
    )


setup(
    ext_modules=[_extension(name) for name in EXTENSIONS],
    cmdclass={"build_ext": _BuildExt},
)
