"""The compiled parts of safewbc (everything else is in pyproject.toml).

One optional C++ extension, `safewbc.control._active_set` (pybind11 over Eigen): the QP's
warm active-set solve (`safewbc/control/active_set.py` documents it and is the pure-Python
fallback). Its build needs a C++17 compiler; pybind11 and Eigen's headers (cmeel-eigen) come from
the build requirements. Without a compiler the install still succeeds (the extension is optional)
and `safewbc.control.active_set.BACKEND` says "python"; `python3 dev.py test` reports it.
"""

from importlib.metadata import PackageNotFoundError, distribution
from pathlib import Path

from setuptools import Extension, setup


def _eigen_include() -> str:
    try:
        root = Path(distribution("cmeel-eigen").locate_file("cmeel.prefix/include/eigen3"))
    except PackageNotFoundError as e:
        raise RuntimeError("building safewbc needs cmeel-eigen (a build requirement)") from e
    if not (root / "Eigen" / "Dense").exists():
        raise RuntimeError(f"cmeel-eigen installed without Eigen's headers at {root}")
    return str(root)


def _extensions() -> list[Extension]:
    import pybind11

    return [
        Extension(
            "safewbc.control._active_set",
            ["safewbc/control/_active_set.cpp"],
            include_dirs=[pybind11.get_include(), _eigen_include()],
            extra_compile_args=["-std=c++17", "-O2", "-fvisibility=hidden", "-DNDEBUG"],
            language="c++",
            optional=True,
        )
    ]


setup(ext_modules=_extensions())
