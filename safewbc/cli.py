"""`safewbc` command line.

safewbc run <scenario> [--duration S] [--out DIR] [--set key=value ...]     one process
safewbc launch <scenario> [--mode lockstep|realtime] [--duration S] [--out DIR] [--set ...]
               [--insecure]        the four services over Zenoh (mTLS unless --insecure),
                                   logged to DIR/run.mcap
safewbc report <file.mcap|DIR> [--out DIR]   summary.json and plots from a log (or a rotated set)
safewbc recover <in.mcap> <out.mcap>     rebuild a valid MCAP from a log cut by a crash
safewbc router [--listen EP | --config F] a Zenoh router (multi-machine deployments)
safewbc pki DIR --host HOST              certificates and mTLS/ACL configs for several machines
safewbc suite [--out DIR] [--local]      the main job: every experiment, with its acceptance checks
safewbc scenarios                        list scenarios and their parameters
"""

from __future__ import annotations

import argparse
import random
import signal
import sys
from pathlib import Path

from . import __version__
from .control.barriers import BarrierConfigError
from .evaluation.console import print_loop, print_summary
from .experiments import EXPERIMENTS, ConfigError, make_config
from .robot.description import DescriptionError

STACK_SET_HELP = "override a stack field (stale_command_periods, realtime_priority, wbc_wait, monitor.*, ...)"


def cmd_run(args) -> int:
    from .evaluation.runner import run_scenario

    fields = {} if args.duration is None else {"duration": args.duration}
    cfg = make_config(args.scenario, args.set, **fields)
    out = Path(args.out or f"out/{args.scenario}")
    res = run_scenario(cfg, out, progress_label=args.scenario)
    ok = print_summary(res.summary)
    print(f"  wrote {out / 'summary.json'} and plots ({res.wall_s:.1f} s wall)")
    return 0 if ok else 1


def cmd_suite(args) -> int:
    """Every experiment through the distributed stack (or in one process with --local)."""
    from .evaluation.suite import Suite

    suite = Suite(
        Path(args.out),
        local=args.local,
        only=args.only,
        realtime=args.realtime,
        secure=not args.insecure,
        video=not args.no_video,
        viz=not args.no_viz,
    )
    try:
        return 0 if suite.run_all() else 1
    except KeyboardInterrupt:
        print("safewbc: suite interrupted", file=sys.stderr)
        return 130


def cmd_launch(args) -> int:
    from .runtime.launch import Launch

    stack = _stack_from_args(args)
    out = Path(args.out or f"out/launch-{args.scenario}")
    if args.router and not args.insecure:
        print(
            "safewbc: error: --router connects the services as plain clients of that router: add "
            "--insecure to run so (for an authenticated router see `safewbc pki`)",
            file=sys.stderr,
        )
        return 2
    if args.insecure:
        print("safewbc: the plain wire (--insecure): any process reaching its ports may command the robot")
    if stack.dashboard.enabled:
        print(
            f"safewbc: live at ws://{stack.dashboard.host}:{stack.dashboard.port} (Foxglove: open connection)"
        )
    rc = Launch(stack, out, router=args.router, progress=not args.quiet, secure=not args.insecure).run()
    mcap = out / "run.mcap"
    if not mcap.exists():
        print(f"safewbc: error: no log written ({mcap})", file=sys.stderr)
        return rc or 1
    from .evaluation.report import ReportError, build_report

    try:
        summary = build_report(mcap, out)
    except ReportError as e:
        print(f"safewbc: error: {e} (service logs: {out / 'logs'})", file=sys.stderr)
        return rc or 1
    ok = print_summary(summary)
    print_loop(summary.loop)
    print(f"  wrote {mcap}, {out / 'summary.json'} and plots")
    return rc or (0 if ok else 1)


