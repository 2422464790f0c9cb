"""The main job (`safewbc suite`, `python3 dev.py run`): every experiment with its acceptance checks.

Each experiment runs its own part (`Experiment.run_suite`): one run for most, the push search and
the barrier runs for `push`; then the parts that are not one experiment (`PARTS`: the
push-recovery envelope, in-process, `experiments/push_envelope.py`; the hardware gateway: walking
on the G1 stand-in over its own protocol, on estimates). A run goes through the
distributed stack (the four services over Zenoh, lockstep) and is judged from the summary rebuilt
from its log, or in one process with `--local`. `suite.json` in the output directory lists every
run and whether it passed.
"""

from __future__ import annotations

import json
import random
from pathlib import Path

from ..experiments import EXPERIMENTS, ConfigError, make_config, push_envelope
from .console import print_loop, print_summary
from .summary import Summary

# realtime timing depends on the machine (benchmarks/loop_benchmark.py measures it); --realtime
# adds this run: (name, scenario, overrides)
REALTIME = ("squat_realtime", "squat", {"duration": 20.0})


# parts of the suite that are not one experiment's runs: name -> procedure(suite) -> passed
def hardware_gateway(suite: "Suite") -> bool:
    """Walking on the G1 stand-in over its own DDS protocol (`--gateway unitree-g1 --robot-sim`):
    the controller acts on the gateway's estimates, the stand-in is not its model (the default
    `SimPerturbation`, seed 3) and its IMU is a MEMS one; judged on the stand-in's truth, with the
    estimator's errors. Needs the stack (skipped with --local)."""
    if suite.local:
        suite.say("hardware_gateway: skipped (--local: the stand-in needs the distributed stack)")
        return True
    from ..robot_sim.noise import ImuNoise
    from ..runtime.stack import GatewayKind, UnitreeLinkConfig
    from ..sim.perturbation import SimPerturbation

    link = UnitreeLinkConfig(
        domain=random.randint(1, 232),
        loopback=True,
        robot_sim=True,
        standin_imu=ImuNoise(**STANDIN_IMU),
        standin_perturbation=SimPerturbation(seed=3),
    )
    suite.say("\n# hardware gateway: walk on the G1 stand-in over DDS, on estimates")
    fields = {"gateway": GatewayKind.UNITREE_G1, "unitree": link}
    return suite.run_checked("walk_standin", "walk", {"duration": 10.0}, stack_fields=fields)


# a MEMS IMU: attitude-filter noise, gyroscope and accelerometer noise and bias (per axis, 1 sigma)
STANDIN_IMU = {
    "attitude_noise": 0.002,
    "gyro_noise": 0.005,
    "gyro_bias": 0.002,
    "accel_noise": 0.05,
    "accel_bias": 0.05,
}
PARTS = {"push_envelope": push_envelope.run_suite_part, "hardware_gateway": hardware_gateway}


