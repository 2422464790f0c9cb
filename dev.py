#!/usr/bin/env python3
"""Bootstrap and entry point: `python3 dev.py run` (main job) and `python3 dev.py test` (lint, tests).

Creates `.venv` at the repository root and installs the project from pyproject.toml, every
dependency at the version `constraints.txt` locks, when the environment is missing or one of those
files, setup.py or a C++ source changed since the last install. Needs only Python 3.11+ (and a
C++17 compiler for the compiled QP solve; without one the pure-Python fallback runs).

`python3 dev.py lock [SPEC ...]` re-resolves the dependencies from scratch in a throwaway
environment (the newest versions pyproject.toml allows, or those SPECs hold back, e.g.
`mujoco==4.0.1`) and rewrites constraints.txt; run `python3 dev.py test` before committing it.
"""

import hashlib
import os
import subprocess
import sys
import tempfile
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"


def bin_dir(env: Path) -> Path:
    return env / ("Scripts" if os.name == "nt" else "bin")


BIN = bin_dir(VENV)
STAMP = VENV / ".safewbc-installed"
CONSTRAINTS = ROOT / "constraints.txt"
PIP_QUIET = ["-m", "pip", "install", "--disable-pip-version-check", "-q"]
EXTRAS = "test,unitree"  # the test tools and the DDS gateway's dependencies


def ensure_env() -> None:
    if sys.version_info < (3, 11):
        sys.exit(f"safewbc needs Python 3.11+, this is {sys.version.split()[0]}")
    # what the install depends on: the project's metadata, the lock, the compiled sources
    sources = [ROOT / "pyproject.toml", CONSTRAINTS, ROOT / "setup.py"]
    sources += sorted(ROOT.glob("safewbc/**/*.cpp"))
    arch = os.environ.get("SAFEWBC_CXX_ARCH", "native").encode()  # setup.py's code generation
    digest = hashlib.sha256(b"".join(p.read_bytes() for p in sources) + arch).hexdigest()
    if STAMP.exists() and STAMP.read_text() == digest and (BIN / "python").exists():
        return
    if not (BIN / "python").exists():
        print(f"creating {VENV} ...", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    pip = [str(BIN / "python"), *PIP_QUIET]
    print("installing safewbc and its dependencies (first time: about a minute) ...", flush=True)
    subprocess.check_call(pip + ["--upgrade", "pip"])
    subprocess.check_call(pip + ["-c", str(CONSTRAINTS), "-e", f"{ROOT}[{EXTRAS}]"])
    STAMP.write_text(digest)


def lock(specs: list[str]) -> int:
    """Resolve the dependencies in a fresh environment and write them to constraints.txt."""
    with tempfile.TemporaryDirectory() as tmp:
        venv.EnvBuilder(with_pip=True).create(tmp)
        py = str(bin_dir(Path(tmp)) / "python")
        print(f"resolving {ROOT / 'pyproject.toml'} {' '.join(specs)} ...", flush=True)
        subprocess.check_call([py, *PIP_QUIET, f"{ROOT}[{EXTRAS}]", *specs])
        frozen = subprocess.check_output([py, "-m", "pip", "freeze", "--exclude-editable"], text=True)
    pins = sorted(
        (line for line in frozen.splitlines() if "==" in line and not line.startswith("safewbc==")),
        key=str.lower,
    )
    header = [
        "# Every dependency of safewbc (and its test tools) at one version: dev.py and deploy/Dockerfile",
        "# install with `-c constraints.txt`. Regenerate with `python3 dev.py lock [SPEC ...]` (SPEC holds",
        "# a package back, e.g. mujoco==4.0.1), then run `python3 dev.py test` before committing.",
        f"# Resolved with Python {sys.version.split()[0]}" + (f", held: {' '.join(specs)}" if specs else ""),
    ]
    CONSTRAINTS.write_text("\n".join(header + pins) + "\n")
    print(f"wrote {CONSTRAINTS} ({len(pins)} pins)")
    return 0


def main() -> int:
    cmd = sys.argv[1] if len(sys.argv) > 1 else "run"
    rest = sys.argv[2:]
    if cmd == "lock":
        return lock(rest)
    ensure_env()
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    if cmd == "run":
        return subprocess.call([str(BIN / "safewbc"), "suite", *rest], cwd=ROOT, env=env)
    if cmd == "test":  # lint and format check first (fast), then the tests
        for check in (["ruff", "check", "."], ["ruff", "format", "--check", "."]):
            if rc := subprocess.call([str(BIN / check[0]), *check[1:]], cwd=ROOT, env=env):
                hint = "(.venv/bin/ruff format . fixes formatting)"
                print(f"dev.py test: '{' '.join(check)}' failed {hint}", file=sys.stderr)
                return rc
        return subprocess.call([str(BIN / "python"), "-m", "pytest", *rest], cwd=ROOT, env=env)
    if cmd == "safewbc":
        return subprocess.call([str(BIN / "safewbc"), *rest], cwd=ROOT, env=env)
    sys.exit(f"usage: python3 dev.py [run|test|lock [SPEC...]|safewbc ARGS...] (got {cmd!r})")


if __name__ == "__main__":
    sys.exit(main())
