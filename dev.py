#!/usr/bin/env python3
"""Bootstrap and entry point: `python3 dev.py run` (main job) and `python3 dev.py test` (lint, tests).

Creates `.venv` at the repository root and installs the project from pyproject.toml when the
environment is missing or pyproject.toml changed since the last install. Needs only Python 3.11+.
"""

import hashlib
import os
import subprocess
import sys
import venv
from pathlib import Path

ROOT = Path(__file__).resolve().parent
VENV = ROOT / ".venv"
BIN = VENV / ("Scripts" if os.name == "nt" else "bin")
STAMP = VENV / ".safewbc-installed"


def ensure_env() -> None:
    if sys.version_info < (3, 11):
        sys.exit(f"safewbc needs Python 3.11+, this is {sys.version.split()[0]}")
    digest = hashlib.sha256((ROOT / "pyproject.toml").read_bytes()).hexdigest()
    if STAMP.exists() and STAMP.read_text() == digest and (BIN / "python").exists():
        return
    if not (BIN / "python").exists():
        print(f"creating {VENV} ...", flush=True)
        venv.EnvBuilder(with_pip=True).create(VENV)
    pip = [str(BIN / "python"), "-m", "pip", "install", "--disable-pip-version-check", "-q"]
    print("installing safewbc and its dependencies (first time: about a minute) ...", flush=True)
    subprocess.check_call(pip + ["--upgrade", "pip"])
    subprocess.check_call(pip + ["-e", f"{ROOT}[test]"])
    STAMP.write_text(digest)


def main() -> int:
    cmd = sys.argv[1] if len(sys.argv) > 1 else "run"
    rest = sys.argv[2:]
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
    sys.exit(f"usage: python3 dev.py [run|test|safewbc ARGS...] (got {cmd!r})")


if __name__ == "__main__":
    sys.exit(main())
