"""The push-recovery envelope's bookkeeping (the runs themselves are the main job's): which
magnitude is recovered everywhere, which cells the barrier makes worse, the checks."""

import pytest

from safewbc.evaluation.suite import Suite
from safewbc.experiments import ConfigError
from safewbc.experiments import push_envelope as env


def _runs(outcomes: dict) -> list[dict]:
    """Every cell of a 3-magnitude grid recovered, except `outcomes[(f, t, d, barrier)]`."""
    runs = []
    for f, t, d, b in env.jobs([10.0, 20.0, 30.0]):
        o = outcomes.get((f, t, d, b), "recovered")
        runs.append(
            {"force_n": f, "push_time_s": t, "direction": d, "barrier": b, "outcome": o,
             "leg_collisions": 3 if o == "leg collision" else 0}
        )  # fmt: skip
    return runs


def test_largest_recovered_everywhere_stops_at_the_first_bad_cell():
    runs = _runs({(20.0, 4.2, "away", False): "fall", (30.0, 4.0, "toward", True): "leg collision"})
    s = env.summarize(runs)
    assert s["largest_recovered_everywhere_n"] == {"barrier_off": 10.0, "barrier_on": 20.0}
    assert s["leg_collisions_with_barrier"] == [[30.0, 4.0, "toward"]]
    assert s["recovered_off_becomes_collision_on"] == [[30.0, 4.0, "toward"]]
    assert s["outcomes"]["barrier_off"] == {"recovered": len(runs) // 2 - 1, "leg collision": 0, "fall": 1}


def test_a_cell_the_barrier_turns_into_a_fall_fails_the_checks():
    clean = env.checks(env.summarize(_runs({})))
    assert [c.passed for c in clean] == [False, True, True]  # 30 N < REQUIRED_N: not enough range
    runs = _runs({(20.0, 4.42, "toward", True): "fall", (30.0, 4.62, "away", False): "fall"})
    s = env.summarize(runs)
    assert s["recovered_off_becomes_fall_on"] == [[20.0, 4.42, "toward"]]  # not 30 N: off fell there
    assert [c.passed for c in env.checks(s)] == [False, False, True]
    rows = env.table(runs)
    assert any(r.startswith("  barrier on  toward 4.42 s:") and r.split(":")[1].split() == [".", "F", "."]
               for r in rows), rows  # fmt: skip


def test_the_suite_refuses_unknown_parts(tmp_path):
    with pytest.raises(ConfigError, match="push_envelope"):
        Suite(tmp_path, only=["push_envelop"])
    assert Suite(tmp_path, only=["push_envelope"]).selected("push_envelope")
