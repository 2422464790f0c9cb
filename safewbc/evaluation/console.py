"""What the command line prints about a run: its acceptance checks and its loop timing."""

from __future__ import annotations

from ..experiments import STOP_CHECK, acceptance
from .summary import Summary


def verdict(summary: Summary) -> tuple[bool, str]:
    """(passed, one line saying why not): a fall first, then a safe stop (what followed it was not
    the experiment), else the first failed check."""
    checks = acceptance(summary)
    failed = [c for c in checks if c.passed is False]
    if not failed:
        return True, "all checks passed"
    if summary.fell:
        return False, summary.end_reason()
    failed.sort(key=lambda c: c.name != STOP_CHECK)
    c = failed[0]
    more = f" (and {len(failed) - 1} more)" if len(failed) > 1 else ""
    return False, f"{c.name}: {c.measured}{more}"


def print_summary(s: Summary) -> bool:
    """Print the acceptance checks of a run; True when none failed."""
    print(f"\n== {s.scenario} ({s.robot}, {s.duration_s:.1f} s simulated) ==")
    for c in acceptance(s):
        label = "INFO" if c.passed is None else "PASS" if c.passed else "FAIL"
        print(f"  [{label}] {c.name:32s} {c.measured}")
    t = s.tick_us
    if t.median is not None:
        print(f"  controller tick: median {t.median} us, p99 {t.p99} us")
    ok, why = verdict(s)
    if not ok:
        print(f"  FAILED: {why}")
    return ok


def print_loop(loop: dict | None) -> None:
    """The distributed loop's timing (state->command latency at the sim, late commands)."""
    if not loop or "state_to_command_us" not in loop:
        return
    lat = loop["state_to_command_us"]
    line = (
        f"  loop ({loop.get('mode')}): state->command median {lat['median']:.0f} us, "
        f"p99 {lat['p99']:.0f} us, max {lat['max']:.0f} us"
    )
    if loop.get("late_share") is not None:
        share = 100 * loop["late_share"]
        line += f"; late commands {loop.get('late_commands')} of {loop.get('realtime_ticks')} ({share:.2f} %)"
    print(line)
    if (delay := loop.get("command_delay_us")) is not None and delay["p99"] > 0:
        print(
            f"  command delay (state -> acting): median {delay['median']:.0f} us, p99 {delay['p99']:.0f} us"
        )
    if loop.get("scheduling") and loop.get("mode") == "realtime":
        classes = ", ".join(f"{k} {v}" for k, v in sorted(loop["scheduling"].items()))
        wait = f"; wbc waits by {loop['wbc_wait']}" if loop.get("wbc_wait") else ""
        print(f"  scheduling: {classes}{wait}")
