"""Common entry point of the services: arguments, logging, signals, Zenoh node, lifecycle events.

    python -m services.<name> --stack run.json [--zenoh-config cfg.json5 | --listen EP --connect EP ...]

`build(node, stack, stop, args)` constructs the service (models, subscriptions); its `run()` is
the loop and returns the exit code. Between the two the heap is settled (`realtime.settle_heap`).
SIGTERM / SIGINT set a stop event; the service leaves its loop, publishes a `stop` event and
closes its Zenoh session on every exit path (a session left open can hang the process).

For development, `SAFEWBC_PROFILE_DIR=<dir>` (in the launcher's environment) runs each service's
loop under cProfile and writes `<dir>/<service>.prof`: the main thread only (Zenoh's callbacks run
on threads of their own), and slowed 2-3x, so a realtime run under it is not representative.
"""

from __future__ import annotations

import argparse
import faulthandler
import logging
import os
import signal
import sys
import threading
import time
from typing import Callable, Protocol

from schemas import RunMode, ServiceStart, ServiceStop

from .realtime import release_free_heap, request_fifo, request_idle, settle_heap, thread_policies
from .stack import StackConfig, load_stack
from .transport import Node, zenoh_config
from .wire_log import WireLogHandler


class Service(Protocol):
    def run(self) -> int: ...


def resident_kb() -> int | None:
    """This process's resident memory in kB (Linux /proc), None elsewhere."""
    try:
        with open("/proc/self/statm") as f:
            return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") // 1024
    except (OSError, ValueError, IndexError):
        return None


def memory_account(rss0: int | None) -> dict:
    """The stop events' memory fields: `rss_cached_kb`, resident memory as the loop left it (with the
    free pages the allocator kept); then, like the baseline `rss0` (`settle_heap`), right after
    they are returned to the OS (`release_free_heap`), `rss_kb` and `rss_growth_kb` = rss_kb − rss0:
    the growth counts memory in use, not where the allocator's cache happened to be at the stop
    (the monitor's swings by ~3 MB between its periodic trims)."""
    cached = resident_kb()
    release_free_heap()
    now = resident_kb()
    return {
        "rss_kb": now,
        "rss_growth_kb": None if now is None or rss0 is None else now - rss0,
        "rss_cached_kb": cached,
    }


def loop_cpu_s(node: Node) -> float | None:
    """The process's CPU time since its loop began (`node.cpu0_s`), None if it never began."""
    return None if node.cpu0_s is None else round(time.process_time() - node.cpu0_s, 3)


def run_loop(name: str, service: Service) -> int:
    """`service.run()`; under cProfile when SAFEWBC_PROFILE_DIR names a directory (module doc)."""
    out = os.environ.get("SAFEWBC_PROFILE_DIR")
    if not out:
        return service.run()
    import cProfile

    prof = cProfile.Profile()
    try:
        return prof.runcall(service.run)
    finally:
        prof.dump_stats(os.path.join(out, f"{name}.prof"))


def service_main(
    name: str,
    build: Callable[[Node, StackConfig, threading.Event, argparse.Namespace], "Service"],
    extra_args: Callable[[argparse.ArgumentParser], None] | None = None,
    argv=None,
) -> int:
    """Parse the service's arguments, open its Zenoh session, build it and run its loop."""
    p = argparse.ArgumentParser(prog=f"services.{name}", description=f"safewbc {name} service")
    p.add_argument(
        "--stack", required=True, help="run configuration JSON written by `safewbc launch` (run.json)"
    )
    p.add_argument(
        "--zenoh-config", default=None, help="Zenoh json5 config (else loopback peer from --listen/--connect)"
    )
    p.add_argument(
        "--mode", default="peer", choices=["peer", "client"], help="Zenoh mode without --zenoh-config"
    )
    p.add_argument(
        "--listen", action="append", default=[], help="Zenoh listen endpoint, e.g. tcp/127.0.0.1:7447"
    )
    p.add_argument("--connect", action="append", default=[], help="Zenoh connect endpoint")
    p.add_argument("--log-level", default="INFO")
    if extra_args:
        extra_args(p)
    args = p.parse_args(argv)
    logging.basicConfig(level=args.log_level.upper(), format=f"%(asctime)s {name} %(levelname)s %(message)s")
    # SIGUSR1 writes every thread's stack to stderr (the service's log): the launcher asks for it
    # before it kills a service that does not stop, so a hang in shutdown says where it is
    faulthandler.register(signal.SIGUSR1, all_threads=True)
    # Zenoh delivers samples on its own threads; a short GIL switch interval (default 5 ms) lets
    # them run within a fraction of a control period while the main thread computes
    sys.setswitchinterval(2e-4)
    log = logging.getLogger(f"safewbc.{name}")
    stop = threading.Event()

    def on_signal(signum, _frame):
        log.info("signal %d: stopping", signum)
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    try:
        stack = load_stack(args.stack)
    except Exception as e:
        log.error("%s", e)
        return 2
    scheduling = "default scheduler"
    if name == "dashboard" and stack.dashboard.idle:
        scheduling = request_idle()  # before the Zenoh session opens, as below
        (log.info if scheduling == "SCHED_IDLE" else log.warning)("scheduling: %s", scheduling)
    elif stack.mode == RunMode.REALTIME and name in stack.realtime_priority:
        # before the Zenoh session opens: its threads inherit the scheduling class
        scheduling = request_fifo(stack.realtime_priority[name])
        (log.info if scheduling.startswith("SCHED_FIFO") else log.warning)("scheduling: %s", scheduling)
    try:
        node = Node(
            name,
            stack.robot,
            zenoh_config(args.mode, args.listen, args.connect, args.zenoh_config),
            drop_when_congested=stack.mode == RunMode.REALTIME,
        )
    except Exception as e:
        log.error("cannot open the Zenoh session: %s", e)
        return 3
    events = node.publisher("events")
    wire_log = WireLogHandler(name, node.publisher("log"), clock=lambda: node.last_t)
    logging.getLogger().addHandler(wire_log)
    rc = 1
    try:
        events.put(
            0.0, service=name, event="start", detail=scheduling, data=ServiceStart(scheduling=scheduling)
        )
        service = build(node, stack, stop, args)
        settle_heap()  # after building the models, before the loop
        node.rss0_kb = resident_kb()  # memory growth is measured from here (the loop's)
        node.cpu0_s = time.process_time()  # and the loop's CPU time
        rc = run_loop(name, service)
    except Exception as e:  # report, then exit non-zero
        log.exception("failed")
        try:
            events.put(0.0, service=name, event="error", detail=f"{type(e).__name__}: {e}"[:2000])
        except Exception:
            pass
        rc = 1
    finally:
        logging.getLogger().removeHandler(wire_log)  # the stop event carries its account
        try:
            node.stats.update(log_records_sent=wire_log.sent, log_records_dropped=wire_log.dropped)
            events.put(
                0.0,
                service=name,
                event="stop",
                detail=f"exit code {rc}",
                data=ServiceStop(
                    exit_code=rc,
                    rejected=dict(node.rejected),
                    thread_policies=thread_policies(),
                    cpu_s=round(time.process_time(), 3),
                    loop_cpu_s=loop_cpu_s(node),
                    stats=dict(node.stats),
                    **memory_account(node.rss0_kb),
                ),
            )
        except Exception:
            pass
        node.close()
    return rc


def run_as_main(name: str, build, extra_args=None) -> None:
    sys.exit(service_main(name, build, extra_args))
