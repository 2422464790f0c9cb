"""`safewbc` command line.

safewbc run <scenario> [--duration S] [--out DIR] [--set key=value ...]     one process
safewbc launch <scenario> [--mode lockstep|realtime] [--duration S] [--out DIR] [--set ...]
                                   the four services over Zenoh, logged to DIR/run.mcap
safewbc report <file.mcap> [--out DIR]   summary.json and plots from a log alone
safewbc recover <in.mcap> <out.mcap>     rebuild a valid MCAP from a log cut by a crash
safewbc router [--listen ENDPOINT]       a Zenoh router (multi-machine deployments)
safewbc suite [--out DIR] [--local]      the main job: every experiment, with its acceptance checks
safewbc scenarios                        list scenarios and their parameters
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from .robot.description import DescriptionError
from .scenarios.config import SCENARIOS, ConfigError, make_config

# The experiment suite (the README's main job): name, scenario, overrides, timing mode.
SUITE = [
    ("squat", "squat", {"duration": 20.0}, "lockstep"),
    ("bow", "bow", {"duration": 8.0}, "lockstep"),
    ("arms", "arms", {"duration": 30.0}, "lockstep"),
    ("squat_com_floor", "squat_com_floor", {"duration": 20.0}, "lockstep"),
    ("walk", "walk", {"duration": 20.0}, "lockstep"),
]
# Paper IV-D: push magnitudes tried on the unconstrained controller (clearance barrier observed
# only), from the paper's 30 N up, until one makes the swing foot cross h = y_sw - d >= 0 or the
# legs touch; then the barrier runs at that magnitude and at 30 N.
PUSH_SEARCH_N = [30.0, 40.0, 50.0, 60.0, 80.0, 100.0]
# Realtime timing depends on the machine; it is measured (benchmarks/loop_benchmark.py) and can be
# added to the suite with --realtime.
REALTIME = [("squat_realtime", "squat", {"duration": 20.0}, "realtime")]


def _progress(label: str):
    def show(frac: float) -> None:
        n = int(frac * 30)
        sys.stderr.write(f"\r{label:8s} [{'#' * n}{'.' * (30 - n)}] {frac * 100:5.1f}%")
        sys.stderr.flush()

    return show


def _zmp_check(summary: dict) -> tuple[str, bool | None, str]:
    measured = f"min margin {summary['zmp_margin_min_m']} m"
    if summary.get("config", {}).get("passive_ankle"):
        # with a passive stance ankle the CoP is wherever the ankle puts it: reported, not enforced (paper IV-C)
        return ("ZMP margin (passive ankle: reported)", None, measured)
    return ("ZMP inside support polygon", (summary["zmp_margin_min_m"] or -1) > 0, measured)


def acceptance(summary: dict) -> list[tuple[str, bool, str]]:
    """The issue's acceptance criteria for a summary: (name, passed, measured)."""
    sc = summary["scenario"]
    tasks = summary["tasks"]
    checks = [
        ("no fall", not summary["fell"], f"fell={summary['fell']}"),
        ("zero QP failures", summary["qp_failures"] == 0, str(summary["qp_failures"])),
        _zmp_check(summary),
        (
            "friction satisfied",
            (summary["friction_margin_min"] or -1) > 0,
            f"min margin {summary['friction_margin_min']}",
        ),
        (
            "torques within limits",
            (summary["torque_ratio_max"] or 2) <= 1.0,
            f"max |u|/limit {summary['torque_ratio_max']}",
        ),
    ]
    com = tasks["com"]["rmse"] or [1, 1, 1]
    torso = tasks["torso"]["rmse"] or [1, 1, 1]
    if sc == "squat":
        checks.append(
            ("CoM RMSE <= 5 mm per axis", max(com) <= 0.005, f"{[round(c * 1e3, 2) for c in com]} mm")
        )
        checks.append(("torso RMSE <= 0.02 rad", max(torso) <= 0.02, f"{torso} rad"))
    if sc == "arms":
        b = summary["barriers"]
        checks.append(
            (
                "left fist h >= -1 mm (enforced)",
                (b["left_fist_height"]["h_min"] or -1) >= -0.001,
                f"h_min {b['left_fist_height']['h_min']} m",
            )
        )
        checks.append(
            (
                "right fist crosses by >= 2 cm (observed)",
                (b["right_fist_height"]["h_min"] or 0) <= -0.02,
                f"h_min {b['right_fist_height']['h_min']} m",
            )
        )
        checks.append(
            ("CoM RMSE <= 5 mm per axis", max(com) <= 0.005, f"{[round(c * 1e3, 2) for c in com]} mm")
        )
        checks.append(("torso RMSE <= 0.02 rad", max(torso) <= 0.02, f"{torso} rad"))
    if sc == "squat_com_floor":
        b = summary["barriers"]["com_floor"]
        away = tasks.get("com_away_from_floor", {}).get("rmse") or [1, 1, 1]
        checks.append(("CoM floor h >= -1 mm", (b["h_min"] or -1) >= -0.001, f"h_min {b['h_min']} m"))
        checks.append(
            (
                "CoM RMSE <= 5 mm away from the floor",
                max(away) <= 0.005,
                f"{[round(c * 1e3, 2) for c in away]} mm",
            )
        )
    if sc in ("walk", "push"):
        cfg = summary.get("config", {})
        b = summary["barriers"].get("swing_clearance", {})
        checks.append(
            (
                "no leg-leg contact",
                summary.get("leg_collisions", 1) == 0,
                f"{summary.get('leg_collisions')} MuJoCo contacts",
            )
        )
        if not b.get("enforced"):
            checks.append(("swing clearance (observed)", None, f"h_min {b.get('h_min')} m"))
        else:
            checks.append(
                (
                    "swing clearance h >= -1 mm",
                    (b.get("h_min") if b.get("h_min") is not None else -1) >= -0.001,
                    f"h_min {b.get('h_min')} m",
                )
            )
            if sc == "push":
                ref = summary.get("swing_reference_clearance_min_m")
                checks.append(
                    (
                        "planner reference crosses h = 0",
                        ref is not None and ref < 0,
                        f"reference h_min {ref} m",
                    )
                )
    if sc == "walk":
        changes = cfg.get("velocity_changes") or []
        if changes:  # the command in force at the end, measured from 2 s after it was given
            cmd, speed = (
                sorted(changes, key=lambda c: c["t"])[-1]["vx"],
                summary.get("speed_after_last_change_mps"),
            )
        else:
            cmd, speed = cfg.get("vx", 0.0), summary.get("speed_mean_mps")
        checks.append(
            (
                f"speed within 0.03 m/s of {cmd}",
                speed is not None and abs(speed - cmd) <= 0.03,
                f"{speed} m/s",
            )
        )
        if cfg.get("yaw_rate", 0.0) == 0.0:
            checks.append(
                (
                    "lateral drift <= 0.15 m",
                    (summary.get("lateral_drift_m") if summary.get("lateral_drift_m") is not None else 1)
                    <= 0.15,
                    f"{summary.get('lateral_drift_m')} m",
                )
            )
        else:
            yr = summary.get("yaw_rate_mean_rps")
            checks.append(
                (
                    f"yaw rate within 0.05 rad/s of {cfg['yaw_rate']}",
                    yr is not None and abs(yr - cfg["yaw_rate"]) <= 0.05,
                    f"{yr} rad/s",
                )
            )
    if sc == "bow":
        checks.append(("torso pitch RMSE <= 0.03 rad", torso[1] <= 0.03, f"{torso[1]} rad"))
        checks.append(
            (
                "CoM horizontal RMSE <= 1 cm",
                max(com[:2]) <= 0.01,
                f"{[round(c * 1e3, 2) for c in com[:2]]} mm",
            )
        )
    return checks


