"""`safewbc robot-sim <robot>`: the stand-in robot as its own process on DDS.

On the wall clock: every physics step the drives take the newest genuine `rt/lowcmd` samples
(`MotorBus.take`; the rest are counted by reason) and MuJoCo steps; every `1/rate_hz` the process
writes a sealed `rt/lowstate` and, on `safewbc/ground_truth` (a topic no controller-side service
reads), the truth for judging estimates. A real G1 in low-level mode is limp until commanded;
`start_held` makes the drives hold the standing posture (the description's stop gains) until the
first command is taken, as a robot hanging in its gantry or handed over from its own controller.
At the end one JSON line reports the steps, states written and commands taken and rejected.
With `lockstep` the stand-in steps only when a command is taken: one state period per command,
then the state (deterministic runs through the stack, as fast as the controller goes).
"""

# no `from __future__ import annotations`: Cyclone DDS reads the field types at run time
import json
import signal
import sys
import threading
import time
from dataclasses import dataclass

from cyclonedds.core import ReadCondition, SampleState, WaitSet
from cyclonedds.domain import Domain, DomainParticipant
from cyclonedds.idl import IdlStruct
from cyclonedds.idl.types import float64, sequence
from cyclonedds.pub import DataWriter
from cyclonedds.qos import Policy, Qos
from cyclonedds.sub import DataReader
from cyclonedds.topic import Topic
from cyclonedds.util import duration

from schemas import Header, RobotState, key

from ..gateway import unitree_dds as dds
from ..robot.description import load_description
from ..robot.model import RobotModel
from ..runtime.mcap_log import McapLogger
from ..sim.perturbation import SimPerturbation
from .noise import ImuNoise
from .standin import StandIn, hold_command

GROUND_TRUTH_TOPIC = "safewbc/ground_truth"
REPEAT_S = 0.1


@dataclass
class GroundTruth_(IdlStruct, typename="safewbc.GroundTruth_"):
    t: float64
    q: sequence[float64]  # Pinocchio convention
    v: sequence[float64]


def run(
    robot_name: str,
    domain: int,
    duration_s: float,
    rate_hz: float = 500.0,
    loopback: bool = False,
    start_held: bool = False,
    stop: threading.Event | None = None,
    lockstep: bool = False,
    truth_log_path: str | None = None,
    imu_noise: ImuNoise | None = None,
    perturbation: SimPerturbation | None = None,
) -> dict:
    desc = load_description(robot_name)
    robot = RobotModel(desc)
    standin = StandIn(desc, robot, imu_noise=imu_noise, perturbation=perturbation)
    keep = Domain(domain, config=dds.loopback_config(domain)) if loopback else None
    p = DomainParticipant(domain)
    reliable = Qos(Policy.Reliability.Reliable(duration(seconds=1)), Policy.History.KeepLast(16))
    w_state = DataWriter(p, Topic(p, dds.LOWSTATE_TOPIC, dds.LowState_), qos=reliable)
    w_truth = DataWriter(p, Topic(p, GROUND_TRUTH_TOPIC, GroundTruth_), qos=reliable)
    r_cmd = DataReader(p, Topic(p, dds.LOWCMD_TOPIC, dds.LowCmd_), qos=reliable)
    if start_held:
        standin.bus.take(hold_command(standin, desc, robot))
        standin.bus.taken = 0  # the stand-in's own, not a received command
    dt = standin.sim.timestep
    every = max(1, int(round(1.0 / (rate_hz * dt))))
    n_steps = int(round(duration_s / dt))
    states = 0

    truth_log = TruthLog(truth_log_path, robot_name) if truth_log_path else None

    last: list = []  # the newest state written (repeated as is: reading the sensors again would
    # advance the IMU's noise and its interval, and a lockstep run would depend on the wall clock)

    def publish(repeat: bool = False) -> None:
        nonlocal states
        if repeat and last:
            w_state.write(last[0])
            return
        last[:] = [dds.lowstate_to_dds(standin.lowstate())]
        w_state.write(last[0])
        truth = standin.ground_truth()
        w_truth.write(GroundTruth_(truth["t"], truth["q"].tolist(), truth["v"].tolist()))
        if truth_log is not None:
            truth_log.write(states, truth, standin.leg_contacts)
        states += 1

    if lockstep:
        _lockstep(standin, r_cmd, publish, every, n_steps, stop)
    else:
        wall0 = time.perf_counter()
        for k in range(n_steps):
            if stop is not None and stop.is_set():
                break
            for m in dds.take_valid(r_cmd):
                standin.bus.take(dds.lowcmd_from_dds(m))
            standin.step()
            if (k + 1) % every == 0:
                publish()
            if (d := wall0 + (k + 1) * dt - time.perf_counter()) > 0:
                time.sleep(d)
    del keep
    if truth_log is not None:
        truth_log.close()
    return {
        "steps": standin.steps,
        "states": states,
        "commands_taken": standin.bus.taken,
        "commands_rejected": dict(standin.bus.rejected),
        "base_height_m": round(float(standin.ground_truth()["q"][2]), 4),
    }


