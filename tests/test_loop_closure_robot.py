"""Closed chains in the description-driven controller: G1 with a loop closure (left hand held at a
point of the torso) described in YAML; the QP keeps the loop closed in MuJoCo and its loop force
matches MuJoCo's constraint force."""

import json

import mujoco
import numpy as np
import pinocchio as pin
import yaml

from safewbc.control.controller import WholeBodyController
from safewbc.experiments import make_config
from safewbc.experiments.squat import SquatPlanner
from safewbc.robot.description import load_description
from safewbc.robot.model import RobotModel
from safewbc.sim.mujoco_sim import MujocoSimulator


def _g1_with_loop(tmp_path):
    base = load_description("g1")
    robot = RobotModel(base)
    q = robot.standing_configuration()
    pin.framesForwardKinematics(robot.model, robot.data, q)
    hand = robot.data.oMf[robot.frame_id("left_rubber_hand")].translation
    anchor_in_torso = robot.data.oMf[robot.frame_id("torso_link")].actInv(hand)
    d = json.loads(base.model_dump_json())
    d["name"] = "g1_hand_loop"
    d["loop_closures"] = [
        {
            "name": "hand_on_torso",
            "body_a": "left_rubber_hand",
            "anchor_a": [0.0, 0.0, 0.0],
            "body_b": "torso_link",
            "anchor_b": [float(x) for x in anchor_in_torso],
        }
    ]
    path = tmp_path / "g1_hand_loop.yaml"
    path.write_text(yaml.safe_dump(d))
    return load_description(path)


def test_loop_closure_from_the_description_holds_in_mujoco(tmp_path):
    desc = _g1_with_loop(tmp_path)
    ctrl = WholeBodyController(desc)
    r = ctrl.robot
    assert len(r.loops) == 1
    planner = SquatPlanner(make_config("squat", duration=2.0), r)
    sim = MujocoSimulator(desc, r.model)
    sim.reset(planner.q0)
    m, d = sim.model, sim.data
    assert m.neq == 1
    hand = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "left_rubber_hand")
    torso = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "torso_link")
    anchor_b = np.array(desc.loop_closures[0].anchor_b)
    gaps, force_err = [], []
    for k in range(1000):  # 2 s at 500 Hz
        q, v = sim.state()
        out = ctrl.compute(q, v, planner.references(sim.time))
        assert out.ok, out.status
        sim.set_torque(out.torque)
        if k > 250 and k % 50 == 0:
            # MuJoCo's constraint force on the connect rows at this state and torque vs the QP's λ_loop
            mujoco.mj_forward(m, d)
            rows = [i for i in range(d.nefc) if d.efc_type[i] == mujoco.mjtConstraint.mjCNSTR_EQUALITY]
            f_mj = d.efc_force[rows]
            lam = out.wrenches[-3:]
            force_err.append(np.linalg.norm(f_mj - lam) / max(1.0, np.linalg.norm(lam)))
        sim.step(2)
        p_hand = d.xpos[hand]
        p_anchor = d.xpos[torso] + d.xmat[torso].reshape(3, 3) @ anchor_b
        gaps.append(float(np.linalg.norm(p_hand - p_anchor)))
    assert max(gaps) < 2e-3, max(gaps)  # the loop stays closed (MuJoCo's connect is soft)
    assert np.median(force_err) < 0.2, force_err  # the QP's loop force is the force MuJoCo needs
    assert sim.com()[2] > 0.5  # still standing after the squat start
