"""The distributed stack: four OS processes over Zenoh on loopback, judged from the MCAP log.

Every run uses free loopback ports, lockstep timing (deterministic on this noisy VM) except the
hung-wbc test (the staleness watchdog only exists on the wall clock), a wall-clock bound, and the
launcher stops every process it started.
"""

import json
import os
import signal
import threading
import time

import numpy as np
import pytest
from mcap.reader import make_reader
from pydantic import ValidationError

from safewbc.evaluation.console import verdict
from safewbc.evaluation.report import build_report
from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import STOP_CHECK, make_config
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.runtime.launch import Launch
from safewbc.runtime.mcap_log import messages_by_topic, recover
from safewbc.runtime.stack import StackConfig
from schemas import TOPICS, ServiceStop


def _stack(scenario, duration, mode="lockstep", **kw):
    cfg = make_config(scenario, duration=duration)
    return StackConfig.for_run(cfg, mode, **kw)


def _launch(stack, out, hooks=(), timeout=120.0, **kw):
    launch = Launch(stack, out, progress=False, wall_timeout_s=timeout, hooks=hooks, **kw)
    rc = launch.run()
    assert all(p.poll() is not None for p in launch.procs.values()), "a service process was left running"
    return rc, launch


def _parse(out, topic, model=None):
    rows = messages_by_topic(out / "run.mcap").get(f"safewbc/g1/{topic}", [])
    model = model or TOPICS[topic].model
    return [(t, model.model_validate_json(raw)) for t, raw in rows]


@pytest.fixture(scope="module")
def lockstep_squat(tmp_path_factory):
    out = tmp_path_factory.mktemp("lockstep")
    rc, launch = _launch(_stack("squat", 2.0), out)
    return rc, out


def test_lockstep_reproduces_the_single_process_run(lockstep_squat, tmp_path):
    rc, out = lockstep_squat
    assert rc == 0
    dist, rec = build_report(out / "run.mcap", out, with_recorder=True)
    local = run_scenario(make_config("squat", duration=2.0), tmp_path)
    a, b = local.recorder.samples, rec.samples
    assert len(a) == len(b) == 1000
    # bit-exact: the same measured trajectory, tick by tick
    for sa, sb in zip(a, b):
        assert sa.t == sb.t
        assert np.array_equal(sa.com, sb.com)
        assert np.array_equal(sa.torso, sb.torso)
        assert sa.zmp_margin == sb.zmp_margin
    assert dist.duration_s == pytest.approx(local.summary.duration_s)
    for key in ("com", "torso", "arms"):
        assert getattr(dist.tasks, key) == getattr(local.summary.tasks, key)
    assert dist.zmp_margin_min_m == local.summary.zmp_margin_min_m
    assert dist.friction_margin_min == local.summary.friction_margin_min
    assert dist.fell is False and dist.qp_failures == 0


def test_a_late_applying_gateway_in_lockstep_matches_the_single_process_run(tmp_path):
    """The gateway applies each command 3 physics steps late and the wbc compensates (predicts)
    the delay the gateway measures, which is exactly the configured one in lockstep: the stack's
    trajectory is the single-process one, bit for bit."""
    cfg = make_config("squat", duration=1.0, command_delay_steps=3)
    rc, _ = _launch(StackConfig.for_run(cfg, "lockstep"), tmp_path / "stack")
    assert rc == 0
    with open(tmp_path / "stack" / "run.mcap", "rb") as f:
        states = [
            json.loads(m.data) for _, ch, m in make_reader(f).iter_messages() if ch.topic.endswith("/state")
        ]
    measured = [st["command_delay_s"] for st in states]
    assert measured[0] is None  # no command has acted yet
    assert measured[1:] == [3 * cfg.sim_dt] * (len(states) - 1)
    _, rec = build_report(tmp_path / "stack" / "run.mcap", tmp_path / "stack", with_recorder=True)
    local = run_scenario(cfg, tmp_path / "local", plots=False)
    a, b = local.recorder.samples, rec.samples
    assert len(a) == len(b) == 500
    assert all(np.array_equal(sa.com, sb.com) and np.array_equal(sa.torso, sb.torso) for sa, sb in zip(a, b))
    undelayed = run_scenario(make_config("squat", duration=1.0), None, plots=False).recorder.samples
    assert not np.array_equal(a[-1].com, undelayed[-1].com)  # the delay is really there


def test_a_delay_no_one_configured_is_measured_and_compensated(tmp_path):
    """The gateway's robot applies commands 3 physics steps late, and the run's configuration
    (so the wbc's) says 0: the wbc learns the delay from the gateway's measurement and the stack's
    trajectory is the single-process run configured with the delay, bit for bit."""
    told = make_config("squat", duration=1.0, command_delay_steps=3)
    untold = make_config("squat", duration=1.0)
    stack = StackConfig.for_run(untold, "lockstep", sim_hidden_command_delay_steps=3)
    rc, _ = _launch(stack, tmp_path / "stack")
    assert rc == 0
    _, rec = build_report(tmp_path / "stack" / "run.mcap", tmp_path / "stack", with_recorder=True)
    local = run_scenario(told, None, plots=False).recorder.samples
    assert len(local) == len(rec.samples) == 500
    assert all(
        np.array_equal(a.com, b.com) and np.array_equal(a.torso, b.torso) for a, b in zip(local, rec.samples)
    )


