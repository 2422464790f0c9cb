"""Wire messages reject non-finite numbers and malformed shapes (a NaN is a bad message)."""

import json

import pytest
from pydantic import ValidationError

from schemas import Header, RobotState, SwingFootRef, TaskReferences, TorqueCommand, VelocityCommand

H = {"seq": 0, "stamp_ns": 0, "t": 0.0, "source": "test"}


def _state(**kw):
    d = {"header": H, "tick": 0, "q": [0.0] * 36, "v": [0.0] * 35, "wrenches": {"left_sole": [0.0] * 6}}
    d.update(kw)
    return d


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_values_are_rejected_everywhere(bad):
    with pytest.raises(ValidationError):
        RobotState.model_validate(_state(q=[0.0] * 35 + [bad]))
    with pytest.raises(ValidationError):
        RobotState.model_validate(_state(wrenches={"left_sole": [0.0] * 5 + [bad]}))
    with pytest.raises(ValidationError):
        TorqueCommand.model_validate({"header": H, "tick": 0, "torque": [bad], "ok": True, "fallback": False})
    with pytest.raises(ValidationError):
        VelocityCommand.model_validate({"header": H, "vx": bad, "vy": 0.0, "yaw_rate": 0.0})
    ref = {"pos": [0.0] * 3, "vel": [0.0] * 3, "acc": [0.0] * 3}
    with pytest.raises(ValidationError):
        SwingFootRef.model_validate({"frame": "left_sole", "ref": ref, "rotation": [1.0] * 8 + [bad]})
    with pytest.raises(ValidationError):
        TaskReferences.model_validate(
            {
                "header": H,
                "tick": 0,
                "contacts": ["left_sole"],
                "com": {**ref, "acc": [0.0, bad, 0.0]},
                "torso": ref,
            }
        )


def test_nan_literal_in_json_is_rejected_and_good_messages_round_trip():
    good = RobotState.model_validate(_state())
    raw = good.model_dump_json()
    assert RobotState.model_validate_json(raw) == good
    broken = json.loads(raw)
    text = json.dumps(broken).replace('"q": [0.0', '"q": [NaN', 1)
    with pytest.raises(ValidationError):
        RobotState.model_validate_json(text)
    with pytest.raises(ValidationError, match="6 entries"):
        RobotState.model_validate(_state(wrenches={"left_sole": [0.0] * 5}))
    with pytest.raises(ValidationError):
        Header.model_validate({**H, "seq": -1})