def _stack_from_args(args):
    from .runtime.stack import GatewayKind, StackConfig, apply_overrides

    fields = {} if args.duration is None else {"duration": args.duration}
    cfg = make_config(args.scenario, args.set, **fields)
    stack = StackConfig.for_run(
        cfg, args.mode, wbc_disabled_barriers=getattr(args, "wbc_disable_barrier", [])
    )
    stack = apply_overrides(stack, args.stack_set)
    gateway = getattr(args, "gateway", None)
    if gateway is not None:
        stack.gateway = GatewayKind(gateway)
    if getattr(args, "robot_sim", False):
        if stack.gateway != "unitree-g1":
            raise ConfigError("--robot-sim starts a stand-in for --gateway unitree-g1")
        # the stand-in on loopback DDS, in a domain of its own unless one was given
        domain = stack.unitree.domain or random.randint(1, 232)
        stack.unitree = stack.unitree.model_copy(
            update={"robot_sim": True, "loopback": True, "domain": domain}
        )
    live = getattr(args, "live", None)
    if live is not None:
        host, _, port = live.rpartition(":")
        if not port.isdigit() or not 1 <= int(port) <= 65535:
            raise ConfigError(f"--live {live!r}: expected [HOST:]PORT with a port 1-65535")
        stack.dashboard = stack.dashboard.model_copy(
            update={"enabled": True, "host": host or "127.0.0.1", "port": int(port)}
        )
    return stack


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

    log = Path(args.mcap)
    out = Path(args.out) if args.out else log if log.is_dir() else log.parent  # beside the log
    try:
        summary = build_report(args.mcap, out)
    except ReportError as e:
        print(f"safewbc: error: {e}", file=sys.stderr)
        return 2
    print_summary(summary)
    print(f"  wrote {out / 'summary.json'} and plots")
    if not args.no_video:
        from .evaluation.video import VIDEO, render_in_subprocess

        ok, why = render_in_subprocess(args.mcap, out)
        print(f"  wrote {out / VIDEO} and key frames" if ok else f"  {why}")
    return 0


def cmd_recover(args) -> int:
    from .runtime.mcap_log import LogError, recover

    try:
        stats = recover(args.src, args.dst)
    except LogError as e:
        print(f"safewbc: error: {e}", file=sys.stderr)
        return 2
    print(f"recovered {stats['messages']} messages on {stats['channels']} channels -> {args.dst}")
    return 0


def cmd_pki(args) -> int:
    from .runtime.security import write_deployment

    paths = write_deployment(Path(args.out), args.robot, args.host, args.port, args.days)
    print(f"wrote {len(paths)} Zenoh configs and their certificates in {args.out}/ (pki/ keys are 0600):")
    for p in paths:
        print(f"  {p}")
    return 0


def cmd_robot_sim(args) -> int:
    try:
        from .robot_sim import service
    except ImportError as e:  # cyclonedds: the `unitree` extra
        print(f"safewbc: error: robot-sim needs the unitree extra ({e})", file=sys.stderr)
        return 2
    return service.main(args)


def cmd_router(args) -> int:
    import threading

    import zenoh

    from .runtime.transport import zenoh_config

    if args.config:
        if args.listen or args.connect:
            print(
                "safewbc: error: --config replaces --listen/--connect (put them in the file)", file=sys.stderr
            )
            return 2
        cfg, where = zenoh_config(config_file=args.config), f"as configured in {args.config}"
    else:
        listen = args.listen or ["tcp/0.0.0.0:7447"]
        cfg, where = zenoh_config("router", listen=listen, connect=args.connect), f"listening on {listen}"
    if args.fifo is not None:  # before the session opens: its threads inherit the scheduling class
        from .runtime.realtime import request_fifo

        print(f"router scheduling: {request_fifo(args.fifo)}", flush=True)
    try:
        session = zenoh.open(cfg)
    except Exception as e:  # zenoh.ZError: a bad config or a port in use, said in one line
        print(f"safewbc: error: the router did not start: {str(e).splitlines()[0]}", file=sys.stderr)
        return 1
    print(f"zenoh router {session.zid()} {where} (Ctrl-C to stop)", flush=True)
    stop = threading.Event()

    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    stop.wait()
    session.close()
    return 0


def cmd_scenarios(_args) -> int:
    for name, exp in EXPERIMENTS.items():
        print(f"{name}: {(exp.config.__doc__ or '').strip().splitlines()[0]}")
        for key, f in exp.config.model_fields.items():
            if key != "scenario":
                default = f.get_default(call_default_factory=True)
                print(f"  {key} = {default!r}  {f.description or ''}")
    return 0


