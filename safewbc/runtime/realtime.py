"""Process-level realtime settings of a service: scheduling class and a settled heap.

The loop's latency depends on how fast the sim's and the wbc's threads get a CPU back when a
message arrives, so in realtime both ask for SCHED_FIFO (a hardware deployment does the same:
PREEMPT_RT + SCHED_FIFO for the gateway and the controller). `benchmarks/loop_benchmark.py`
measures the difference with and without it.

`request_fifo` is called before the Zenoh session opens, so Zenoh's threads and the Python
threads that deliver samples inherit the class. It never fails silently: the outcome, refused or
granted, is returned as text that the service logs and publishes in its `start` event, and the
report shows it next to the loop timing.
"""

from __future__ import annotations

import ctypes
import functools
import gc
import os


def request_fifo(priority: int) -> str:
    """Put the calling thread (and the threads it creates from now on) in SCHED_FIFO at
    `priority`. Returns what was obtained, e.g. "SCHED_FIFO 80" or
    "SCHED_OTHER (SCHED_FIFO 80 refused: [Errno 1] Operation not permitted)"."""
    if not hasattr(os, "sched_setscheduler"):
        return f"SCHED_OTHER (SCHED_FIFO {priority} unavailable on this OS)"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except OSError as e:
        return f"SCHED_OTHER (SCHED_FIFO {priority} refused: {e})"
    return f"SCHED_FIFO {priority}"


def request_idle() -> str:
    """Put the calling thread (and the threads it creates from now on) in SCHED_IDLE: it runs only
    on a CPU nothing else wants (any process may lower its own class). For a service that must
    never take CPU from the loop (the dashboard). Returns what was obtained, as `request_fifo`."""
    if not hasattr(os, "SCHED_IDLE"):
        return "SCHED_OTHER (SCHED_IDLE unavailable on this OS)"
    try:
        os.sched_setscheduler(0, os.SCHED_IDLE, os.sched_param(0))
    except OSError as e:
        return f"SCHED_OTHER (SCHED_IDLE refused: {e})"
    return "SCHED_IDLE"


def thread_policies() -> dict[str, int]:
    """How many of this process's threads run under each scheduling class (Linux /proc)."""
    names = {
        getattr(os, n): n
        for n in ("SCHED_OTHER", "SCHED_FIFO", "SCHED_RR", "SCHED_BATCH", "SCHED_IDLE")
        if hasattr(os, n)
    }
    counts: dict[str, int] = {}
    try:
        tids = os.listdir("/proc/self/task")
    except OSError:
        return counts
    for tid in tids:
        try:
            policy = names.get(os.sched_getscheduler(int(tid)), "other")
        except OSError:  # the thread ended meanwhile
            continue
        counts[policy] = counts.get(policy, 0) + 1
    return counts


def settle_heap() -> None:
    """Collect once and move every object that exists now (models, robot data, modules) to the
    permanent generation, so that the collections the loop triggers scan only young objects
    (a full collection right after building the wbc's controller took 11-17 ms,
    benchmarks/loop_probes.py); then hand the pages start-up freed back to the OS
    (`release_free_heap`), so resident memory, and its growth measured from here, is the loop's."""
    gc.collect()
    gc.freeze()
    release_free_heap()


@functools.cache
def _malloc_trim():
    """glibc's `malloc_trim`, or None where there is no glibc."""
    try:
        return ctypes.CDLL("libc.so.6").malloc_trim
    except (OSError, AttributeError):
        return None


def release_free_heap() -> bool:
    """Return the C heap's free pages to the OS (glibc `malloc_trim(0)`, every arena); False
    where there is no glibc. The allocator otherwise keeps what a burst freed (Zenoh's receive
    buffers, parsed samples) resident, which reads as growth (benchmarks/memory_growth.py)."""
    trim = _malloc_trim()
    if trim is None:
        return False
    trim(0)
    return True
