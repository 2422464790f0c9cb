"""Short closed-loop experiments in MuJoCo (paper IV-A), judged from the simulated state."""

import json

import pytest

from safewbc.evaluation.runner import run_scenario
from safewbc.experiments import acceptance, make_config


@pytest.fixture(scope="module")
def squat(tmp_path_factory):
    out = tmp_path_factory.mktemp("squat")
    return run_scenario(make_config("squat", duration=5.0), out), out


@pytest.fixture(scope="module")
def bow(tmp_path_factory):
    out = tmp_path_factory.mktemp("bow")
    return run_scenario(make_config("bow", duration=7.5), out), out


def _assert_common(s):
    assert not s.fell
    assert s.non_foot_floor_contacts == 0
    assert s.qp_failures == 0 and s.fallback_ticks == 0
    assert s.zmp_margin_min_m > 0.0  # measured CoP strictly inside the support polygon
    assert s.friction_margin_min > 0.0  # measured forces inside the friction cone
    assert s.torque_ratio_max <= 1.0


def test_squat_tracks_com_and_torso(squat):
    res, out = squat
    s = res.summary
    _assert_common(s)
    assert max(s.tasks.com.rmse) <= 0.005
    assert max(s.tasks.torso.rmse) <= 0.02
    # the squat really moved: the reference goes down by several centimetres
    zs = [x.com_ref[2] for x in res.recorder.samples]
    assert max(zs) - min(zs) > 0.05
    assert all(ok for _, ok, _ in acceptance(s))


def test_bow_tracks_torso_pitch(bow):
    res, out = bow
    s = res.summary
    _assert_common(s)
    assert s.tasks.torso.rmse[1] <= 0.03
    assert max(s.tasks.com.rmse[:2]) <= 0.01
    peak = max(x.torso[1] for x in res.recorder.samples)  # measured in MuJoCo
    assert peak > 0.4


def test_outputs_written(squat):
    res, out = squat
    data = json.loads((out / "summary.json").read_text())
    for key in (
        "scenario",
        "robot",
        "duration_s",
        "fell",
        "tasks",
        "zmp_margin_min_m",
        "friction_margin_min",
        "qp_failures",
        "tick_us",
        "barriers",
    ):
        assert key in data
    assert set(data["tick_us"]) >= {"median", "p99"}
    for png in ("com.png", "torso.png", "arms.png", "zmp_margin.png"):
        assert (out / png).stat().st_size > 1000