def main(argv: list[str] | None = None) -> int:
    if argv is None and hasattr(signal, "SIGPIPE"):  # `safewbc scenarios | head`: end quietly
        signal.signal(signal.SIGPIPE, signal.SIG_DFL)
    p = argparse.ArgumentParser(
        prog="safewbc", description="Safe whole-body task-space control (Paredes & Hereid) on MuJoCo"
    )
    p.add_argument("--version", action="version", version=f"safewbc {__version__}")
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
    wire = s.add_mutually_exclusive_group()
    wire.add_argument(
        "--insecure", action="store_true", help="the plain wire instead of mTLS with per-key access control"
    )
    wire.add_argument("--secure", action="store_true", help="the default wire, said explicitly")
    s.add_argument("--no-video", action="store_true", help="do not render run.mp4 and key frames")
    s.add_argument("--no-viz", action="store_true", help="the log without the Foxglove 3D channels (viz/*)")
    s.set_defaults(func=cmd_suite)
    sub.add_parser("scenarios", help="list scenarios and parameters").set_defaults(func=cmd_scenarios)
    rs = sub.add_parser("robot-sim", help="the stand-in robot on DDS (rt/lowstate, rt/lowcmd), wall clock")
    rs.add_argument("robot")
    rs.add_argument("--domain", type=int, default=0, help="DDS domain id")
    rs.add_argument("--duration", type=float, default=10.0, help="seconds of robot time")
    rs.add_argument("--rate", type=float, default=500.0, help="rt/lowstate per second (up to 1000)")
    rs.add_argument("--loopback", action="store_true", help="DDS on the loopback interface only")
    rs.add_argument(
        "--start-held", action="store_true", help="drives hold the standing posture until the first command"
    )
    rs.add_argument("--imu-noise", default=None, metavar="JSON", help='IMU noise, e.g. {"gyro_noise": 0.003}')
    rs.add_argument(
        "--perturbation",
        default=None,
        metavar="JSON",
        help='the model against the description, e.g. {"seed": 3}',
    )
    rs.add_argument("--truth-log", default=None, metavar="PATH", help="write the ground truth to this MCAP")
    rs.add_argument(
        "--lockstep", action="store_true", help="step one state period per command taken (no wall clock)"
    )
    rs.set_defaults(func=cmd_robot_sim)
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
        help=STACK_SET_HELP,
    )
    la.add_argument(
        "--router", default=None, help="connect all services as clients of this Zenoh router endpoint"
    )
    wire = la.add_mutually_exclusive_group()
    wire.add_argument(
        "--insecure",
        action="store_true",
        help="the plain wire: no certificates, no access control (default: the run's own CA, mTLS "
        "between the services, per-key access control)",
    )
    wire.add_argument("--secure", action="store_true", help="the default wire, said explicitly")
    la.add_argument(
        "--wbc-disable-barrier",
        action="append",
        default=[],
        metavar="NAME",
        help="fault injection: the wbc leaves this barrier out (the monitor still checks it)",
    )
    la.add_argument("--quiet", action="store_true", help="no progress bar")
    la.add_argument(
        "--gateway",
        choices=["mujoco", "unitree-g1"],
        default=None,
        help="the robot behind the gateway: MuJoCo in process (default) or a G1 over DDS "
        "(rt/lowstate, rt/lowcmd; --stack-set unitree.domain=N)",
    )
    la.add_argument(
        "--robot-sim",
        action="store_true",
        help="with --gateway unitree-g1: also start the stand-in G1 (`safewbc robot-sim`) on loopback DDS",
    )
    la.add_argument(
        "--live",
        nargs="?",
        const="127.0.0.1:8765",
        default=None,
        metavar="[HOST:]PORT",
        help="also serve the run live to Foxglove over its WebSocket protocol (the dashboard service; "
        "default 127.0.0.1:8765; 0.0.0.0:PORT for other machines: read-only, unauthenticated)",
    )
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
        help=STACK_SET_HELP,
    )
    st.add_argument("--mcap", default=None, help="where the monitor writes the log (default run.mcap)")
    st.add_argument("--out", default="run.json")
    st.set_defaults(func=cmd_stack)
    rp = sub.add_parser("report", help="summary and plots from an MCAP log")
    rp.add_argument("mcap")
    rp.add_argument("--out", default=None)
    rp.add_argument("--no-video", action="store_true", help="skip the video and key frames")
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
    ro.add_argument(
        "--config",
        default=None,
        help="a Zenoh json5 config (mTLS, access control: `safewbc pki` writes one)",
    )
    ro.add_argument(
        "--fifo", type=int, default=None, metavar="PRIORITY", help="SCHED_FIFO priority (1-99) for the router"
    )
    ro.set_defaults(func=cmd_router)
    pk = sub.add_parser("pki", help="certificates and mTLS/access-control configs for several machines")
    pk.add_argument("out", help="directory to write (ca.pem, certificates, router.json5, <identity>.json5)")
    pk.add_argument("--host", required=True, help="the router machine's name or IP, as the others dial it")
    pk.add_argument("--port", type=int, default=7447)
    pk.add_argument("--robot", default="g1")
    pk.add_argument("--days", type=int, default=365, help="certificate validity")
    pk.set_defaults(func=cmd_pki)
    args = p.parse_args(argv)
    try:
        return args.func(args)
    except (ConfigError, DescriptionError, BarrierConfigError) as e:
        print(f"safewbc: error: {e}", file=sys.stderr)
        return 2
    except OSError as e:  # an output directory that cannot be written, a file that cannot be read
        where = f": {e.filename}" if e.filename else ""
        print(f"safewbc: error: {e.strerror or e}{where}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
