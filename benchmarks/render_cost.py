"""What seeing the robot costs the main job (not a test): its wall time and its logs' size without
the Foxglove 3D channels and the video (`safewbc suite --no-viz --no-video`) and as it runs by
default (viz/* logged at 30 Hz, every launched run rendered to run.mp4 while the next one runs).

    .venv/bin/python benchmarks/render_cost.py [--only NAME ...]

Writes benchmarks/results/render_cost.json; prints the ratios (time: default / bare; MCAP bytes
per experiment: default / bare). Run it alone: both suites share this machine's two cores.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SAFEWBC = Path(sys.executable).parent / "safewbc"


def suite(out: Path, flags: list[str], only: list[str]) -> dict:
    cmd = [str(SAFEWBC), "suite", "--out", str(out), *flags, *[a for n in only for a in ("--only", n)]]
    t0 = time.monotonic()
    rc = subprocess.call(cmd, cwd=ROOT, stdout=subprocess.DEVNULL)
    wall = time.monotonic() - t0
    sizes = {
        d.name: sum(f.stat().st_size for f in d.glob("run*.mcap"))
        for d in sorted(out.iterdir())
        if d.is_dir() and any(d.glob("run*.mcap"))
    }
    videos = sorted(d.name for d in out.iterdir() if (d / "run.mp4").exists())
    return {"flags": flags, "rc": rc, "wall_s": round(wall, 1), "mcap_bytes": sizes, "videos": videos}


def main() -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--only", action="append", default=[], help="a suite part (repeatable; default all)")
    args = p.parse_args()
    with tempfile.TemporaryDirectory() as d:
        bare = suite(Path(d) / "bare", ["--no-viz", "--no-video"], args.only)
        full = suite(Path(d) / "default", [], args.only)
    ratio = {
        n: round(full["mcap_bytes"][n] / b, 3)
        for n, b in bare["mcap_bytes"].items()
        if n in full["mcap_bytes"]
    }
    out = {
        "date": time.strftime("%Y-%m-%d %H:%M"),
        "bare": bare,
        "default": full,
        "time_ratio": round(full["wall_s"] / bare["wall_s"], 3),
        "mcap_ratio": ratio,
        "mcap_ratio_total": round(sum(full["mcap_bytes"].values()) / sum(bare["mcap_bytes"].values()), 3),
    }
    path = ROOT / "benchmarks" / "results" / "render_cost.json"
    path.write_text(json.dumps(out, indent=2) + "\n")
    print(f"main job: {bare['wall_s']:.0f} s bare, {full['wall_s']:.0f} s with viz and video "
          f"({out['time_ratio']:.2f}x); videos: {len(full['videos'])}")  # fmt: skip
    print(f"MCAP bytes, default / bare: total {out['mcap_ratio_total']:.2f}x; " + ", ".join(
        f"{n} {r:.2f}x" for n, r in ratio.items()))  # fmt: skip
    print(f"suite exit codes: bare {bare['rc']}, default {full['rc']} (non-zero: a check failed, suite.json)")
    print(f"saved {path}")
    return 0 if bare["mcap_bytes"] and full["mcap_bytes"] else 1


if __name__ == "__main__":
    sys.exit(main())
