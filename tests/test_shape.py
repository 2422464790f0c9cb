"""The shape a user and a maintainer rely on: one registry of experiments, references without the
solver, one wire codec, the public API of the README, and a command line without tracebacks."""

import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from safewbc.cli import main
from safewbc.control.references import GaitState, References, TaskReference
from safewbc.evaluation.summary import Summary
from safewbc.experiments import EXPERIMENTS, make_config
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.runtime.wire import ReferencesDecoder, StateChecker, WireError, decode_gait, references_fields
from schemas import Header, RobotState, TaskReferences

ROOT = Path(__file__).resolve().parents[1]


def _walking_refs(desc) -> References:
    left, right = desc.contacts[0].name, desc.contacts[1].name
    r = TaskReference(np.array([0.1, -0.2, 0.05]), np.array([0.3, 0.0, -0.1]), np.array([1.0, 2.0, 3.0]))
    return References(
        contacts=(right,),
        com=TaskReference(np.array([0.0, 0.0, 0.64]), np.zeros(3), np.array([0.0, 0.0, 0.1])),
        torso=TaskReference(np.array([0.2, 0.0, 0.0]), np.array([0.1, 0.0, 0.0]), np.zeros(3)),
        arms=TaskReference(np.arange(len(desc.arm_joints), dtype=float)),  # vel/acc None: zeros
        swing_foot={left: (r, np.eye(3)[[1, 0, 2]])},
        com_axes=(False, False, True),
        contact_force_max={right: 300.0},
        torque_fraction={"right_ankle_pitch_joint": 0.0, "right_ankle_roll_joint": 0.0},
    )


def _message(fields: dict) -> TaskReferences:
    header = Header(seq=1, stamp_ns=1, t=0.5, source="planner")
    return TaskReferences.model_validate_json(
        TaskReferences(header=header, tick=7, **fields).model_dump_json()
    )


def test_references_survive_the_wire_round_trip(g1_desc):
    refs = _walking_refs(g1_desc)
    back = ReferencesDecoder(g1_desc)(_message(references_fields(refs, touchdown="contact")))
    assert back.contacts == refs.contacts and back.com_axes == refs.com_axes
    for name in ("com", "torso"):
        a, b = getattr(refs, name), getattr(back, name)
        for x, y in ((a.pos, b.pos), (a.vel, b.vel), (a.acc, b.acc)):
            np.testing.assert_array_equal(x, y)
    np.testing.assert_array_equal(back.arms.pos, refs.arms.pos)
    np.testing.assert_array_equal(back.arms.vel, np.zeros(len(g1_desc.arm_joints)))
    ((frame, (ref, rot)),) = back.swing_foot.items()
    np.testing.assert_array_equal(ref.acc, refs.swing_foot[frame][0].acc)
    np.testing.assert_array_equal(rot, refs.swing_foot[frame][1])
    assert back.contact_force_max == refs.contact_force_max and back.torque_fraction == refs.torque_fraction


@pytest.mark.parametrize(
    "change, reason",
    [
        (lambda f: f.update(contacts=["left_hand"]), "unknown contacts"),
        (lambda f: f["com"].update(pos=[0.0, 0.0]), "com reference must have 3"),
        (lambda f: f["arms"].update(pos=[0.0]), "arms reference must have"),
        (lambda f: f["swing_feet"][0].update(frame="pelvis"), "bad swing foot"),
        (lambda f: f.update(contact_force_max={"nowhere": 1.0}), "contact_force_max"),
        (lambda f: f.update(torque_fraction={"tail_joint": 0.5}), "not actuated"),
    ],
)
def test_the_decoder_rejects_what_does_not_fit_the_robot(g1_desc, change, reason):
    fields = references_fields(_walking_refs(g1_desc))
    change(fields)
    with pytest.raises(WireError, match=reason) as e:
        ReferencesDecoder(g1_desc)(_message(fields))
    assert e.value.reason == "wrong_schema"


def test_the_gait_survives_the_wire_and_unknown_feet_are_rejected(g1_desc):
    left, right = g1_desc.contacts[0].name, g1_desc.contacts[1].name
    gait = GaitState("ss", right, left, 2.0, 0.4, 0.36, (0.1, 2.02), [0.0, 0.1, 0.0], [0.1, 0.12, 0.0],
                     [0.0, -0.1, 0.0], 0.0, 0.05)  # fmt: skip
    msg = _message(references_fields(_walking_refs(g1_desc), gait=gait))
    assert decode_gait(msg.gait, g1_desc) == gait
    assert decode_gait(_message(references_fields(_walking_refs(g1_desc))).gait, g1_desc) is None
    fields = references_fields(_walking_refs(g1_desc), gait=gait)
    fields["gait"]["stance"] = "pelvis"
    with pytest.raises(WireError, match="unknown feet"):
        decode_gait(_message(fields).gait, g1_desc)


def _state(desc, **change):
    robot = RobotModel(desc)
    q = robot.standing_configuration()
    fields = {"tick": 3, "q": q.tolist(), "v": [0.0] * robot.nv,
              "wrenches": {c.name: [0.0] * 6 for c in desc.contacts}}  # fmt: skip
    fields.update(change)
    header = Header(seq=1, stamp_ns=1, t=0.5, source="sim")
    return RobotState(header=header, **fields), robot


