"""The walk on the G1 stand-in, on the gateway's estimates, in one process: commands applied late
and robots that are not the model, judged on the stand-in's truth.

The controller and the planner act on `UnitreeG1Backend`'s estimates (IMU + legs, contact
wrenches from the momentum observer), as through `--gateway unitree-g1 --robot-sim`; the drives
take each command `--delay-ms` into the state period (a gateway's measure-to-apply latency,
deterministic here, unlike a realtime run). `--seeds` perturbs the stand-in (`SimPerturbation`),
`--imu mems` gives it the main job's MEMS IMU.

    .venv/bin/python benchmarks/standin_on_estimates.py [--hz 250] [--delay-ms 0 2] [--seeds -1]
        [--imu mems|ideal] [--duration 10]

Seed -1 is the nominal stand-in. One line per run: whether it fell (base below half its standing
height), QP failures, how often the estimated contact states agree with the truth (10 % of the
weight), and touchdown slips (2 ms samples where a foot carrying > 5 % of the weight has
|f_t| / f_z > 0.95; MuJoCo's floor friction is 1.0). Writes results/standin_on_estimates.json.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np

from safewbc.control.controller import WholeBodyController
from safewbc.evaluation.suite import STANDIN_IMU
from safewbc.experiments import RunSetup, experiment, make_config
from safewbc.gateway.unitree_backend import UnitreeG1Backend
from safewbc.physics import weight
from safewbc.robot_sim.noise import ImuNoise
from safewbc.robot_sim.standin import StandIn, StandInLink
from safewbc.sim.perturbation import SimPerturbation


class DelayedLink(StandInLink):
    """The drives take each command `delay_steps` physics steps into the state period: until
    then the previous command acts."""

    def __init__(self, standin: StandIn, state_period_s: float, delay_steps: int):
        super().__init__(standin, state_period_s)
        if not 0 <= delay_steps <= self.every:
            raise ValueError(f"delay of {delay_steps} steps is not within the period ({self.every})")
        self.delay_steps = delay_steps

    def send(self, cmd: np.ndarray) -> None:
        for _ in range(self.delay_steps):
            self.standin.step()
        if self.standin.bus.take(cmd):
            for _ in range(self.every - self.delay_steps):
                self.standin.step()
            self.pending = self.standin.lowstate()


def run(hz: float, delay_ms: float, seed: int, imu: str, duration: float) -> dict:
    cfg = make_config("walk", [f"duration={duration}", f"control_hz={hz}"])
    setup = RunSetup.of(cfg)
    desc, robot = setup.desc, setup.robot
    planner = experiment("walk").planner(cfg, robot)
    ctrl = WholeBodyController(desc, robot=robot, barriers=setup.specs, **cfg.controller_options())
    standin = StandIn(
        desc,
        robot,
        cfg.sim_dt,
        imu_noise=ImuNoise(**STANDIN_IMU) if imu == "mems" else None,
        perturbation=SimPerturbation(seed=seed) if seed >= 0 else None,
    )
    delay_steps = int(round(delay_ms * 1e-3 / cfg.sim_dt))
    backend = UnitreeG1Backend(desc, DelayedLink(standin, 1 / hz, delay_steps), hz)
    W = weight(robot.mass)
    fall_z = 0.5 * robot.standing_configuration()[2]
    qp_failures, agree, samples, slips, fell_at = 0, 0, 0, 0, None
    for _ in range(int(round(duration * hz))):
        q, v = backend.state()
        wrenches, _ = backend.foot_contacts()
        out = ctrl.compute(q, v, planner.references(backend.time, q, v, wrenches))
        qp_failures += not out.ok
        backend.step(out.torque)
        truth = standin.ground_truth()
        for name, on in backend.contacts.items():
            f = truth["wrenches"][name]
            agree += on == bool(f[2] > 0.1 * W)
            samples += 1
            slips += bool(f[2] > 0.05 * W and np.hypot(f[0], f[1]) / f[2] > 0.95)
        if truth["q"][2] < fall_z:
            fell_at = backend.time
            break
    return {
        "hz": hz,
        "delay_ms": delay_steps * cfg.sim_dt * 1e3,
        "seed": seed,
        "imu": imu,
        "fell_at_s": fell_at,
        "qp_failures": qp_failures,
        "contacts_agree_pct": round(100 * agree / max(1, samples), 2),
        "touchdown_slip_samples": slips,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--hz", type=float, default=250.0)
    p.add_argument("--delay-ms", type=float, nargs="+", default=[0.0, 2.0])
    p.add_argument("--seeds", type=int, nargs="+", default=[-1], help="SimPerturbation seeds; -1 nominal")
    p.add_argument("--imu", choices=("mems", "ideal"), default="mems")
    p.add_argument("--duration", type=float, default=10.0)
    p.add_argument(
        "--out", type=Path, default=Path(__file__).parent / "results" / "standin_on_estimates.json"
    )
    args = p.parse_args()
    rows = []
    for delay in args.delay_ms:
        for seed in args.seeds:
            r = run(args.hz, delay, seed, args.imu, args.duration)
            rows.append(r)
            fell = f"fell at {r['fell_at_s']:.2f} s" if r["fell_at_s"] is not None else "walked"
            print(
                f"{r['hz']:.0f} Hz, delay {r['delay_ms']:.0f} ms, seed {seed:2d}, {args.imu} IMU: {fell}, "
                f"QP failures {r['qp_failures']}, contacts {r['contacts_agree_pct']:.2f} %, "
                f"touchdown slip samples {r['touchdown_slip_samples']}",
                flush=True,
            )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    date = time.strftime("%Y-%m-%d %H:%M UTC", time.gmtime())
    args.out.write_text(
        json.dumps({"date": date, "args": vars(args) | {"out": None}, "runs": rows}, indent=1)
    )


if __name__ == "__main__":
    main()
