"""`python -m services.dashboard --stack run.json [zenoh options]` (see safewbc/runtime/service.py)."""

from safewbc.runtime.service import run_as_main

from .service import build

if __name__ == "__main__":
    run_as_main("dashboard", build)