def _print_loop(loop: dict) -> None:
    """The distributed loop's timing line (state->command latency at the sim, late commands)."""
    if "state_to_command_us" not in loop:
        return
    lat = loop["state_to_command_us"]
    line = f"  loop ({loop.get('mode')}): state->command median {lat['median']:.0f} us, p99 {lat['p99']:.0f} us, max {lat['max']:.0f} us"
    if loop.get("late_share") is not None:
        line += f"; late commands {loop.get('late_commands')} of {loop.get('realtime_ticks')} ({100 * loop['late_share']:.2f} %)"
    print(line)
    if loop.get("scheduling") and loop.get("mode") == "realtime":
        print(
            "  scheduling: "
            + ", ".join(f"{k} {v}" for k, v in sorted(loop["scheduling"].items()))
            + (f"; wbc waits by {loop['wbc_wait']}" if loop.get("wbc_wait") else "")
        )


def _print_summary(s: dict) -> bool:
    print(f"\n== {s['scenario']} ({s['robot']}, {s['duration_s']:.1f} s simulated) ==")
    ok = True
    for name, passed, measured in acceptance(s):
        ok &= passed is not False
        label = "INFO" if passed is None else "PASS" if passed else "FAIL"
        print(f"  [{label}] {name:32s} {measured}")
    t = s["tick_us"]
    print(f"  controller tick: median {t['median']} us, p99 {t['p99']} us")
    return ok


