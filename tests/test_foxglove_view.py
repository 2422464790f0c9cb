"""What the Foxglove overlay draws of the safe sets: each plane barrier's boundary h = 0 lies where
h says it does (measured from MuJoCo, as the monitor measures it), and its colour follows h."""

import mujoco
import numpy as np
import pytest

from safewbc.barrier_specs import ComHeightSpec, FrameDistanceSpec, FramePositionSpec, SwingClearanceSpec
from safewbc.robot.model import RobotModel
from safewbc.safety.measured_barriers import MeasuredBarriers
from safewbc.sim.mujoco_sim import MujocoSimulator
from safewbc.viz.foxglove_frames import margin_color, safety_overlay


def _decoded(message):
    """A foxglove-sdk message read back through its own protobuf schema."""
    from google.protobuf import descriptor_pb2, descriptor_pool, message_factory

    schema = type(message).get_schema()
    pool = descriptor_pool.DescriptorPool()
    for fd in descriptor_pb2.FileDescriptorSet.FromString(bytes(schema.data)).file:
        pool.Add(fd)
    return message_factory.GetMessageClass(pool.FindMessageTypeByName(schema.name)).FromString(
        message.encode()
    )


def test_plane_boundaries_are_h_away_from_what_they_guard(g1_desc):
    r = RobotModel(g1_desc)
    sim = MujocoSimulator(g1_desc, r.model)
    q = r.standing_configuration()
    q[r.joint_q_indices(["left_shoulder_pitch_joint"])[0]] = -0.6  # the fist off its rest pose
    sim.reset(q)
    specs = [
        FramePositionSpec(
            name="fist", frame="left_wrist_yaw_link", relative_to="torso_link", axis="z", max=0.1
        ),
        FramePositionSpec(name="hand_world_x", frame="right_wrist_yaw_link", axis="x", min=-0.2),
        FrameDistanceSpec(name="feet_apart", frame="left_sole", from_frame="right_sole", min=0.05),
        ComHeightSpec(name="com_floor", min=0.5),
        SwingClearanceSpec(name="swing", min=0.1),
    ]
    feet = [c.name for c in g1_desc.contacts]
    m = MeasuredBarriers(
        sim.model, specs, g1_desc.torso_frame, g1_desc.base_link, g1_desc.actuated_joints, feet
    )
    mujoco.mj_forward(sim.model, sim.data)
    hs = m.evaluate(sim.data, ("right_sole",))
    planes = m.boundary_planes(sim.data, ("right_sole",))
    assert set(planes) == set(hs)  # every spec here is a plane
    guarded = {
        "fist": m._pose(sim.data, "left_wrist_yaw_link")[0],
        "hand_world_x": m._pose(sim.data, "right_wrist_yaw_link")[0],
        "feet_apart": m._pose(sim.data, "left_sole")[0],
        "com_floor": sim.data.subtree_com[m.root],
        "swing": m._pose(sim.data, "left_sole")[0],
    }
    for name, (point, normal) in planes.items():
        assert np.linalg.norm(normal) == pytest.approx(1.0)
        d = float(normal @ (guarded[name] - point))  # signed distance of the frame to its boundary
        assert abs(d) == pytest.approx(abs(hs[name]), abs=1e-12), name
        assert np.linalg.norm(np.cross(guarded[name] - point, normal)) < 1e-12, name  # the projection
    assert planes.keys() - m.boundary_planes(sim.data, ("left_sole", "right_sole")).keys() == {"swing"}
    upd = safety_overlay("g1", 0.5, sim.data.subtree_com[1], None, None, None, {}, {
        n: (p, e, hs[n]) for n, (p, e) in planes.items()})  # fmt: skip
    (e,) = _decoded(upd).entities
    assert len(e.cubes) == len(planes) and all(t.text for t in e.texts)
    red, amber, green = (_decoded(margin_color(h)) for h in (-0.01, 0.01, 0.05))
    assert red.r > 0.8 > green.r and green.g > 0.7 > red.g and amber.r > amber.b  # by the margin


def _field_exists(schema: dict, fields: list[str]) -> bool:
    """Whether a JSON schema (pydantic's, with $defs) has the nested field path."""
    defs = schema.get("$defs", {})

    def resolve(node):
        while "$ref" in node:
            node = defs[node["$ref"].rsplit("/", 1)[-1]]
        return node

    node = resolve(schema)
    for f in fields:
        options = [resolve(o) for o in node.get("anyOf", [node])]
        nxt = None
        for o in options:
            if f in o.get("properties", {}):
                nxt = o["properties"][f]
            elif isinstance(o.get("additionalProperties"), dict):
                nxt = o["additionalProperties"]
        if nxt is None:
            return False
        node = resolve(nxt)
    return True


def test_the_shipped_layout_is_current_and_every_path_is_in_the_log():
    """deploy/foxglove/g1-layout.json is what `python -m safewbc.viz.layout g1` writes, and every
    message path it plots names a channel the log registers and a field of that channel's schema."""
    import json

    from safewbc.viz import layout as lay
    from schemas import TOPICS, key

    assert lay.shipped_path("g1").read_text() == lay.layout_json("g1")
    by_key = {key("g1", n): t.model.model_json_schema() for n, t in TOPICS.items()}
    paths = [p for ps in lay.message_paths("g1", lay.barrier_names("g1")).values() for p in ps]
    assert {"swing_clearance", "com_floor", "left_fist_height"} <= {p.rsplit(".", 1)[-1] for p in paths}
    for p in paths:
        topic, *fields = p.split(".")
        assert topic in by_key, p
        assert _field_exists(by_key[topic], fields), p
    assert not _field_exists(by_key[key("g1", "safety/status")], ["no_such_field"])  # the check can fail
    doc = json.loads(lay.shipped_path("g1").read_text())
    left = [item["content"] for item in doc["content"]["items"][0]["content"]["items"]]
    assert [panel["panelType"] for panel in left] == ["ThreeDee", "Log"]
    assert left[1]["config"]["topicToRender"] == key("g1", "viz/log")
