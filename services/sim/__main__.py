"""`python -m services.sim --stack run.json [zenoh options]` (see safewbc/service.py)."""

from safewbc.runtime.service import run_as_main

from .gateway import build

if __name__ == "__main__":
    run_as_main("sim", build)