def cmd_run(args) -> int:
    from .evaluation.runner import run_scenario

    fields = {} if args.duration is None else {"duration": args.duration}
    cfg = make_config(args.scenario, args.set, **fields)
    out = Path(args.out or f"out/{args.scenario}")
    res = run_scenario(cfg, out, progress=_progress(args.scenario))
    sys.stderr.write("\n")
    ok = _print_summary(res.summary)
    print(f"  wrote {out / 'summary.json'} and plots ({res.wall_s:.1f} s wall)")
    return 0 if ok else 1


def _suite_run(name: str, cfg, mode: str, root: Path, local: bool) -> tuple[dict | None, int]:
    """One suite entry: (summary, launch exit code); summary None when nothing was logged."""
    from .evaluation.runner import run_scenario

    out = root / name
    if local:
        summary = run_scenario(cfg, out, progress=_progress(name)).summary
        sys.stderr.write("\n")
        return summary, 0
    from .evaluation.report import build_report
    from .runtime.launch import Launch
    from .runtime.stack import StackConfig

    rc = Launch(StackConfig.for_run(cfg, mode), out, progress=True).run()
    if not (out / "run.mcap").exists():
        print(f"{name}: no log written (launch exit code {rc})")
        return None, rc
    return build_report(out / "run.mcap", out), rc


def _crossed(summary: dict) -> bool:
    h = summary["barriers"].get("swing_clearance", {}).get("h_min")
    return (h is not None and h < 0) or (summary.get("leg_collisions") or 0) > 0


def cmd_suite(args) -> int:
    """Every experiment through the distributed stack (or in one process with --local)."""
    root = Path(args.out)
    all_ok = True
    results = {}

    def record(name, summary, rc, mode):
        nonlocal all_ok
        if summary is None:
            all_ok = False
            results[name] = {"passed": False, "mode": mode, "summary": None}
            return
        ok = _print_summary(summary) and rc == 0
        _print_loop(summary.get("loop", {}))
        all_ok &= ok
        results[name] = {
            "passed": ok,
            "mode": "local" if args.local else mode,
            "summary": str(root / name / "summary.json"),
        }

    for name, scenario, fields, mode in SUITE + (REALTIME if args.realtime else []):
        if args.only and name not in args.only:
            continue
        if args.local and mode == "realtime":
            continue
        summary, rc = _suite_run(name, make_config(scenario, [], **fields), mode, root, args.local)
        record(name, summary, rc, mode)
    if not args.only or "push" in args.only:
        all_ok = _push_experiment(root, args.local, record, results) and all_ok
    root.mkdir(parents=True, exist_ok=True)
    (root / "suite.json").write_text(json.dumps(results, indent=2))
    print(f"\nsuite: {'ALL PASSED' if all_ok else 'SOME CHECKS FAILED'} -> {root}/")
    return 0 if all_ok else 1


