"""`python -m services.safety_monitor --stack run.json [zenoh options]` (see safewbc/service.py)."""

from safewbc.runtime.service import run_as_main

from .service import build

if __name__ == "__main__":
    # one malloc arena: its Zenoh threads receive every topic, and per-thread arenas each kept
    # their own free pages (resident memory, benchmarks/memory_growth.py)
    run_as_main("safety_monitor", build, heap_arenas=1)
