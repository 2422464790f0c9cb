"""What the gateway's MuJoCo calls cost per control tick, in this process (no Zenoh): mj_step,
`MujocoSimulator.state()` and `foot_contacts()` on G1 standing, 2000 calls each, 3 rounds.

    .venv/bin/python benchmarks/sim_calls.py

Prints the MuJoCo version and microseconds per call (us) (compare versions before moving the lock).
"""

from __future__ import annotations

import time

import mujoco

from safewbc.evaluation.runner import RunSetup
from safewbc.experiments import experiment, make_config
from safewbc.sim.mujoco_sim import MujocoSimulator

N = 2000


def per_call_us(fn) -> float:
    t = time.perf_counter()
    for _ in range(N):
        fn()
    return (time.perf_counter() - t) / N * 1e6


def main() -> int:
    cfg = make_config("squat", [])
    setup = RunSetup.of(cfg)
    q0 = experiment("squat").planner(cfg, setup.robot).q0
    sim = MujocoSimulator(setup.desc, setup.robot.model, cfg.sim_dt, cfg.floor_friction, cfg.sim_perturbation)
    sim.reset(q0)
    print(f"mujoco {mujoco.__version__}")
    for r in range(3):
        step, state, contacts = per_call_us(sim.step), per_call_us(sim.state), per_call_us(sim.foot_contacts)
        print(f"round {r + 1}: mj_step {step:6.1f}, state() {state:5.1f}, foot_contacts() {contacts:6.1f} us")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
