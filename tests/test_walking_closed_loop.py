"""ALIP walking and the push experiment (paper IV-C, IV-D), judged in MuJoCo — shorter runs than
the README's suite (which walks 20 s and runs the push search), same checks.
"""

import time

import numpy as np
import pytest
import zenoh

from safewbc.evaluation.report import build_report
from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import acceptance, make_config
from safewbc.experiments.push import PUSH_SEARCH_N, pair_checks
from safewbc.experiments.push_envelope import DIRECTIONS, PHASES_S, run_grid
from safewbc.runtime.launch import Launch
from safewbc.runtime.stack import StackConfig


def _failed(summary):
    return [(name, measured) for name, ok, measured in acceptance(summary) if ok is False]


@pytest.fixture(scope="module")
def walk_6s(tmp_path_factory):
    return run_scenario(make_config("walk", duration=6.0), tmp_path_factory.mktemp("walk"), plots=False)


def test_walks_at_the_commanded_speed_without_falling_or_touching_legs(walk_6s):
    s = walk_6s.summary
    assert _failed(s) == []  # includes speed within 0.03 m/s, drift <= 0.15 m
    assert s.steps >= 10 and s.touchdowns_by_contact == s.steps
    assert s.leg_collisions == 0 and s.qp_failures == 0
    assert abs(s.speed_mean_mps - 0.2) <= 0.03
    assert s.barriers["swing_clearance"].h_min >= -0.001


def test_swing_foot_tracks_its_reference_in_mujoco(walk_6s):
    """Fig. 11: measured swing-foot position against the planner's reference, single support."""
    swing = [s.swing for s in walk_6s.recorder.samples if s.swing is not None and s.t > 2.0]
    assert len(swing) > 1000
    err = np.array([sw["pos"] - sw["ref"] for sw in swing])
    rmse = np.sqrt(np.mean(err**2, axis=0))
    assert np.all(rmse < 0.02), rmse


def test_walking_in_place_and_a_velocity_change_are_followed(tmp_path):
    s = run_scenario(
        make_config("walk", ["velocity_changes=[{t: 4.0, vx: 0.0}]"], duration=8.0), tmp_path, plots=False
    ).summary
    assert not s.fell and s.qp_failures == 0
    assert abs(s.speed_after_last_change_mps) <= 0.03  # measured from 2 s after the command to the end
    assert _failed(s) == []


def test_push_barrier_prevents_the_collision_and_the_robot_recovers(tmp_path):
    """IV-D, Fig. 12, as the suite's push search finds it: at the smallest magnitude of the search,
    some phase and direction of the envelope makes the legs collide (MuJoCo contacts) without the
    barrier; with it at the same push h stays >= -1 mm, no leg contact, no fall — the planner
    keeps its steps inside the safe set."""
    force = PUSH_SEARCH_N[0]
    free = run_grid([(force, t, d, False) for d in DIRECTIONS for t in PHASES_S])
    hits = [r for r in free if r["leg_collisions"]]
    assert hits, [(r["direction"], r["push_time_s"], r["outcome"], r["h_min_m"]) for r in free]
    hit = hits[0]
    assert hit["h_min_m"] < -0.01
    cell = [
        f"push_force={force}",
        f"push_time={hit['push_time_s']}",
        f"push_away={DIRECTIONS[hit['direction']]}",
    ]
    safe = run_scenario(make_config("push", cell), tmp_path / "safe", plots=False).summary
    assert safe.pushes and safe.pushes[0]["force"] == hit["pushes"][0]["force"]
    assert safe.barriers["swing_clearance"].enforced
    assert safe.barriers["swing_clearance"].h_min >= -0.001
    assert safe.swing_reference_clearance_min_m >= 0  # never asked for a forbidden step
    assert safe.leg_collisions == 0 and not safe.fell and safe.qp_failures == 0
    assert all(c.passed for c in pair_checks(safe))


def test_walking_through_the_stack_reproduces_the_single_process_run(tmp_path):
    """Passive ankles, force blending, touchdowns: all of it crosses the wire unchanged."""
    cfg = make_config("walk", duration=2.5)
    launch = Launch(
        StackConfig.for_run(cfg, "lockstep"), tmp_path / "stack", progress=False, wall_timeout_s=120.0
    )
    assert launch.run() == 0
    assert all(p.poll() is not None for p in launch.procs.values())
    dist, rec = build_report(
        tmp_path / "stack" / "run.mcap", tmp_path / "stack", plots=False, with_recorder=True
    )
    local = run_scenario(cfg, tmp_path / "local", plots=False)
    assert len(rec.samples) == len(local.recorder.samples)
    for a, b in zip(local.recorder.samples, rec.samples):
        assert np.array_equal(a.com, b.com)
    assert dist.steps == local.summary.steps >= 3
    assert dist.leg_collisions == local.summary.leg_collisions == 0