def _push_experiment(root: Path, local: bool, record, results: dict) -> bool:
    """Paper IV-D: the smallest push (from 30 N up) that makes the unconstrained controller cross
    the clearance or collide, then the barrier at that magnitude and at 30 N. False when no
    magnitude crossed (the barrier runs report through `record`)."""
    found = None
    tried = []
    runs: dict[str, dict] = {}
    for force in PUSH_SEARCH_N:
        name = f"push_unconstrained_{force:g}N"
        summary, rc = _suite_run(
            name, make_config("push", [], push_force=force, clearance_barrier=False), "lockstep", root, local
        )
        if summary is None:
            record(name, None, rc, "lockstep")
            return False
        runs[f"unconstrained_{force:g}N"] = summary
        crossed = _crossed(summary)
        h = summary["barriers"]["swing_clearance"]["h_min"]
        tried.append(
            {
                "force_n": force,
                "h_min_m": h,
                "leg_collisions": summary.get("leg_collisions"),
                "fell": summary["fell"],
                "crossed": crossed,
            }
        )
        print(
            f"\n== {name}: swing clearance h_min {h} m, leg contacts {summary.get('leg_collisions')}, fell={summary['fell']} "
            f"-> {'CROSSED' if crossed else 'held'} =="
        )
        results[name] = {
            "passed": True,
            "mode": "local" if local else "lockstep",
            "summary": str(root / name / "summary.json"),
            "crossed": crossed,
        }
        if crossed:
            found = force
            break
    results["push_search"] = {"tried": tried, "smallest_crossing_force_n": found, "passed": found is not None}
    if found is None:
        print(f"\npush search: no magnitude in {PUSH_SEARCH_N} N made the unconstrained controller cross")
        return False
    print(f"\npush search: smallest crossing magnitude {found:g} N")
    for force in sorted({30.0, found}):
        name = f"push_barrier_{force:g}N"
        summary, rc = _suite_run(name, make_config("push", [], push_force=force), "lockstep", root, local)
        record(name, summary, rc, "lockstep")
        if summary is not None:
            runs[f"barrier_{force:g}N"] = summary
    side = {
        name: {k: s.get(k) for k in ("fell", "leg_collisions", "steps", "swing_reference_clearance_min_m")}
        | {"swing_clearance_h_min_m": s["barriers"]["swing_clearance"]["h_min"]}
        for name, s in sorted(runs.items())
    }
    results["push_side_by_side"] = side
    print("\npush, side by side:")
    for k, v in side.items():
        print(
            f"  {k:26s} h_min {v['swing_clearance_h_min_m']} m, reference h_min {v['swing_reference_clearance_min_m']} m, "
            f"leg contacts {v['leg_collisions']}, fell={v['fell']}"
        )
    return True


def cmd_launch(args) -> int:
    from .runtime.launch import Launch

    stack = _stack_from_args(args)
    out = Path(args.out or f"out/launch-{args.scenario}")
    rc = Launch(stack, out, router=args.router, progress=not args.quiet).run()
    mcap = out / "run.mcap"
    if not mcap.exists():
        print(f"safewbc: error: no log written ({mcap})", file=sys.stderr)
        return rc or 1
    from .evaluation.report import build_report

    summary = build_report(mcap, out)
    ok = _print_summary(summary)
    _print_loop(summary.get("loop", {}))
    print(f"  wrote {mcap}, {out / 'summary.json'} and plots")
    return rc or (0 if ok else 1)


def _stack_from_args(args):
    from .runtime.stack import StackConfig, apply_overrides

    fields = {} if args.duration is None else {"duration": args.duration}
    cfg = make_config(args.scenario, args.set, **fields)
    stack = StackConfig.for_run(
        cfg, args.mode, wbc_disabled_barriers=getattr(args, "wbc_disable_barrier", [])
    )
    return apply_overrides(stack, args.stack_set)


def cmd_stack(args) -> int:
    from .runtime.stack import write_stack

    stack = _stack_from_args(args)
    if args.mcap:
        stack.mcap_path = args.mcap
    path = write_stack(stack, args.out)
    print(f"wrote {path} (give it to every service: python -m services.<name> --stack {path} ...)")
    return 0


def cmd_report(args) -> int:
    from .evaluation.report import ReportError, build_report

    out = Path(args.out or Path(args.mcap).parent)
    try:
        summary = build_report(args.mcap, out)
    except ReportError as e:
        print(f"safewbc: error: {e}", file=sys.stderr)
        return 2
    _print_summary(summary)
    print(f"  wrote {out / 'summary.json'} and plots")
    return 0


def cmd_recover(args) -> int:
    from .runtime.mcap_log import recover

    stats = recover(args.src, args.dst)
    print(f"recovered {stats['messages']} messages on {stats['channels']} channels -> {args.dst}")
    return 0


