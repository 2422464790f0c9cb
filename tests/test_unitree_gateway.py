"""The stack on the robot's own protocol: `--gateway unitree-g1 --robot-sim` on loopback DDS.

The gateway talks rt/lowcmd / rt/lowstate to the stand-in process and estimates what the robot
does not measure; the run is judged on the stand-in's ground truth (`ground_truth.mcap`), which
no controller-side service reads.
"""

import json
import os
import random
import signal
import subprocess
import sys
from pathlib import Path

import pytest

pytest.importorskip("cyclonedds", reason="the unitree extra is not installed")

from safewbc.evaluation.report import build_report  # noqa: E402
from safewbc.experiments import acceptance, make_config  # noqa: E402
from safewbc.robot.description import load_description  # noqa: E402
from safewbc.robot.model import RobotModel  # noqa: E402
from safewbc.runtime.launch import Launch  # noqa: E402
from safewbc.runtime.mcap_log import messages_by_topic  # noqa: E402
from safewbc.runtime.stack import GatewayKind, StackConfig, UnitreeLinkConfig  # noqa: E402
from schemas import GatewayStatus, RobotState, SafetyStatus, TorqueCommand  # noqa: E402

ROOT = Path(__file__).resolve().parents[1]


def _stack(scenario: str, duration: float) -> StackConfig:
    stack = StackConfig.for_run(make_config(scenario, duration=duration), "lockstep")
    stack.gateway = GatewayKind.UNITREE_G1
    stack.unitree = UnitreeLinkConfig(domain=random.randint(1, 232), loopback=True, robot_sim=True)
    return stack


def _launch(stack, out, hooks=(), **kw):
    launch = Launch(stack, out, progress=False, wall_timeout_s=240.0, hooks=hooks, **kw)
    rc = launch.run()
    assert all(p.poll() is not None for p in launch.procs.values()), "a process was left running"
    return rc, launch


def _rows(path, topic, model):
    return [
        model.model_validate_json(raw) for _, raw in messages_by_topic(path).get(f"safewbc/g1/{topic}", [])
    ]


def test_a_squat_on_the_stand_in_passes_judged_on_its_ground_truth(tmp_path):
    rc, _ = _launch(_stack("squat", 2.5), tmp_path)
    assert rc == 0
    states = _rows(tmp_path / "run.mcap", "state", RobotState)
    assert states and all(s.estimated == ["base_pose", "base_velocity", "wrenches"] for s in states)
    summary = build_report(tmp_path / "run.mcap", plots=False)
    assert "ground truth" in summary.metrics_from
    e = summary.estimation
    assert e is not None and e.states_judged >= 1200 and e.states_without_truth == 0
    failed = [c for c in acceptance(summary) if c.passed is False]
    assert not failed, failed
    assert summary.loop["robot_states_rejected"] == {}
    # the monitor says which of its checks ran on estimates
    statuses = _rows(tmp_path / "run.mcap", "safety/status", SafetyStatus)
    assert statuses[-1].on_estimates == ["barriers", "cop", "fall", "friction", "zmp"]
    assert summary.safety.checks_on_estimates == statuses[-1].on_estimates


def test_killing_the_wbc_the_stand_in_gets_stop_commands_and_stays_up(tmp_path):
    def kill_wbc(launch):
        os.kill(launch.procs["wbc"].pid, signal.SIGKILL)

    stack = _stack("squat", 3.0)
    rc, _ = _launch(stack, tmp_path, hooks=[(1.0, kill_wbc)], stop_on_failure=False)
    assert rc != 0  # a service died: the launcher says so
    cmds = _rows(tmp_path / "run.mcap", "command", TorqueCommand)
    stops = [s for s in _rows(tmp_path / "run.mcap", "gateway/status", GatewayStatus) if s.mode != "torque"]
    assert stops and stops[0].mode == "hold" and "wbc" in stops[0].reason
    truth = _rows(tmp_path / "ground_truth.mcap", "state", RobotState)
    # the stand-in's states are stamped when it has taken a command and stepped: the first one after
    # the last wbc command answers the gateway's first stop command
    last_cmd = cmds[-1]
    after = [s for s in truth if s.header.t > last_cmd.header.t + 1e-9]
    assert after, "the stand-in got no command after the wbc died"
    dt_ms = (after[0].header.stamp_ns - last_cmd.header.stamp_ns) / 1e6
    print(f"last wbc command -> first stop command taken by the stand-in: {dt_ms:.1f} ms")
    # by the wbc's liveliness, not the command timeout; the 20 ms target is the machine's wall
    # clock (printed, measured by benchmarks), not asserted here
    assert dt_ms < 1000.0 * stack.command_timeout_s / 2, dt_ms
    base0 = RobotModel(load_description("g1")).standing_configuration()[2]
    assert truth[-1].header.t >= 2.9
    late = [s for s in truth if s.header.t >= 2.5]
    assert all(s.q[2] > 0.8 * base0 and s.other_contacts == 0 for s in late), "the robot did not stay up"


