"""The experiments on the G1 stand-in over its own protocol, judged on its ground truth.

    .venv/bin/python benchmarks/unitree_standin.py [--scenarios squat,bow,arms,walk,stand]
        [--mode lockstep|realtime] [--seed 3] [--out out/unitree_standin]

Each scenario runs as `safewbc launch <scenario> --gateway unitree-g1 --robot-sim`: the gateway
speaks rt/lowcmd / rt/lowstate over loopback DDS to the stand-in process and acts on its state
estimate; the stand-in is not its model (masses and inertias ±10 %, link CoM offsets up to 1 cm,
joint friction up to 0.2 N m, drive armature ±20 %, torque constants ±5 %, seeded) and its IMU is
a MEMS one (attitude-filter noise, gyroscope and accelerometer noise and bias). `stand` is the
squat with zero depth and amplitude (20 s standing: the position drift). Prints one line per
run and writes `results.json` in the output directory and `results/unitree_standin_<mode>.json`.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from safewbc.evaluation.suite import STANDIN_IMU

RESULTS = Path(__file__).resolve().parent / "results"
DURATIONS = {"squat": 20.0, "bow": 8.0, "arms": 30.0, "walk": 20.0, "stand": 20.0}
IMU = STANDIN_IMU  # the main job's MEMS IMU (safewbc/evaluation/suite.py)


def perturbation(seed: int) -> dict:
    return {
        "seed": seed,
        "mass_scale": 0.1,
        "com_offset_m": 0.01,
        "joint_friction_nm": 0.2,
        "armature_scale": 0.2,
        "torque_constant_scale": 0.05,
    }


def run(scenario: str, duration: float, mode: str, seed: int, out: Path) -> dict:
    name = "squat" if scenario == "stand" else scenario
    cmd = [sys.executable, "-m", "safewbc.cli", "launch", name, "--gateway", "unitree-g1", "--robot-sim"]
    cmd += ["--mode", mode, "--duration", str(duration), "--out", str(out / scenario), "--quiet"]
    cmd += ["--stack-set", f"unitree.standin_imu={json.dumps(IMU)}"]
    cmd += ["--stack-set", f"unitree.standin_perturbation={json.dumps(perturbation(seed))}"]
    if scenario == "stand":
        cmd += ["--set", "depth=0", "--set", "amplitude=0"]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=30 * duration + 300)
    row = {"scenario": scenario, "rc": proc.returncode, "wall_s": round(time.monotonic() - t0, 1)}
    path = out / scenario / "summary.json"
    if not path.exists():
        row["error"] = (proc.stderr or proc.stdout)[-400:]
        return row
    s = json.loads(path.read_text())
    e = s.get("estimation") or {}
    barriers = {
        k: round(b["h_min"], 4) for k, b in s.get("barriers", {}).items() if b.get("h_min") is not None
    }
    row.update(
        fell=s["fell"],
        qp_failures=s["qp_failures"],
        com_rmse_mm=[None if x is None else round(1e3 * x, 2) for x in s["tasks"]["com"]["rmse"] or []],
        barrier_h_min=barriers,
        speed_mps=s.get("speed_mean_mps"),
        attitude_rms_rad=e.get("orientation_rms_rad"),
        velocity_rms_mps=e.get("velocity_rms_mps"),
        drift_max_m=e.get("position_drift_max_m"),
        contact_right=e.get("contact_right_share"),
        fz_rms_n=e.get("normal_force_rms_n"),
        checks_failed=[line.strip() for line in proc.stdout.splitlines() if "[FAIL]" in line],
    )
    return row


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--scenarios", default="squat,bow,arms,walk,stand")
    ap.add_argument("--mode", choices=["lockstep", "realtime"], default="lockstep")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--duration", type=float, default=None, help="override every scenario's duration")
    ap.add_argument("--out", default="out/unitree_standin")
    args = ap.parse_args()
    out = Path(args.out)
    rows = []
    for scenario in args.scenarios.split(","):
        if scenario not in DURATIONS:
            print(f"unitree_standin: error: unknown scenario {scenario!r}; known: {sorted(DURATIONS)}")
            return 2
        row = run(scenario, args.duration or DURATIONS[scenario], args.mode, args.seed, out)
        rows.append(row)
        print(json.dumps(row), flush=True)
    out.mkdir(parents=True, exist_ok=True)
    text = json.dumps({"mode": args.mode, "seed": args.seed, "imu": IMU, "runs": rows}, indent=2)
    (out / "results.json").write_text(text)
    (RESULTS / f"unitree_standin_{args.mode}.json").write_text(text)
    return 0 if all(r["rc"] == 0 for r in rows) else 1


if __name__ == "__main__":
    sys.exit(main())