def test_velocity_commands_over_zenoh_are_validated_and_the_last_valid_one_kept(tmp_path):
    """A joystick on `cmd_vel`: a valid command is applied; NaN, out-of-range and wrong-schema
    commands are dropped with a reason, and the valid command stays in force."""

    def joystick(launch):
        node = launch.join("joystick", identity="operator")
        try:
            pub = node.publisher("cmd_vel")
            assert pub.wait_matched(10.0), "the planner's cmd_vel subscription never matched"
            pub.put(0.0, vx=0.1, vy=0.0, yaw_rate=0.1)  # valid
            pub.put(0.0, vx=0.9, vy=0.0, yaw_rate=0.0)  # beyond max_vx = 0.5
            head = '{"header": {"schema_version": 1, "seq": 99, "stamp_ns": 0, "t": 0, "source": "joystick"}'
            # raw puts block like the service's publishers in lockstep (Zenoh's default for a put
            # drops it when the session's queue is congested: one went missing in CI)
            block = zenoh.CongestionControl.BLOCK
            nan = head + ', "vx": NaN, "vy": 0, "yaw_rate": 0}'
            node.session.put("safewbc/g1/cmd_vel", nan, congestion_control=block)
            wrong_schema = head.replace("99", "100") + ', "speed": 1}'
            node.session.put("safewbc/g1/cmd_vel", wrong_schema, congestion_control=block)
            time.sleep(0.3)  # closing right after a put could drop it in transit (seen once in CI)
        finally:
            node.close()

    cfg = make_config("walk", duration=2.5)
    launch = Launch(
        StackConfig.for_run(cfg, "lockstep"),
        tmp_path,
        progress=False,
        wall_timeout_s=120.0,
        hooks=[(0.5, joystick)],
    )
    assert launch.run() == 0
    from safewbc.runtime.mcap_log import messages_by_topic
    from schemas import ServiceEvent

    events = [
        ServiceEvent.model_validate_json(raw)
        for _, raw in messages_by_topic(tmp_path / "run.mcap")["safewbc/g1/events"]
    ]
    # the planner's own stop report (the monitor also logs a "planner stop" when its liveliness
    # token goes, with no data, sometimes first on a slow machine)
    stop = next(e.data for e in events if e.header.source == "planner" and e.event == "stop")
    assert stop.stats["cmd_vel_accepted"] == 1
    assert stop.stats["cmd_vel_in_force"] == pytest.approx([0.1, 0.0, 0.1])
    assert stop.rejected.get("out_of_range", 0) == 1
    assert sum(n for reason, n in stop.rejected.items() if reason != "out_of_range") >= 2  # NaN, schema


def test_active_ankle_mode_walks_with_the_zmp_inside_the_stance_sole(tmp_path):
    """passive_ankle=false: the stance ankle keeps a bounded torque and the CoP rows of the stance
    sole; the ZMP check is then enforced and must hold (measured in MuJoCo)."""
    s = run_scenario(
        make_config("walk", ["passive_ankle=false"], duration=6.0), tmp_path, plots=False
    ).summary
    assert _failed(s) == []
    names = [name for name, ok, _ in acceptance(s) if ok is True]
    assert "ZMP inside support polygon" in names and s.zmp_margin_min_m > 0
    assert not s.fell and s.qp_failures == 0 and abs(s.speed_mean_mps - 0.2) <= 0.03


def test_turning_follows_the_yaw_rate_and_the_speed_along_the_heading(tmp_path):
    s = run_scenario(make_config("walk", ["yaw_rate=0.2"], duration=6.0), tmp_path, plots=False).summary
    assert not s.fell and s.qp_failures == 0
    assert abs(s.yaw_rate_mean_rps - 0.2) <= 0.05 and abs(s.speed_mean_mps - 0.2) <= 0.03
    assert s.lateral_drift_m is None  # not defined for a turning walk
    assert _failed(s) == []