def test_no_controller_side_service_reads_the_ground_truth():
    """The truth exists only for judging: the services and the gateway's backend neither import
    the stand-in (its IMU noise settings are configuration, `robot_sim.noise`) nor the report that
    reads the truth, nor name its topic or its log."""
    code = (
        "import sys\n"
        "import services.sim.gateway, services.wbc.service, services.planner.service\n"
        "import services.safety_monitor.service\n"
        "import safewbc.gateway.unitree_backend, safewbc.gateway.unitree_link\n"
        "bad = [m for m in sys.modules\n"
        "       if m in ('safewbc.robot_sim.service', 'safewbc.robot_sim.standin',\n"
        "                'safewbc.evaluation.report')]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=ROOT, timeout=120)
    for folder in ("services", "safewbc/gateway", "safewbc/estimation"):
        for path in (ROOT / folder).rglob("*.py"):
            text = path.read_text()
            for word in ("ground_truth", "GroundTruth", "robot_sim"):
                assert word not in text, f"{path} names {word}"


def test_forged_and_replayed_dds_samples_are_dropped_counted_and_survived(tmp_path):
    """A participant on the robot's DDS domain replays genuine rt/lowcmd and rt/lowstate samples
    it recorded, sends them with a broken CRC, with NaN under a valid CRC, and as another machine:
    the stand-in and the gateway drop each kind and count it, and the squat passes on the truth."""
    import threading
    import time

    import numpy as np
    from cyclonedds.domain import Domain, DomainParticipant
    from cyclonedds.pub import DataWriter
    from cyclonedds.qos import Policy, Qos
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from safewbc.gateway import unitree_dds as dds
    from safewbc.gateway.unitree_hg import seal

    stack = _stack("squat", 2.5)
    dom = stack.unitree.domain
    keep = Domain(dom, config=dds.loopback_config(dom))
    p = DomainParticipant(dom)
    history = Qos(Policy.History.KeepLast(64))
    r_cmd = DataReader(p, Topic(p, dds.LOWCMD_TOPIC, dds.LowCmd_), qos=history)
    r_state = DataReader(p, Topic(p, dds.LOWSTATE_TOPIC, dds.LowState_), qos=history)
    w_cmd = DataWriter(p, Topic(p, dds.LOWCMD_TOPIC, dds.LowCmd_))
    w_state = DataWriter(p, Topic(p, dds.LOWSTATE_TOPIC, dds.LowState_))
    sent = {"cmd": 0, "state": 0}
    threads = []

    def attack(_launch):
        def run():
            cmds = [dds.lowcmd_from_dds(m) for m in dds.take_valid(r_cmd, 200)][:50]
            states = [dds.lowstate_from_dds(m) for m in dds.take_valid(r_state, 200)][:50]
            time.sleep(0.3)  # the robot has moved on: these are replays now
            for c in cmds:
                bad = c.copy()
                bad["crc"] ^= 0xFFFF
                nan = c.copy()
                nan["motor_cmd"]["tau"][0] = np.nan
                other = c.copy()
                other["mode_machine"] = (int(c["mode_machine"]) + 1) % 256
                for rec in (c, bad, seal(nan), seal(other)):
                    w_cmd.write(dds.lowcmd_to_dds(rec))
                    sent["cmd"] += 1
            for s in states:
                bad = s.copy()
                bad["crc"] ^= 1
                for rec in (s, bad):
                    w_state.write(dds.lowstate_to_dds(rec))
                    sent["state"] += 1

        t = threading.Thread(target=run)
        threads.append(t)
        t.start()

    dds.take_valid(r_cmd, 1000)
    try:
        rc, _ = _launch(stack, tmp_path, hooks=[(1.0, attack)])
    finally:
        for t in threads:
            t.join()
        del keep
    assert rc == 0 and sent["cmd"] > 0 and sent["state"] > 0, sent
    report = json.loads((tmp_path / "logs" / "robot_sim.log").read_text().strip().splitlines()[-1])
    dropped = report["commands_rejected"]
    print("stand-in dropped", dropped)
    for reason in ("replayed", "bad_crc", "non_finite", "wrong_mode_machine"):
        assert dropped.get(reason, 0) > 0, (reason, dropped)
    summary = build_report(tmp_path / "run.mcap", plots=False)
    rejected = summary.loop["robot_states_rejected"]
    print("gateway dropped", rejected)
    assert rejected.get("bad_crc", 0) > 0 and rejected.get("not_newer", 0) > 0, rejected
    failed = [c for c in acceptance(summary) if c.passed is False]
    assert not failed, failed