@pytest.mark.parametrize(
    "change, reason",
    [
        ({"q": [0.0] * 7}, "wrong_size"),
        ({"v": [0.0] * 3}, "wrong_size"),
        ({"wrenches": {"tail": [0.0] * 6}}, "wrong_schema"),
        ({"q": [0.0, 0.0, 0.7, 0.0, 0.0, 0.0, 3.0] + [0.0] * 29}, "out_of_range"),
    ],
)
def test_a_state_that_does_not_fit_the_robot_is_refused(g1_desc, change, reason):
    good, robot = _state(g1_desc)
    check = StateChecker(g1_desc, robot.nq, robot.nv)
    check(good)  # the standing state passes
    bad, _ = _state(g1_desc, **change)
    with pytest.raises(WireError) as e:
        check(bad)
    assert e.value.reason == reason


def test_the_planner_side_loads_no_solver():
    """References, the experiments and their planners import without ProxSuite (the planner
    process never solves a QP)."""
    code = (
        "import sys; import safewbc.experiments, safewbc.runtime.wire, services.planner.service; "
        "print('proxsuite' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "False"


def test_each_experiment_is_one_registered_unit():
    for name, exp in EXPERIMENTS.items():
        cfg = make_config(name)
        assert exp.name == name == cfg.scenario
        assert exp.config is type(cfg)
    # no module outside the experiments branches on an experiment's name
    names = "|".join(EXPERIMENTS)
    pattern = re.compile(rf"""(==|!=|\bin)\s*\(?["'](?:{names})["']""")
    offenders = [
        f"{p.relative_to(ROOT)}:{i}"
        for d in ("safewbc", "services")
        for p in (ROOT / d).rglob("*.py")
        if "experiments" not in p.parts
        for i, line in enumerate(p.read_text().splitlines(), 1)
        if pattern.search(line)
    ]
    assert not offenders, offenders


def test_readme_python_example_runs():
    """The README's 'Python API' example, as written, lowers G1's CoM by 5 cm and holds it there:
    measured in MuJoCo after 1 s."""
    text = (ROOT / "README.md").read_text()
    block = text.split("## Python API", 1)[1].split("```python\n", 1)[1].split("```", 1)[0]
    assert len(block.strip().splitlines()) <= 20
    scope: dict = {}
    exec(compile(block, "README.md", "exec"), scope)
    sim, refs = scope["sim"], scope["refs"]
    assert sim.time >= 0.99 and abs(sim.com()[2] - refs.com.pos[2]) < 0.005


def test_a_fall_is_reported_in_one_line_without_placeholders(tmp_path, capsys):
    """A shove of 3 kN at 0.2 s knocks G1 over before the metrics start: the run says when and
    why it fell, and prints no made-up number for what it could not measure."""
    push = "pushes=[{t: 0.2, duration: 0.5, force: [0, 3000, 0]}]"
    rc = main(["run", "squat", "--duration", "3", "--out", str(tmp_path), "--set", push])
    out = capsys.readouterr().out
    assert rc == 1
    (line,) = [ln for ln in out.splitlines() if "FAILED:" in ln]
    why = r"(\d+ floor contact\(s\) on non-foot bodies"
    why += r"|base at 0\.\d+ m, below 0\.5 x its standing height 0\.\d+ m)"
    assert re.search(r"FAILED: fell at 0\.\d\d s: " + why + "$", line), line
    assert "CoM RMSE <= 5 mm per axis        not measured" in out
    assert "1000" not in out and "-1 " not in out
    written = Summary.read(tmp_path / "summary.json")  # what other tools read: the same verdict
    assert written.fell and written.fall.reason in line and written.tasks.com.rmse is None


def test_cli_errors_are_one_line(tmp_path, capsys):
    assert main(["recover", str(tmp_path / "missing.mcap"), str(tmp_path / "out.mcap")]) == 2
    assert main(["report", str(tmp_path)]) == 2
    junk = tmp_path / "notes.txt"
    junk.write_text("not a log\n")
    assert main(["report", str(junk)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and all(e.startswith("safewbc: error: ") for e in err), err
    assert "not an MCAP log" in err[2]


def test_version_and_scenarios_print_real_values(capsys):
    with pytest.raises(SystemExit) as e:
        main(["--version"])
    assert e.value.code == 0 and re.match(r"safewbc \d+\.\d+", capsys.readouterr().out)
    assert main(["scenarios"]) == 0
    out = capsys.readouterr().out
    assert "PydanticUndefined" not in out
    assert "  disabled_barriers = []" in out and "  velocity_changes = []" in out


def test_non_tty_progress_writes_no_redraws(tmp_path):
    """In a log file (stderr not a terminal) the progress bar stays silent: no carriage returns."""
    cmd = [sys.executable, "-m", "safewbc.cli", "run", "squat", "--duration", "1.5", "--out", str(tmp_path)]
    out = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "\r" not in out.stderr and "\r" not in out.stdout


def test_g1_description_loads():
    assert load_description("g1").name == "g1"


def test_a_closed_pipe_ends_the_listing_quietly():
    """`safewbc scenarios | head -1`: no BrokenPipeError traceback."""
    cmd = f"{sys.executable} -m safewbc.cli scenarios | head -1"
    out = subprocess.run(cmd, shell=True, capture_output=True, text=True, timeout=120, cwd=ROOT)
    assert out.stdout.startswith("squat") and "Traceback" not in out.stderr, out.stderr


def test_unwritable_output_and_unknown_barrier_frame_are_one_line_errors(tmp_path, capsys):
    blocked = tmp_path / "file"
    blocked.write_text("not a directory")
    assert main(["run", "squat", "--duration", "0.1", "--out", str(blocked / "out")]) == 2
    bad = "barriers=[{type: frame_position, name: x, frame: nope, axis: z, max: 0.1}]"
    assert main(["run", "squat", "--duration", "0.1", "--out", str(tmp_path / "o"), "--set", bad]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and all(e.startswith("safewbc: error: ") for e in err), err
    assert "unknown frame 'nope'" in err[1]
