"""`python -m services.safety_monitor --stack run.json [zenoh options]` (see safewbc/service.py)."""

from safewbc.runtime.service import run_as_main

from .service import build

if __name__ == "__main__":
    run_as_main("safety_monitor", build)