class Suite:
    def __init__(
        self,
        root: Path,
        local: bool = False,
        only: list[str] | None = None,
        realtime: bool = False,
        secure: bool = True,
        video: bool = True,
        viz: bool = True,
    ):
        """`video`: render each launched run (run.mp4, key frames) while the next one runs; `viz`:
        the monitor logs what Foxglove draws (`viz/*`). Both on by default; off, they measure
        what they cost (`benchmarks/results/render-cost.md`)."""
        self.root, self.local, self.only, self.realtime = Path(root), local, list(only or []), realtime
        self.secure, self.video, self.viz = secure, video, viz
        if unknown := sorted(set(self.only) - set(self.names())):
            raise ConfigError(f"--only names unknown suite parts {unknown}; known: {self.names()}")
        self.results: dict[str, dict] = {}
        self.all_ok = True
        self._renders: list[
            tuple[str, object]
        ] = []  # (run, its video process): one renders while the next runs

    # --- used by the experiments ----------------------------------------------------------
    def say(self, text: str) -> None:
        print(text)

    def mode_label(self, mode: str) -> str:
        return "local" if self.local else mode

    def summary_path(self, name: str) -> str:
        return str(self.root / name / "summary.json")

    def run(
        self,
        name: str,
        scenario: str,
        overrides: dict,
        mode: str = "lockstep",
        judge: bool = False,
        stack_fields: dict | None = None,
    ) -> Summary | None:
        """One run; with `judge`, its checks are printed and recorded in the results. None when
        nothing was logged (the failure is recorded). `stack_fields`: StackConfig fields of the
        distributed run (the gateway, ...)."""
        cfg = make_config(scenario, [], **overrides)
        out = self.root / name
        if self.local:
            from .runner import run_scenario

            summary, rc = run_scenario(cfg, out, progress_label=name).summary, 0
        else:
            from ..runtime.launch import Launch
            from ..runtime.stack import StackConfig
            from .report import build_report

            stack = StackConfig.for_run(cfg, mode, **(stack_fields or {}))
            if not self.viz:
                stack.monitor = stack.monitor.model_copy(update={"viz_hz": 0.0})
            launch = Launch(stack, out, progress=True, secure=self.secure)
            rc = launch.run()
            if launch.interrupted:  # Ctrl-C / SIGTERM: the services are stopped; so is the suite
                raise KeyboardInterrupt
            if not (out / "run.mcap").exists():
                self.say(f"{name}: no log written (launch exit code {rc})")
                summary = None
            else:
                from .video import render_in_subprocess

                summary = build_report(out / "run.mcap", out)
                if self.video:
                    self._renders.append((name, render_in_subprocess(out / "run.mcap", out, wait=False)))
        if summary is None:
            self.all_ok = False
            self.results[name] = {"passed": False, "mode": self.mode_label(mode), "summary": None}
            return None
        if judge:
            ok = print_summary(summary) and rc == 0
            if rc != 0:
                self.say(
                    f"  FAILED: a service exited with an error (launch exit code {rc}; see {out / 'logs'})"
                )
            print_loop(summary.loop)
            self.all_ok &= ok
            self.results[name] = {
                "passed": ok,
                "mode": self.mode_label(mode),
                "summary": self.summary_path(name),
            }
        return summary

    def run_checked(
        self,
        name: str,
        scenario: str,
        overrides: dict,
        mode: str = "lockstep",
        stack_fields: dict | None = None,
    ) -> bool:
        summary = self.run(name, scenario, overrides, mode, judge=True, stack_fields=stack_fields)
        return summary is not None and self.results[name]["passed"]

    def finish_videos(self) -> None:
        """Wait for the videos still rendering; one line for each that could not be made (no GL:
        the runs' checks do not depend on it)."""
        from .video import finish

        for name, proc in self._renders:
            ok, why = finish(proc)
            if name in self.results:
                self.results[name]["video"] = ok
            if not ok:
                self.say(f"{name}: {why}")
        self._renders = []

    # --- the whole suite ------------------------------------------------------------------
    @staticmethod
    def names() -> list[str]:
        """What `--only` may name: the experiments, the other parts, the realtime run."""
        return [*EXPERIMENTS, *PARTS, REALTIME[0]]

    def selected(self, name: str) -> bool:
        return not self.only or name in self.only

    def run_all(self) -> bool:
        for exp in EXPERIMENTS.values():
            if self.selected(exp.name):
                self.all_ok = exp.run_suite(self) and self.all_ok
        for name, part in PARTS.items():
            if self.selected(name):
                self.all_ok = part(self) and self.all_ok
        name, scenario, overrides = REALTIME
        if self.realtime and not self.local and self.selected(name):
            self.run_checked(name, scenario, overrides, mode="realtime")
        self.finish_videos()
        self.root.mkdir(parents=True, exist_ok=True)
        (self.root / "suite.json").write_text(json.dumps(self.results, indent=2))
        self.say(f"\nsuite: {'ALL PASSED' if self.all_ok else 'SOME CHECKS FAILED'} -> {self.root}/")
        return self.all_ok