class TruthLog:
    """The ground truth of every state written, as `RobotState` messages (source `robot_sim`) on
    the `state` channel of an MCAP of its own: the same shape as the gateway's states, so that
    `safewbc report` judges the run and the estimates on it (`evaluation.report`)."""

    def __init__(self, path: str, robot: str):
        self.logger = McapLogger(path, robot)
        self.key = key(robot, "state")

    def write(self, seq: int, truth: dict, leg_contacts: int) -> None:
        msg = RobotState(
            header=Header(seq=seq & 0xFFFFFFFF, stamp_ns=time.time_ns(), t=truth["t"], source="robot_sim"),
            tick=seq,
            q=truth["q"].tolist(),
            v=truth["v"].tolist(),
            wrenches={k: w.tolist() for k, w in truth["wrenches"].items()},
            other_contacts=truth["other_contacts"],
            leg_contacts=leg_contacts,
        )
        self.logger.write(self.key, msg.model_dump_json().encode(), seq=seq & 0xFFFFFFFF)

    def close(self) -> None:
        self.logger.close()


def _lockstep(standin: StandIn, r_cmd, publish, every: int, n_steps: int, stop) -> None:
    """Step one state period per command taken, then publish; until the first command the first
    state is repeated every `REPEAT_S` (a gateway that joins later still gets it)."""
    waitset = WaitSet(r_cmd.participant)
    waitset.attach(ReadCondition(r_cmd, SampleState.NotRead))
    publish()
    last_publish = time.monotonic()
    while standin.steps < n_steps and not (stop is not None and stop.is_set()):
        waitset.wait(duration(seconds=REPEAT_S))
        for m in dds.take_valid(r_cmd):
            if standin.bus.take(dds.lowcmd_from_dds(m)):
                for _ in range(every):
                    standin.step()
                publish()
                last_publish = time.monotonic()
        if standin.bus.taken == 0 and time.monotonic() - last_publish > REPEAT_S:
            publish(repeat=True)
            last_publish = time.monotonic()


def main(args) -> int:
    if not 0 < args.rate <= 1000:
        print(f"safewbc robot-sim: error: --rate {args.rate} outside (0, 1000] per second", file=sys.stderr)
        return 2
    if not args.duration > 0:
        print(f"safewbc robot-sim: error: --duration must be > 0, got {args.duration}", file=sys.stderr)
        return 2
    if not 0 <= args.domain <= 232:
        print(f"safewbc robot-sim: error: --domain {args.domain} outside 0..232 (DDS)", file=sys.stderr)
        return 2
    try:
        imu_noise = ImuNoise.model_validate_json(args.imu_noise) if args.imu_noise else None
        perturbation = SimPerturbation.model_validate_json(args.perturbation) if args.perturbation else None
    except ValueError as e:
        print(f"safewbc robot-sim: error: {' '.join(str(e).split())}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    report = run(
        args.robot,
        args.domain,
        args.duration,
        args.rate,
        args.loopback,
        args.start_held,
        stop,
        args.lockstep,
        args.truth_log,
        imu_noise,
        perturbation,
    )
    print(json.dumps(report), flush=True)
    return 0
