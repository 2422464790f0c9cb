"""Bad input gives a clear error that names the field."""

import pytest

from safewbc.cli import main
from safewbc.experiments import ConfigError, make_config
from safewbc.robot.description import DescriptionError, load_description


def test_unknown_scenario():
    with pytest.raises(ConfigError, match="unknown scenario 'dance'"):
        make_config("dance")


def test_unknown_key_and_out_of_range_value():
    with pytest.raises(ConfigError, match="unknown key 'depht'"):
        make_config("squat", ["depht=0.1"])
    with pytest.raises(ConfigError, match="depth"):
        make_config("squat", ["depth=2"])
    with pytest.raises(ConfigError, match="duration"):
        make_config("bow", ["duration=-1"])
    with pytest.raises(ConfigError, match="key=value"):
        make_config("bow", ["duration"])
    with pytest.raises(ConfigError, match="control_hz"):
        make_config("bow", ["control_hz=300"])  # does not divide 1 kHz


def test_unknown_robot():
    with pytest.raises(DescriptionError, match="unknown robot 'atlas'"):
        load_description("atlas")


def test_malformed_yaml(tmp_path):
    p = tmp_path / "bad.yaml"
    p.write_text("name: [unclosed\n")
    with pytest.raises(DescriptionError, match="malformed YAML"):
        load_description(p)


def test_invalid_description_names_the_field(tmp_path):
    good = load_description("g1").model_dump_json()
    import json

    import yaml

    d = json.loads(good)
    d["friction"]["mu"] = -1
    d["contacts"][0]["sole"]["x_min"] = 0.2
    p = tmp_path / "robot.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(DescriptionError) as e:
        load_description(p)
    assert "friction.mu" in str(e.value) and "contacts.0.sole" in str(e.value)


def test_description_rejects_unknown_frame(tmp_path):
    import json

    import yaml

    from safewbc.robot.model import RobotModel

    d = json.loads(load_description("g1").model_dump_json())
    d["torso_frame"] = "no_such_link"
    p = tmp_path / "robot.yaml"
    p.write_text(yaml.safe_dump(d))
    with pytest.raises(DescriptionError, match="no_such_link"):
        RobotModel(load_description(p))


def test_cli_reports_errors_with_exit_code_2(capsys):
    assert main(["run", "squat", "--set", "amplitude=9"]) == 2
    assert "amplitude" in capsys.readouterr().err
    assert main(["run", "nope"]) == 2


def test_stack_overrides_set_watchdog_priorities_and_monitor():
    from safewbc.runtime.stack import StackConfig, apply_overrides

    stack = StackConfig.for_run(make_config("squat"), "realtime")
    out = apply_overrides(
        stack,
        ["stale_command_periods=5", "monitor.drain_hz=100", "realtime_priority={}", "damping_ramp_s=0.05"],
    )
    assert out.stale_command_periods == 5 and out.monitor.drain_hz == 100 and out.realtime_priority == {}
    assert out.damping_ramp_s == 0.05 and out.mode == "realtime"
    assert stack.stale_command_periods == 10  # the original is left as it was


@pytest.mark.parametrize(
    "item, words",
    [
        ("stale_command_period=5", ["unknown stack key", "stale_command_periods", "monitor.drain_hz"]),
        ("mode=lockstep", ["unknown stack key"]),  # set by the launcher, not here
        ("stale_command_periods=-1", ["stale_command_periods", "greater than 0"]),
        ("realtime_priority={gpu: 10}", ["unknown service 'gpu'"]),
        ("realtime_priority={sim: 120}", ["outside 1-99"]),
        ("monitor.drain_hz=fast", ["monitor.drain_hz"]),
        ("no_equals_sign", ["expects key=value"]),
    ],
)
def test_bad_stack_overrides_are_named(item, words):
    from safewbc.runtime.stack import StackConfig, apply_overrides

    with pytest.raises(ConfigError) as e:
        apply_overrides(StackConfig.for_run(make_config("squat")), [item])
    for w in words:
        assert w in str(e.value), (w, str(e.value))


def test_cli_stack_set_reaches_run_json(tmp_path, capsys):
    import json

    out = tmp_path / "run.json"
    assert main(["stack", "squat", "--stack-set", "stale_command_periods=4", "--out", str(out)]) == 0
    assert json.loads(out.read_text())["stale_command_periods"] == 4
    assert main(["stack", "squat", "--stack-set", "watchdog=4", "--out", str(out)]) == 2
    assert "unknown stack key 'watchdog'" in capsys.readouterr().err
