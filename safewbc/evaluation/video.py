"""A video and key frames of a run, rendered headless from its log alone.

`render(mcap, out_dir)` replays the logged states (robot time, `fps` frames a second) in MuJoCo's
offscreen renderer and writes `out_dir/run.mp4` (H.264 through PyAV) with the time and the
monitor's numbers of that moment burned in (the smallest measured barrier h, the ZMP margin, the
gateway's mode), and PNG key frames: the start, the lowest CoM, the largest torso pitch, the
smallest barrier h, the push (when the run has one) and the end (`keyframes.json` says which
state each is). The camera follows the base.

MuJoCo picks its GL backend when it is first imported, so rendering runs in a process of its own
with `MUJOCO_GL=egl` (`render_in_subprocess`: what `safewbc report` and the main job call; it
returns at once with `wait=False`, so the main job renders one experiment while the next runs).
Without a GL platform the subprocess fails, and the caller reports that in one line and goes on.

    .venv/bin/python -m safewbc.evaluation.video out/squat/run.mcap [out_dir]
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np

VIDEO, KEYFRAMES = "run.mp4", "keyframes.json"


def _text_lines(status, gateway) -> list[str]:
    lines = []
    if status is not None:
        if status.barriers:
            name, h = min(status.barriers.items(), key=lambda kv: kv[1])
            lines.append(f"{name} h = {h * 1000:+.1f} mm")
        if status.zmp_margin is not None:
            lines.append(f"ZMP margin {status.zmp_margin * 1000:+.0f} mm")
        if not status.ok:
            lines.append("MONITOR: " + "; ".join(status.violations)[:60])
    if gateway is not None:
        lines.append(f"gateway: {gateway.mode}")
    return lines


class _Timeline:
    """Messages sorted by robot time; `at(t)`: the newest at or before t (None before the first)."""

    def __init__(self, rows: list):
        self.rows = sorted(rows, key=lambda m: m.header.t)
        self.t = np.array([m.header.t for m in self.rows])

    def at(self, t: float):
        i = int(np.searchsorted(self.t, t, side="right")) - 1
        return self.rows[i] if i >= 0 else None


def render(
    mcap: str | Path, out_dir: str | Path, fps: float = 20.0, width: int = 640, height: int = 480
) -> dict:
    """Render the run of `mcap` (module doc); returns what was written."""
    import av
    import mujoco
    from PIL import Image, ImageDraw

    from schemas import GatewayStatus, RobotState, RunConfigMsg, SafetyStatus, key

    from ..experiments import RunSetup
    from ..robot.conventions import StateMap
    from ..robot.loader import build_mujoco
    from ..runtime.mcap_log import messages_by_topic
    from ..runtime.stack import StackConfig
    from ..sim.mujoco_sim import load_state

    mcap, out_dir = Path(mcap), Path(out_dir)
    by_topic = messages_by_topic(mcap)
    robot_name = next(t.split("/")[1] for t in by_topic if t.endswith("/config"))
    k = lambda name: key(robot_name, name)  # noqa: E731
    parse = lambda name, model: [model.model_validate_json(raw) for _, raw in by_topic.get(k(name), [])]  # noqa: E731
    stack = StackConfig.model_validate(parse("config", RunConfigMsg)[-1].config)
    cfg = stack.run_config()
    setup = RunSetup.of(cfg)
    states = sorted(parse("state", RobotState), key=lambda m: m.header.t)
    status = _Timeline(parse("safety/status", SafetyStatus))
    gateway = _Timeline(parse("gateway/status", GatewayStatus))
    if not states:
        raise ValueError(f"{mcap}: no states to render")
    model = build_mujoco(setup.desc, cfg.sim_dt)
    data = mujoco.MjData(model)
    smap = StateMap(setup.robot.model, model, setup.desc.actuated_joints)
    torso = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, setup.desc.torso_frame)

    # the states shown: one per frame period of robot time, and the key moments
    frames, next_t = [], states[0].header.t
    for i, s in enumerate(states):
        if s.header.t >= next_t - 1e-9:
            frames.append(i)
            next_t += 1.0 / fps
    com_z, pitch, h_min = [], [], []
    for s in states:
        load_state(model, data, smap, np.asarray(s.q), np.asarray(s.v))
        com_z.append(float(data.subtree_com[1][2]))
        R = data.xmat[torso].reshape(3, 3)
        pitch.append(float(np.arcsin(np.clip(-R[2, 0], -1.0, 1.0))))
        st = status.at(s.header.t)
        h_min.append(min(st.barriers.values()) if st is not None and st.barriers else np.inf)
    keys = {
        "start": 0,
        "lowest_com": int(np.argmin(com_z)),
        "torso_pitch_peak": int(np.argmax(np.abs(pitch))),
    }
    if np.isfinite(h_min).any():
        keys["barrier_min"] = int(np.argmin(h_min))
    if cfg.pushes:
        t_push = cfg.pushes[0].t + cfg.pushes[0].duration
        keys["push"] = int(np.searchsorted([s.header.t for s in states], t_push))
    keys["end"] = len(states) - 1

    model.vis.headlight.ambient[:] = 0.45  # the floor and the robot lit from the camera
    model.vis.headlight.diffuse[:] = 0.6
    model.vis.quality.offsamples = 0  # no multisampling: a software GL resolves it slowly
    renderer = mujoco.Renderer(model, height, width)
    cam = mujoco.MjvCamera()
    cam.type = mujoco.mjtCamera.mjCAMERA_FREE
    cam.distance, cam.azimuth, cam.elevation = 2.6, 140.0, -15.0

    def picture(i: int) -> Image.Image:
        s = states[i]
        load_state(model, data, smap, np.asarray(s.q), np.asarray(s.v))
        cam.lookat[:] = [float(s.q[0]), float(s.q[1]), 0.6]
        renderer.update_scene(data, camera=cam)
        img = Image.fromarray(renderer.render())
        draw = ImageDraw.Draw(img)
        text = [f"{cfg.scenario}  t = {s.header.t:6.2f} s"]
        text += _text_lines(status.at(s.header.t), gateway.at(s.header.t))
        draw.rectangle([0, 0, width, 14 * len(text) + 8], fill=(0, 0, 0))
        for n, line in enumerate(text):
            draw.text((8, 4 + 14 * n), line, fill=(255, 255, 255))
        return img

    out_dir.mkdir(parents=True, exist_ok=True)
    with av.open(str(out_dir / VIDEO), "w") as container:
        stream = container.add_stream("libx264", rate=int(round(fps)))
        stream.width, stream.height, stream.pix_fmt = width, height, "yuv420p"
        for i in frames:
            for packet in stream.encode(av.VideoFrame.from_image(picture(i))):
                container.mux(packet)
        for packet in stream.encode():
            container.mux(packet)
    written = {}
    for name, i in keys.items():
        path = out_dir / f"key_{name}.png"
        picture(i).save(path)
        written[name] = {"file": path.name, "t_s": states[i].header.t}
    renderer.close()
    doc = {"video": VIDEO, "frames": len(frames), "fps": fps, "size": [width, height], "keyframes": written}
    (out_dir / KEYFRAMES).write_text(json.dumps(doc, indent=1))
    return doc


def render_in_subprocess(mcap: str | Path, out_dir: str | Path, wait: bool = True, timeout_s: float = 600.0):
    """Run `render` in its own process with `MUJOCO_GL=egl` (unless the caller's environment names
    a backend). With `wait`: (True, "") or (False, the reason in one line); without: the Popen."""
    env = dict(os.environ)
    env.setdefault("MUJOCO_GL", "egl")
    cmd = [sys.executable, "-m", "safewbc.evaluation.video", str(mcap), str(out_dir)]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    if not wait:
        return proc
    return finish(proc, timeout_s)


def finish(proc: subprocess.Popen, timeout_s: float = 600.0) -> tuple[bool, str]:
    """Wait for a `render_in_subprocess(wait=False)`: (True, "") or (False, why in one line)."""
    try:
        _, err = proc.communicate(timeout=timeout_s)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return False, f"video: rendering took longer than {timeout_s:.0f} s, stopped"
    if proc.returncode == 0:
        return True, ""
    last = next((ln for ln in reversed(err.strip().splitlines()) if ln.strip()), "no message")
    return False, f"video: not rendered ({last.strip()[:200]})"


def main(argv: list[str]) -> int:
    if not argv or len(argv) > 2:
        print("usage: python -m safewbc.evaluation.video RUN.mcap [OUT_DIR]", file=sys.stderr)
        return 2
    mcap = Path(argv[0])
    doc = render(mcap, Path(argv[1]) if len(argv) > 1 else mcap.parent)
    print(f"wrote {doc['video']} ({doc['frames']} frames) and {len(doc['keyframes'])} key frames")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
