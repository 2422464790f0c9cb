"""Memory of each service over a long lockstep run: resident memory after start-up and at the
stop, from the services' own stop accounts in the log (`rss_kb`, `rss_growth_kb`; both ends are
measured right after the service returned its free heap pages to the OS, and `rss_cached_kb` is the
stop's reading before that).

    .venv/bin/python benchmarks/memory_growth.py [--duration 60] [--scenario squat]
        [--rotate-mib 64]

Prints one line per service; writes results/memory_growth.json. The issue's bound: no service
grows by more than 5 MB over a 60 s lockstep squat.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

from safewbc.evaluation.report import ReportError, build_report
from safewbc.experiments import make_config
from safewbc.runtime.launch import Launch
from safewbc.runtime.mcap_log import log_files, messages_by_topic
from safewbc.runtime.stack import MonitorConfig, StackConfig


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--duration", type=float, default=60.0)
    p.add_argument("--scenario", default="squat")
    p.add_argument("--rotate-mib", type=int, default=64, help="MCAP rotation size (MiB)")
    p.add_argument("--out", type=Path, default=Path(__file__).parent / "results" / "memory_growth.json")
    p.add_argument(
        "--log-dir",
        type=Path,
        default=None,
        help="keep the run here and check every log file with the report",
    )
    args = p.parse_args()
    cfg = make_config(args.scenario, duration=args.duration)
    stack = StackConfig.for_run(
        cfg, "lockstep", monitor=MonitorConfig(mcap_rotate_bytes=args.rotate_mib << 20)
    )
    with tempfile.TemporaryDirectory() as tmp:
        d = args.log_dir or Path(tmp)
        wall0 = time.perf_counter()
        rc = Launch(stack, d, progress=False, wall_timeout_s=args.duration * 10 + 120).run()
        wall = time.perf_counter() - wall0
        files = log_files(d / "run.mcap")
        sizes = [f.stat().st_size for f in files]
        events = [json.loads(raw) for _, raw in messages_by_topic(d / "run.mcap")["safewbc/g1/events"]]
        reports = {}
        if args.log_dir is not None:  # every file alone must pass `safewbc report`
            for f in files:
                try:
                    s = build_report(f, None, plots=False)
                    reports[f.name] = f"ok: {s.duration_s:.1f} s"
                except ReportError as e:
                    reports[f.name] = f"FAILED: {e}"
                print(f"report {f.name}: {reports[f.name]}")
    services = {}
    for e in events:
        data = e.get("data") or {}
        if e["event"] == "stop" and data.get("rss_kb") is not None:
            services[e["service"]] = {k: data.get(k) for k in ("rss_kb", "rss_growth_kb", "rss_cached_kb")}
    for name, m in sorted(services.items()):
        mb = {k: None if v is None else v / 1024 for k, v in m.items()}
        print(
            f"{name:15s} resident {mb['rss_kb']:7.1f} MB (before returning free heap "
            f"{mb['rss_cached_kb']:.1f}), grew {mb['rss_growth_kb']:6.2f} MB"
        )
    print(f"log: {len(files)} file(s), {sum(sizes) / 2**20:.1f} MiB; launch rc {rc}; {wall:.0f} s wall")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(
        json.dumps(
            {
                "date": time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime()),
                "args": vars(args)
                | {"out": None, "log_dir": None if args.log_dir is None else str(args.log_dir)},
                "services": services,
                "log_files_bytes": sizes,
                "reports": reports,
                "launch_rc": rc,
            },
            indent=1,
        )
    )
    return 0 if rc == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