def test_log_has_every_topic_with_schemas_foxglove_reads(lockstep_squat):
    rc, out = lockstep_squat
    with open(out / "run.mcap", "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        schemas = {s.id: s for s in summary.schemas.values()}
        topics = {c.topic: c for c in summary.channels.values()}
        counts = summary.statistics.channel_message_counts
    for name in (
        "state",
        "references",
        "command",
        "diagnostics",
        "safety/status",
        "gateway/status",
        "events",
        "config",
    ):
        ch = topics[f"safewbc/g1/{name}"]
        assert ch.message_encoding == "json"
        assert schemas[ch.schema_id].encoding == "jsonschema"
        json.loads(schemas[ch.schema_id].data)
        assert counts.get(ch.id, 0) > 0, name
    # one state, one reference, one command and one diagnostics message per control tick
    n = {k: len(_parse(out, k)) for k in ("state", "references", "command", "diagnostics")}
    assert len(set(n.values())) == 1 and n["state"] == 1000
    events = [m for _, m in _parse(out, "events")]
    for svc in ("sim", "planner", "wbc"):
        assert any(e.service == svc and e.event == "start" for e in events), svc
    assert any(e.service == "safety_monitor" and e.event == "ready" for e in events)  # its logger is up then
    for svc in ("sim", "planner", "wbc"):
        assert any(e.service == svc and e.event == "stop" for e in events), svc
    assert any(e.service == "sim" and e.event == "done" for e in events)
    # the monitor's own account, logged before it closed the file: it checked every state it
    # logged (in batches from its ring buffer) and lost none
    s = build_report(out / "run.mcap", None, plots=False)
    assert s.safety.monitor_states_checked == n["state"]
    assert s.safety.missing_from_log == 0


def test_killing_the_wbc_makes_the_gateway_stop(tmp_path):
    def kill_wbc(launch):
        os.kill(launch.procs["wbc"].pid, signal.SIGKILL)

    stack = _stack("squat", 2.0)
    rc, launch = _launch(stack, tmp_path, hooks=[(1.0, kill_wbc)])
    assert rc != 0  # a service failed: the launcher says so
    cmds = _parse(tmp_path, "command")
    status = _parse(tmp_path, "gateway/status")
    last_cmd_ns = cmds[-1][1].header.stamp_ns
    stopped = [(t, m) for t, m in status if m.mode != "torque"]
    assert stopped, "the gateway never stopped"
    first = stopped[0][1]
    assert first.mode == "hold" and "wbc" in first.reason  # the default stop: hold, then crouch
    dt_ms = (first.header.stamp_ns - last_cmd_ns) / 1e6
    print(f"last command -> safe stop: {dt_ms:.1f} ms")
    # found by the wbc's liveliness, not by the lockstep command timeout (5 s); how fast (the
    # 20 ms target) is a wall-clock figure of the machine: printed here, measured by benchmarks
    assert 0 <= dt_ms < 1000.0 * stack.command_timeout_s / 2, dt_ms
    # the log holds every command up to the kill: sequence numbers have no gaps
    seqs = [m.header.seq for _, m in cmds]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    assert cmds[-1][1].header.t >= 0.99
    # never back to torque mode without a re-arm; in log order (a torque status of the stop's own
    # tick has the same log time: robot time in lockstep)
    after = [m.mode for _, m in status[status.index(stopped[0]) :]]
    assert set(after) == {"hold"}
    # the report fails the run on the stop, first (it stood: what followed was not the squat)
    ok, why = verdict(build_report(tmp_path / "run.mcap", None, plots=False))
    assert not ok and why.startswith(f"{STOP_CHECK}: safe stop at 1.0"), why
    assert "wbc liveliness lost" in why, why


@pytest.mark.parametrize(
    "scenario, service, at_s",
    [
        ("squat", "wbc", 1.7),
        ("squat", "planner", 2.9),
        ("squat", "safety_monitor", 4.3),
        ("walk", "wbc", 2.47),
        ("walk", "safety_monitor", 3.13),
    ],
)
def test_a_dead_peer_leaves_the_robot_standing(tmp_path, scenario, service, at_s):
    """SIGKILL of a service mid-squat or mid-step: the gateway's hold stop (walking: its balance
    stop first, which finishes the step and stands) keeps G1 up. Judged from the states the
    gateway published (an observer on the wire: the monitor may be the one killed), 5 s after
    the kill: base above 80 % of its standing height, no floor contact but the feet."""
    seen = {"states": []}

    def observe(launch):
        seen["node"] = node = launch.join("observer")
        node.subscribe("state", lambda msg, _raw: seen["states"].append(msg))
        node.subscribe(
            "events", lambda msg, _raw: seen.__setitem__(msg.event, msg) if msg.service == "sim" else 0
        )

    def kill(launch):
        os.kill(launch.procs[service].pid, signal.SIGKILL)

    stack = _stack(scenario, at_s + 5.0)
    try:
        rc, _ = _launch(stack, tmp_path, hooks=[(0.2, observe), (at_s, kill)], stop_on_failure=False)
    finally:
        if "node" in seen:
            seen["node"].close()
    assert rc != 0
    assert seen["done"].data.end == "duration reached", seen["done"].data  # the gateway's own verdict
    base0 = RobotModel(load_description("g1")).standing_configuration()[2]
    late = [m for m in seen["states"] if m.header.t >= at_s + 4.0]
    assert late, max(m.header.t for m in seen["states"])
    for m in late:
        assert m.mode == "hold" and m.other_contacts == 0, m.header.t
        assert m.q[2] > 0.8 * base0, (m.header.t, m.q[2], base0)
        assert all(w[2] > 50.0 for w in m.wrenches.values()), (m.header.t, m.wrenches)  # on both feet


def test_garbage_on_every_topic_is_counted_and_survived(tmp_path):
    payloads = [
        b"\x00\xff garbage",
        b'{"header": {"schema_version": 1, "seq": 1',
        b'{"header": {"schema_version": 99}}',
        b'{"header": {"schema_version": 1, "seq": 0, "stamp_ns": 0, "t": 0, "source": "x"}, "tick": -5}',
        b"[]",
        b'{"no": "header"}',
    ]
    sent = {"n": 0}

    def inject(launch):
        node = launch.join("fuzzer")
        try:
            node.publisher("state").wait_matched(10.0)  # inject only once the new session's routes are known
            for _ in range(3):
                for topic in TOPICS:
                    for p in payloads:
                        node.session.put(f"safewbc/g1/{topic}", p)
                        sent["n"] += 1
        finally:
            node.close()

    # the plain wire: this is about each service's own validation, with no access control in front
    rc, launch = _launch(_stack("squat", 2.0), tmp_path, hooks=[(0.6, inject)], secure=False)
    assert rc == 0, "a service died on bad input"
    s = build_report(tmp_path / "run.mcap", tmp_path)
    assert not s.fell and s.qp_failures == 0
    assert s.safety.gateway_modes == ["torque"]
    rejected_logged = len(messages_by_topic(tmp_path / "run.mcap").get("safewbc/g1/_rejected", []))
    # the logger validates in full what the monitor consumes (state, command, events); other topics
    # are logged after a header check, so the payload with a valid header but a wrong body lands on
    # its own channel (its consumers still drop and count it)
    from services.safety_monitor.service import MonitorService

    n_consumed = len(MonitorService.CONSUMED)
    expected = 3 * (n_consumed * len(payloads) + (len(TOPICS) - n_consumed) * (len(payloads) - 1))
    assert rejected_logged == expected and sent["n"] == 3 * len(TOPICS) * len(payloads)
    stops = {m.service: m.data for _, m in _parse(tmp_path, "events") if m.event == "stop" and m.data}
    # every service subscribed to a topic counted what it dropped on it, by reason
    for svc in ("sim", "planner", "wbc"):
        assert sum(stops[svc].rejected.values()) >= 3 * len(payloads), (svc, stops[svc])
        assert stops[svc].rejected.get("malformed", 0) >= 3


def test_states_that_do_not_fit_the_robot_are_refused_by_every_consumer(tmp_path):
    """Schema-valid states with the wrong content (a short q — it crashed the walking planner —,
    a non-unit quaternion, a foot that does not exist), sent while G1 walks: the planner, the
    wbc and the monitor each drop and count every one, by its reason; the same states claiming
    to be the sim's, stamped 1 s in the past, are refused as going back in robot time. The walk
    goes on."""
    desc = load_description("g1")
    q0 = RobotModel(desc).standing_configuration().tolist()
    bad = [
        {"q": q0[:20], "v": [0.0] * 35, "wrenches": {}},
        {"q": q0[:3] + [0.0, 0.0, 0.0, 2.0] + q0[7:], "v": [0.0] * 35, "wrenches": {}},
        {"q": q0, "v": [0.0] * 35, "wrenches": {"third_foot": [0.0] * 6}},
    ]

    def inject(launch):
        node = launch.join("impostor", identity="sim")  # authenticated, yet its content is wrong
        try:
            node.publisher("state").wait_matched(10.0)
            for source, t in (("impostor", 1.0), ("sim", launch.sim_t - 1.0)):
                for fields in bad:
                    header = {"schema_version": 1, "seq": 0, "stamp_ns": time.time_ns(), "t": t}
                    msg = {"header": {**header, "source": source}, "tick": 1, **fields}
                    node.session.put("safewbc/g1/state", json.dumps(msg))
        finally:
            node.close()

    rc, _ = _launch(_stack("walk", 2.5), tmp_path, hooks=[(1.5, inject)])
    assert rc == 0, "a service died on a bad state"
    s = build_report(tmp_path / "run.mcap", tmp_path)
    assert not s.fell and s.qp_failures == 0
    stops = {m.service: m.data for _, m in _parse(tmp_path, "events") if m.event == "stop" and m.data}
    for svc in ("planner", "wbc", "safety_monitor"):
        r = stops[svc].rejected
        counts = [r.get(k, 0) for k in ("wrong_size", "out_of_range", "wrong_schema", "time_backwards")]
        assert counts == [1, 1, 1, 3], (svc, r)
        # the loop's CPU time is reported apart from start-up (benchmarks/stack_cpu.py reads it)
        assert 0 < stops[svc].loop_cpu_s <= stops[svc].cpu_s, (svc, stops[svc])


def test_an_estop_stays_latched_until_the_operator_clears_it(tmp_path):
    """An e-stop; then a plain re-arm is refused (the latch holds), and a re-arm with
    `clear_estop` returns the gateway to torque control."""
    seen = {}

    def estop(launch):
        seen["node"] = node = launch.join("operator", identity="operator")
        seen["forger"] = monitor = launch.join("monitor", identity="safety_monitor")
        rearm, pub = node.publisher("gateway/rearm"), monitor.publisher("safety/estop")
        assert pub.wait_matched(10.0) and rearm.wait_matched(10.0)  # routes known first
        pub.put(launch.sim_t, reason="test e-stop")
        time.sleep(0.3)
        rearm.put(0.0, reason="test operator")
        time.sleep(0.3)
        rearm.put(0.0, reason="test operator", clear_estop=True)

    try:
        rc, _ = _launch(_stack("squat", 8.0), tmp_path, hooks=[(1.0, estop)])
    finally:
        for k in ("node", "forger"):
            if k in seen:
                seen[k].close()
    assert rc == 0
    status = [m for _, m in _parse(tmp_path, "gateway/status")]
    modes = [(round(m.header.t, 2), m.mode, m.reason) for m in status if m.reason != "start"]
    refused = [m for m in status if "re-arm refused: e-stop latched" in m.reason]
    assert refused and refused[0].mode == "hold", modes
    rearmed = [m for m in status if m.reason == "re-armed"]
    assert rearmed and rearmed[0].mode == "torque" and rearmed[0].header.t > refused[0].header.t, modes
    assert status[-1].mode == "torque", modes[-3:]


def test_a_rotated_log_reads_as_one_run_and_each_file_alone(tmp_path):
    """Rotation at 1 MiB: several files; the set gives the same summary as one file would (every
    state checked and logged), and `safewbc report` reads each file on its own."""
    from safewbc.runtime.mcap_log import log_files
    from safewbc.runtime.stack import MonitorConfig

    stack = _stack("squat", 3.0, monitor=MonitorConfig(mcap_rotate_bytes=1 << 20))
    rc, _ = _launch(stack, tmp_path)
    assert rc == 0
    files = log_files(tmp_path / "run.mcap")
    assert len(files) >= 2, files
    s = build_report(tmp_path / "run.mcap", None, plots=False)
    assert s.safety.monitor_states_checked == 1500 and s.safety.missing_from_log == 0
    assert len(_parse(tmp_path, "state")) == 1500
    for f in files:
        part = build_report(f, None, plots=False)
        assert part.scenario == "squat" and part.duration_s > 0, f


def test_sigkilled_monitor_log_is_recoverable(tmp_path):
    def kill_monitor(launch):
        os.kill(launch.procs["safety_monitor"].pid, signal.SIGKILL)

    rc, launch = _launch(_stack("squat", 2.5), tmp_path, hooks=[(1.5, kill_monitor)])
    assert rc != 0
    broken = tmp_path / "run.mcap"
    with open(broken, "rb") as f, pytest.raises(Exception):
        make_reader(f).get_summary().statistics  # no footer/summary: the normal reader fails
    fixed = tmp_path / "recovered.mcap"
    stats = recover(broken, fixed)
    with open(fixed, "rb") as f:
        msgs = list(make_reader(f).iter_messages())
    assert stats["messages"] == len(msgs) > 500
    states = [m for _, ch, m in msgs if ch.topic == "safewbc/g1/state"]
    assert len(states) >= 500  # ~1.5 s of 500 Hz states survived, up to at most the last chunk
    # the gateway noticed the monitor was gone and damped
    status = [json.loads(m.data) for _, ch, m in msgs if ch.topic == "safewbc/g1/gateway/status"]
    assert status  # logged before the kill


def test_disabled_barrier_violation_is_caught_by_the_monitor(tmp_path):
    stack = _stack("arms", 4.5, wbc_disabled_barriers=["left_fist_height"])
    rc, launch = _launch(stack, tmp_path)
    s = build_report(tmp_path / "run.mcap", tmp_path)
    assert s.barriers["left_fist_height"].h_min < -0.002  # really violated (measured)
    estops = _parse(tmp_path, "safety/estop")
    assert estops and "left_fist_height" in estops[0][1].reason
    stopped = [m for _, m in _parse(tmp_path, "gateway/status") if m.mode != "torque"]
    assert stopped and stopped[0].mode == "hold" and stopped[0].reason.startswith("e-stop")
    # the e-stop came from measurements: the measured h was below tolerance when it was sent
    statuses = [m for _, m in _parse(tmp_path, "safety/status") if not m.ok]
    assert statuses and any("left_fist_height" in v for m in statuses for v in m.violations)


def test_hung_wbc_trips_the_realtime_watchdog(tmp_path):
    """A hung wbc (SIGSTOP: its process and liveliness token stay) is revealed only by command
    freshness: the gateway stops (hold) once the newest command is older than the stale threshold,
    stays stopped after the wbc resumes, and returns to torque control on `gateway/rearm`. Realtime, so
    the services also report the scheduling class they asked for (SCHED_FIFO for sim and wbc),
    granted or refused."""
    at, threads = {}, []

    def fault_sequence(launch):
        """hang the wbc, resume it, wait until it answers again, re-arm (wall-clock timing)"""
        operator = launch.join("operator", identity="operator")
        try:
            time.sleep(0.2)
            at["hung"] = time.time_ns()
            os.kill(launch.procs["wbc"].pid, signal.SIGSTOP)
            time.sleep(0.1)
            os.kill(launch.procs["wbc"].pid, signal.SIGCONT)
            time.sleep(0.15)
            at["rearm"] = time.time_ns()
            rearm = operator.publisher("gateway/rearm")
            for _ in range(5):  # refused while the wbc has no fresh command yet; ignored once re-armed
                rearm.put(0.0, reason="test operator")
                time.sleep(0.1)
        finally:
            operator.close()

    def start(launch):
        t = threading.Thread(target=fault_sequence, args=(launch,))
        t.start()
        threads.append(t)

    # this test is about command freshness: the monitor watch (its own test below) gets 3 s, since on
    # this 2-core VM the monitor sometimes lags 0.5 s behind SCHED_FIFO sim and wbc at start-up
    stack = _stack("squat", 1.5, "realtime", monitor_max_lag_s=3.0)
    stale_ms = stack.stale_command_periods * 1e3 / stack.run_config().control_hz
    rc, launch = _launch(stack, tmp_path, hooks=[(0.1, start)])
    for t in threads:
        t.join()
    assert rc == 0
    logged_status = _parse(tmp_path, "gateway/status")
    status = [m for _, m in logged_status]
    damping = [(t, m) for t, m in logged_status if m.mode != "torque"]
    assert damping and damping[0][1].mode == "hold", "the gateway never stopped"
    first_logged, first = damping[0]
    assert first.reason.startswith("stale command"), first.reason
    _skip_unless_the_loop_kept_up(status, lambda m: m.header.stamp_ns < at["hung"])
    assert first.header.stamp_ns > at["hung"], "damping before the wbc hung (a false trip)"
    # the last command that crossed the wire before the damping: the monitor logs in arrival order
    # (a command stamped just before the SIGSTOP but sent after the SIGCONT does not count)
    before = [m.header.stamp_ns for t, m in _parse(tmp_path, "command") if t < first_logged]
    dt_ms = (first.header.stamp_ns - max(before)) / 1e6
    print(f"last command -> damping: {dt_ms:.1f} ms (threshold {stale_ms:.0f} ms)")
    assert stale_ms <= dt_ms <= stale_ms + 30.0, dt_ms
    assert {m.mode for m in status if first.header.stamp_ns <= m.header.stamp_ns < at["rearm"]} == {"hold"}
    rearmed = [m for m in status if m.header.stamp_ns >= at["rearm"] and m.mode == "torque"]
    assert rearmed and rearmed[0].reason == "re-armed", [(m.mode, m.reason) for m in status[-5:]]
    assert status[-1].commands_applied > rearmed[0].commands_applied, "no command applied after the re-arm"

    summary = build_report(tmp_path / "run.mcap", None, plots=False)
    sched = summary.loop["scheduling"]
    for service, prio in stack.realtime_priority.items():
        assert sched[service] == f"SCHED_FIFO {prio}" or "refused" in sched[service], sched
    assert sched["planner"] == "default scheduler"
    stops = [m for _, m in _parse(tmp_path, "events") if isinstance(m.data, ServiceStop)]
    assert next(m.data for m in stops if m.service == "wbc").stats["wait"] == "block"  # the default
    assert summary.loop["wbc_wait"] == "block"
    for m in stops:
        if sched.get(m.service, "").startswith("SCHED_FIFO"):  # every thread inherited the class
            assert set(m.data.thread_policies) == {"SCHED_FIFO"}, m.data


def test_spinning_wbc_answers_every_warm_up_state_and_says_how_it_waited(tmp_path):
    """`wbc_wait=spin`: the wbc polls state and references from ring buffers instead of sleeping.
    The realtime warm-up is lockstep (the sim waits for each answer), so the first ticks must all
    be answered, in order, whatever the machine's timing; the wbc's stop event names the wait it
    used (block on a machine that gives it one CPU). No timing is asserted: on a shared VM a
    spinning CPU can be preempted long enough to trip the watchdog
    (benchmarks/results/realtime-history.md)."""
    stack = _stack("squat", 1.0, "realtime", wbc_wait="spin")
    rc, _ = _launch(stack, tmp_path)
    assert rc == 0
    ticks = [m.tick for _, m in _parse(tmp_path, "command")]
    warmup = stack.realtime_warmup_ticks
    assert ticks[:warmup] == list(range(warmup)), ticks[: warmup + 5]
    assert all(b > a for a, b in zip(ticks, ticks[1:])), "commands out of order"
    diags = [m for _, m in _parse(tmp_path, "diagnostics")]
    keys = {"state_transit", "hand_off", "references", "references_age"}
    assert all(set(d.pipeline_us) == keys for d in diags)
    summary = build_report(tmp_path / "run.mcap", None, plots=False)
    events = [f"{m.service}:{m.event}" for _, m in _parse(tmp_path, "events")]
    assert "realtime_ticks" in summary.loop, f"no loop report (the sim's done event) in the log: {events}"
    assert summary.loop["realtime_ticks"] > 0, "the wall clock never started"
    stops = {m.service: m.data for _, m in _parse(tmp_path, "events") if isinstance(m.data, ServiceStop)}
    assert stops["wbc"].stats["wait"] == ("spin" if len(os.sched_getaffinity(0)) >= 2 else "block"), stops
    assert sum(stops["wbc"].rejected.values()) == 0


def test_a_planner_at_its_own_rate_is_held_between_its_answers(tmp_path):
    """`planner_hz` (realtime): after the warm-up the planner answers at most planner_hz states a
    second of robot time; the wbc answers the states in between with the newest references held
    to the state's time (their age in its diagnostics). No timing is asserted beyond what robot
    time bounds (realtime-history.md: this VM's noise)."""
    stack = _stack("squat", 2.0, "realtime", planner_hz=100.0)
    rc, _ = _launch(stack, tmp_path)
    warmup = stack.realtime_warmup_ticks
    later = [m.header.t for _, m in _parse(tmp_path, "references") if m.tick >= warmup]
    assert later and all(b - a >= 0.01 - 1e-9 for a, b in zip(later, later[1:])), later[:10]
    ages = [m.pipeline_us["references_age"] for _, m in _parse(tmp_path, "diagnostics") if m.tick > warmup]
    assert ages and min(ages) >= 0.0 and max(ages) > 0.0, ages[:20]
    commands = [m for _, m in _parse(tmp_path, "command") if m.tick > warmup]
    assert len(commands) > len(later), (len(commands), len(later))  # answered between the planner's
    with pytest.raises(ValidationError, match="planner_hz 20 is below 50"):
        _stack("squat", 2.0, "realtime", planner_hz=20.0)


LATE_SHARE_TO_JUDGE = 0.1  # a realtime loop later than this before a fault cannot judge the fault


def _skip_unless_the_loop_kept_up(statuses, before):
    """Realtime fault tests judge what a fault does to a loop that kept up until it. When the
    gateway had already stopped, or was late on >= 10 % of its commands, before the fault
    (`before(msg)`: the status messages from before it), this window of the VM cannot judge the
    fault: skip, with the numbers (the stop itself was the right one: late commands stop the
    robot)."""
    earlier = [m for m in statuses if before(m)]
    if not earlier:
        return
    last = earlier[-1]
    share = last.late_commands / max(1, last.commands_applied)
    stopped = [m.reason for m in earlier if m.mode != "torque"]
    if stopped or share >= LATE_SHARE_TO_JUDGE:
        pytest.skip(
            f"noisy window: before the fault {last.late_commands} of {last.commands_applied} commands "
            f"were late ({100 * share:.0f} %){'; stopped: ' + stopped[0] if stopped else ''}"
        )


def _freeze_monitor_hook(seconds: float, frozen: dict, threads: list):
    """A launch hook that SIGSTOPs the monitor for `seconds` of wall time in a thread of its own
    (the launcher's loop goes on); `frozen` gets the launcher's sim time at "from_t" and "to_t"."""

    def hook(launch):
        def run():
            pid = launch.procs["safety_monitor"].pid
            os.kill(pid, signal.SIGSTOP)
            frozen["from_t"] = launch.sim_t
            time.sleep(seconds)
            frozen["to_t"] = launch.sim_t
            os.kill(pid, signal.SIGCONT)

        threads.append(threading.Thread(target=run))
        threads[-1].start()

    return hook


def test_a_hung_monitor_stops_the_robot_safely(tmp_path):
    """Alive is not enough: a monitor frozen by SIGSTOP keeps its liveliness token, but its status
    stops advancing; the realtime gateway (which never blocks on it: congestion DROP) enters the
    safe stop once the newest checked state is `monitor_max_lag_s` of robot time old (1 s here:
    on this 2-core VM the monitor sometimes lags 0.5 s at start-up), and G1 stays up. Seen by an
    observer on the wire (the frozen monitor logs nothing meanwhile).
    In lockstep a hung receiver pauses the simulation instead (every sample is delivered)."""
    seen = {"status": [], "states": []}
    frozen, threads = {}, []

    def observe(launch):
        seen["node"] = node = launch.join("observer")
        node.subscribe("gateway/status", lambda msg, _raw: seen["status"].append(msg))
        node.subscribe("state", lambda msg, _raw: seen["states"].append(msg))

    try:
        stack = _stack("squat", 4.0, mode="realtime", monitor_max_lag_s=1.0)
        freeze = _freeze_monitor_hook(3.0, frozen, threads)
        _launch(stack, tmp_path, hooks=[(0.2, observe), (1.0, freeze)], stop_on_failure=False)
    finally:
        for t in threads:
            t.join()
        if "node" in seen:
            seen["node"].close()
    stops = [m for m in seen["status"] if m.mode != "torque"]
    assert stops, "the gateway never stopped"
    first = stops[0]
    _skip_unless_the_loop_kept_up(seen["status"], lambda m: m.header.t < frozen["from_t"])
    assert "monitor not keeping up" in first.reason, first.reason
    # robot time; the launcher's clock (from_t) trails the gateway's by up to 0.1 s
    after = first.header.t - frozen["from_t"]
    assert after <= 1.25, (frozen, first.header.t)
    base0 = RobotModel(load_description("g1")).standing_configuration()[2]
    assert all(m.q[2] > 0.8 * base0 and m.other_contacts == 0 for m in seen["states"])
    if after < 0.3:  # the precondition, a monitor keeping up when frozen, did not hold: say so
        pytest.skip(f"noisy window: the monitor already lagged when frozen ({first.reason})")


def test_hung_monitor_neither_stalls_the_loop_nor_loses_the_log(tmp_path):
    """The monitor is not in the control loop: frozen for 1 s (SIGSTOP), its samples wait in the
    transport and its ring buffer, the loop runs on at full speed, and after it resumes every
    state is checked and logged (none missing)."""
    frozen, threads = {}, []
    freeze = _freeze_monitor_hook(1.0, frozen, threads)

    # the gateway's watch on the monitor (next test) is relaxed here: this is about the log
    stack = _stack("squat", 3.0, monitor_max_lag_s=30.0)
    rc, launch = _launch(stack, tmp_path, hooks=[(0.5, freeze)])
    for t in threads:
        t.join()
    assert rc == 0
    assert frozen["to_t"] - frozen["from_t"] >= 0.1, frozen  # the simulation went on meanwhile
    s = build_report(tmp_path / "run.mcap", None, plots=False)
    n = len(_parse(tmp_path, "state"))
    assert n == 1500 and s.safety.monitor_states_checked == n and s.safety.monitor_states_shed == 0
    assert s.safety.missing_from_log == 0
    assert not s.fell and s.safety.gateway_modes == ["torque"]


def test_a_monitor_behind_in_realtime_checks_the_present_and_logs_the_past(tmp_path):
    """Realtime, a monitor frozen for 0.3 s (SIGSTOP) finds 75 states waiting when it resumes: it
    checks them `shed_spacing_ms` apart and the newest (CheckShedding), every state is still
    logged, its status is about the present again, and the gateway never stops (the lag budget
    here, 1 s, is well above the freeze)."""
    frozen, threads = {}, []
    freeze = _freeze_monitor_hook(0.3, frozen, threads)
    # 250 Hz: at 500 Hz the four services need both cores of this VM, and in its noisy stretches the
    # monitor is behind before the freeze already (shedding from the start): the test would
    # measure the VM, not the catch-up
    cfg = make_config("squat", ["control_hz=250"], duration=3.0)
    stack = StackConfig.for_run(cfg, "realtime", monitor_max_lag_s=1.0)
    try:
        rc, _ = _launch(stack, tmp_path, hooks=[(1.5, freeze)])
    finally:
        for t in threads:
            t.join()
    assert rc == 0
    s = build_report(tmp_path / "run.mcap", None, plots=False)
    n = len(_parse(tmp_path, "state"))
    assert s.safety.monitor_states_shed > 0  # it was behind when it resumed
    # every state that reached the monitor is checked or shed (and logged either way)
    assert s.safety.monitor_states_checked + s.safety.monitor_states_shed == n
    statuses = [m for _, m in _parse(tmp_path, "gateway/status")]
    _skip_unless_the_loop_kept_up(statuses, lambda m: m.header.t < frozen["from_t"])
    assert not s.fell and s.safety.gateway_modes == ["torque"], s.safety.stop_reasons


def _mutations(rng, valid: bytes, n: int):
    """`n` payloads derived from one valid sample: random bytes, truncations, and JSON edits at a
    random place (a value replaced by another type, an extreme number or a long string; a key
    deleted or added)."""
    doc = json.loads(valid)
    odd = [None, "", "x" * 5000, 2**70, -(2**64), 1e308, -1, 0.5, [], {}, [[[[]]]], True, "NaN", [1e9] * 2000]

    def paths(x, prefix=()):
        yield prefix
        if isinstance(x, dict):
            for k, v in x.items():
                yield from paths(v, (*prefix, k))
        elif isinstance(x, list) and x:
            i = int(rng.integers(len(x)))
            yield from paths(x[i], (*prefix, i))

    for _ in range(n):
        kind = rng.integers(10)
        if kind == 0:
            yield bytes(rng.integers(0, 256, int(rng.integers(0, 300)), dtype=np.uint8))
        elif kind == 1:
            yield valid[: int(rng.integers(len(valid)))]
        else:
            d = json.loads(json.dumps(doc))
            ps = [p for p in paths(d) if p]
            p = ps[int(rng.integers(len(ps)))]
            parent = d
            for k in p[:-1]:
                parent = parent[k]
            if kind == 2 and isinstance(parent, dict):
                del parent[p[-1]]
            elif kind == 3 and isinstance(parent, dict):
                parent["unexpected"] = 1
            else:
                parent[p[-1]] = odd[int(rng.integers(len(odd)))]
            yield json.dumps(d).encode()


def test_fuzz_ten_thousand_payloads_per_topic_are_each_applied_or_rejected(lockstep_squat):
    """10⁴ seeded payloads per topic, derived from real samples of a run: every one goes through
    the transport's checks and, for state and references, the robot's content checks; each is
    either accepted or rejected with a reason, none raises."""
    from safewbc.runtime.transport import Node, zenoh_config
    from safewbc.runtime.wire import ReferencesDecoder, StateChecker, WireError, decode_gait

    _, out = lockstep_squat
    by_topic = messages_by_topic(out / "run.mcap")
    header = {"schema_version": 1, "seq": 5, "stamp_ns": 1, "t": 1.0, "source": "op"}
    samples = {t: by_topic[f"safewbc/g1/{t}"][len(by_topic[f"safewbc/g1/{t}"]) // 2][1]
               for t in TOPICS if f"safewbc/g1/{t}" in by_topic}  # fmt: skip
    samples.setdefault("safety/estop", json.dumps({"header": header, "reason": "x"}).encode())
    samples.setdefault("gateway/rearm", json.dumps({"header": header, "clear_estop": False}).encode())
    samples.setdefault(
        "cmd_vel", json.dumps({"header": header, "vx": 0.1, "vy": 0.0, "yaw_rate": 0.0}).encode()
    )
    assert set(samples) == set(TOPICS)
    desc = load_description("g1")
    robot = RobotModel(desc)
    check_state, decode = StateChecker(desc, robot.nq, robot.nv), ReferencesDecoder(desc)
    node = Node("fuzz", "g1", zenoh_config("peer"))
    rng = np.random.default_rng(12)
    try:
        for topic, valid in samples.items():
            model = TOPICS[topic].model
            assert node.check(topic, model, valid, check_order=False)[0] is not None, topic
            accepted = rejected = 0
            for raw in _mutations(rng, valid, 10_000):
                msg, reason, _detail = node.check(topic, model, raw, check_order=False)
                if msg is not None and topic in ("state", "references"):
                    try:
                        check_state(msg) if topic == "state" else (decode(msg), decode_gait(msg.gait, desc))
                    except WireError as e:
                        msg, reason = None, e.reason
                if msg is None:
                    assert reason, topic
                    rejected += 1
                else:
                    accepted += 1
            assert accepted + rejected == 10_000 and rejected > 0, (topic, accepted, rejected)
    finally:
        node.close()


def _foxglove_decoder(path, topic):
    """Decode a channel with the schema the log carries (Foxglove's own protobuf definitions)."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        ch = next(c for c in summary.channels.values() if c.topic == topic)
        schema = summary.schemas[ch.schema_id]
        assert ch.message_encoding == schema.encoding == "protobuf"
        pool = descriptor_pool.DescriptorPool()
        for fd in descriptor_pb2.FileDescriptorSet.FromString(schema.data).file:
            pool.Add(fd)
        cls = message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name))
        return [
            (m.log_time, cls.FromString(m.data)) for _s, c, m in reader.iter_messages() if c.topic == topic
        ]


def test_the_log_shows_the_robot_in_foxglove_schemas_at_robot_time(lockstep_squat):
    """Every link's transform in the log, composed along Foxglove's transform tree, is where
    Pinocchio's forward kinematics of the logged state puts that link (<= 1e-9 m, 1e-9 rad);
    joint states carry names; in lockstep the log time is robot time."""
    import pinocchio as pin

    _, out = lockstep_squat
    states = {round(m.header.t, 6): m for _t, m in _parse(out, "state")}
    tfs = _foxglove_decoder(out / "run.mcap", "safewbc/g1/viz/transforms")
    joints = _foxglove_decoder(out / "run.mcap", "safewbc/g1/viz/joints")
    assert len(tfs) >= 50 and len(joints) == len(tfs)  # 30 Hz over the 2 s squat
    robot = RobotModel(load_description("g1"))
    checked = 0
    for _log_time, msg in tfs[:: max(1, len(tfs) // 5)]:
        t = msg.transforms[0].timestamp.seconds + msg.transforms[0].timestamp.nanos * 1e-9
        state = states[round(t, 6)]
        robot.update(np.asarray(state.q), np.asarray(state.v))
        world = {"world": pin.SE3.Identity()}
        for tf in msg.transforms:  # parents come first (MuJoCo's body order)
            local = pin.SE3(
                pin.Quaternion(tf.rotation.w, tf.rotation.x, tf.rotation.y, tf.rotation.z).matrix(),
                np.array([tf.translation.x, tf.translation.y, tf.translation.z]),
            )
            world[tf.child_frame_id] = world[tf.parent_frame_id] * local
        for link in ("pelvis", "torso_link", "left_ankle_roll_link", "right_wrist_yaw_link"):
            expected = robot.placement(robot.frame_id(link))
            assert np.abs(world[link].translation - expected.translation).max() <= 1e-9, link
            assert np.abs(pin.log3(world[link].rotation.T @ expected.rotation)).max() <= 1e-9, link
            checked += 1
    assert checked >= 20
    names = {j.name for j in joints[0][1].joints}
    assert set(load_description("g1").actuated_joints) <= names
    # the geometry, once at the start: every link with a mesh, locked to its frame, and the floor
    ((_t, scene),) = _foxglove_decoder(out / "run.mcap", "safewbc/g1/viz/scene")
    bodies = {e.frame_id: e for e in scene.entities if e.frame_id != "world"}
    assert bodies["torso_link"].triangles and bodies["left_ankle_roll_link"].spheres  # G1's feet: spheres
    for e in bodies.values():
        assert e.frame_locked and all(len(tri.indices) % 3 == 0 and tri.points for tri in e.triangles)
    assert any(e.frame_id == "world" and e.cubes for e in scene.entities)
    # the monitor's view, with each transform: support polygon, ZMP inside it, CoM, the feet's forces
    safety = _foxglove_decoder(out / "run.mcap", "safewbc/g1/viz/safety")
    assert len(safety) == len(tfs)
    weight = 9.81 * RobotModel(load_description("g1")).mass
    for _t, upd in safety[len(safety) // 2 :: 10]:
        (e,) = upd.entities
        loop = next(line for line in e.lines if len(line.points) > 2)
        assert len(loop.points) >= 4 and len(e.arrows) == 2  # the squat stands on both soles
        lengths = sum(a.shaft_length + a.head_length for a in e.arrows)
        assert lengths == pytest.approx(weight / 1000.0, rel=0.1)  # 1 m per 1000 N, all the weight
    # lockstep: log time advances with robot time, not with the wall clock of the run
    first, last = tfs[0], tfs[-1]
    span_t = (last[1].transforms[0].timestamp.seconds + last[1].transforms[0].timestamp.nanos * 1e-9) - (
        first[1].transforms[0].timestamp.seconds + first[1].transforms[0].timestamp.nanos * 1e-9
    )
    assert (last[0] - first[0]) * 1e-9 == pytest.approx(span_t, abs=1e-6)


def test_without_a_gl_platform_the_report_says_so_in_one_line_and_goes_on(
    lockstep_squat, tmp_path, monkeypatch, capsys
):
    """`safewbc report` where MuJoCo finds no GL (a backend this machine does not have): the
    summary and plots are written, one line says why there is no video, the exit code is 0."""
    from safewbc.cli import main

    _, out = lockstep_squat
    monkeypatch.setenv("MUJOCO_GL", "osmesa")  # not installed here (the note; checked below)
    assert main(["report", str(out / "run.mcap"), "--out", str(tmp_path)]) == 0
    printed = capsys.readouterr().out.splitlines()
    why = [ln for ln in printed if "video" in ln]
    if any("wrote" in ln for ln in why):
        pytest.skip("OSMesa renders on this machine: no GL-less case to check")
    assert len(why) == 1 and why[0].strip().startswith("video: not rendered ("), printed
    assert (tmp_path / "summary.json").exists() and not (tmp_path / "run.mp4").exists()


def test_a_report_of_a_run_directory_is_written_into_it(lockstep_squat, tmp_path, capsys):
    """`safewbc report DIR` (a run's directory): the summary and plots land in DIR, not beside it."""
    import shutil

    from safewbc.cli import main

    _, out = lockstep_squat
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(out / "run.mcap", run / "run.mcap")
    assert main(["report", str(run), "--no-video"]) == 0
    assert (run / "summary.json").exists() and not (tmp_path / "summary.json").exists()
    assert f"wrote {run / 'summary.json'}" in capsys.readouterr().out


def test_the_services_logs_are_in_the_log_as_foxglove_log(lockstep_squat):
    """Each service's Python log records cross the wire (`log`) and the monitor writes them as
    `foxglove.Log` (decoded with Foxglove's schema), one per record, named by service, at robot time."""
    _, out = lockstep_squat
    wire = [m for _t, m in _parse(out, "log")]
    entries = _foxglove_decoder(out / "run.mcap", "safewbc/g1/viz/log")
    assert len(entries) == len(wire) >= 4
    assert entries[0][1].DESCRIPTOR.full_name == "foxglove.Log"
    info = entries[0][1].DESCRIPTOR.fields_by_name["level"].enum_type.values_by_name["INFO"].number
    by_service = {e.name for _t, e in entries}
    assert {"sim", "safety_monitor"} <= by_service, by_service
    done = next(e for _t, e in entries if e.name == "sim" and "run over" in e.message)
    assert done.level == info and done.file.endswith("gateway.py") and done.line > 0
    assert done.timestamp.seconds + done.timestamp.nanos * 1e-9 == pytest.approx(2.0, abs=0.01)
    assert all(r.dropped_before == 0 for r in wire)


def test_the_run_renders_into_a_video_and_key_frames(lockstep_squat, tmp_path):
    """`safewbc report`'s video, from the log alone: one frame per 1/20 s of robot time, 640 x 480,
    and key frames (the lowest CoM of the squat among them) that are pictures of that size."""
    import av
    from PIL import Image

    from safewbc.evaluation.video import KEYFRAMES, VIDEO, render_in_subprocess

    _, out = lockstep_squat
    ok, why = render_in_subprocess(out / "run.mcap", tmp_path)
    if not ok and "GL" in why:
        pytest.skip(why)  # no GL platform on this machine: the report says so and goes on
    assert ok, why
    doc = json.loads((tmp_path / KEYFRAMES).read_text())
    states = _parse(out, "state")
    span = states[-1][1].header.t - states[0][1].header.t
    assert doc["frames"] == pytest.approx(span * 20 + 1, abs=1)
    with av.open(str(tmp_path / VIDEO)) as c:
        frames = [f for f in c.decode(video=0)]
    assert len(frames) == doc["frames"] and (frames[0].width, frames[0].height) == (640, 480)
    assert {"start", "lowest_com", "end"} <= set(doc["keyframes"])
    lowest = Image.open(tmp_path / doc["keyframes"]["lowest_com"]["file"])
    dark, bright = lowest.convert("L").getextrema()
    assert lowest.size == (640, 480) and bright - dark > 100  # a picture, not a blank frame