def cmd_router(args) -> int:
    import threading

    import zenoh

    from .runtime.transport import zenoh_config

    cfg = zenoh_config("router", listen=args.listen or ["tcp/0.0.0.0:7447"], connect=args.connect)
    session = zenoh.open(cfg)
    print(
        f"zenoh router {session.zid()} listening on {args.listen or ['tcp/0.0.0.0:7447']} (Ctrl-C to stop)",
        flush=True,
    )
    stop = threading.Event()
    import signal

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    stop.wait()
    session.close()
    return 0


def cmd_scenarios(_args) -> int:
    for name, cls in SCENARIOS.items():
        print(name)
        for key, f in cls.model_fields.items():
            if key != "scenario":
                print(f"  {key} = {f.default!r}  {f.description or ''}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="safewbc", description="Safe whole-body task-space control (Paredes & Hereid) on MuJoCo"
    )
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="run one scenario in one process")
    r.add_argument("scenario")
    r.add_argument("--duration", type=float, default=None, help="simulated seconds")
    r.add_argument("--out", default=None, help="output directory (default out/<scenario>)")
    r.add_argument(
        "--set", action="append", default=[], metavar="KEY=VALUE", help="override a scenario parameter"
    )
    r.set_defaults(func=cmd_run)
    s = sub.add_parser("suite", help="run every experiment and check its acceptance criteria")
    s.add_argument("--out", default="out")
    s.add_argument(
        "--local", action="store_true", help="single-process runs instead of the distributed stack"
    )
    s.add_argument("--only", action="append", default=[], help="run only this experiment (repeatable)")
    s.add_argument(
        "--realtime", action="store_true", help="also run the 20 s realtime squat through the stack"
    )
    s.set_defaults(func=cmd_suite)
    sub.add_parser("scenarios", help="list scenarios and parameters").set_defaults(func=cmd_scenarios)
    la = sub.add_parser("launch", help="run a scenario through the four Zenoh services")
    la.add_argument("scenario")
    la.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    la.add_argument("--duration", type=float, default=None)
    la.add_argument("--out", default=None, help="output directory (default out/launch-<scenario>)")
    la.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    la.add_argument(
        "--stack-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a stack field: stale_command_periods, realtime_priority, wbc_wait, monitor.drain_hz, ...",
    )
    la.add_argument(
        "--router", default=None, help="connect all services as clients of this Zenoh router endpoint"
    )
    la.add_argument(
        "--wbc-disable-barrier",
        action="append",
        default=[],
        metavar="NAME",
        help="fault injection: the wbc leaves this barrier out (the monitor still checks it)",
    )
    la.add_argument("--quiet", action="store_true", help="no progress bar")
    la.set_defaults(func=cmd_launch)
    st = sub.add_parser("stack", help="write the run configuration (run.json) for services started by hand")
    st.add_argument("scenario")
    st.add_argument("--mode", choices=["lockstep", "realtime"], default="realtime")
    st.add_argument("--duration", type=float, default=None)
    st.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    st.add_argument(
        "--stack-set",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a stack field: stale_command_periods, realtime_priority, wbc_wait, monitor.drain_hz, ...",
    )
    st.add_argument("--mcap", default=None, help="where the monitor writes the log (default run.mcap)")
    st.add_argument("--out", default="run.json")
    st.set_defaults(func=cmd_stack)
    rp = sub.add_parser("report", help="summary and plots from an MCAP log")
    rp.add_argument("mcap")
    rp.add_argument("--out", default=None)
    rp.set_defaults(func=cmd_report)
    rc = sub.add_parser("recover", help="rebuild a valid MCAP from a log cut by a crash")
    rc.add_argument("src")
    rc.add_argument("dst")
    rc.set_defaults(func=cmd_recover)
    ro = sub.add_parser("router", help="run a Zenoh router")
    ro.add_argument(
        "--listen", action="append", default=[], help="endpoint to listen on (default tcp/0.0.0.0:7447)"
    )
    ro.add_argument(
        "--connect", action="append", default=[], help="another router to link with (one router per machine)"
    )
    ro.set_defaults(func=cmd_router)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, DescriptionError) as e:
        print(f"safewbc: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
