"""`safewbc report run.mcap`: the summary and plots of a distributed run, from the log alone.

The run configuration, the measured states (q, contact wrenches), the references, the commands
and the controller's diagnostics are all in the log; measured quantities are recomputed from the
logged q with MuJoCo's kinematics, through the same `Recorder` as the single-process runner, so
both produce the same summary for the same trajectory.
"""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np

from schemas import (
    EStop,
    GatewayStatus,
    RobotState,
    RunConfigMsg,
    SafetyStatus,
    ServiceEvent,
    TaskReferences,
    TorqueCommand,
    WbcDiagnostics,
)
from schemas.topics import PREFIX, key

from ..robot.conventions import StateMap
from ..robot.description import load_description
from ..robot.loader import build_mujoco
from ..robot.model import RobotModel
from ..runtime.mcap_log import messages_by_topic
from ..runtime.stack import StackConfig
from ..safety.measured_barriers import MeasuredBarriers
from ..sim.mujoco_sim import load_state
from .metrics import Recorder, commanded_lateral_path, summarize, walking_summary, write_summary


class ReportError(ValueError):
    pass


def _parse(rows, model):
    out = []
    for _, raw in rows:
        try:
            out.append(model.model_validate_json(raw))
        except ValueError:
            pass
    return out


def _walking(cfg, rec, refs: dict, states: list) -> dict:
    """Walking metrics from the wire: touchdowns as the planner announced them, leg contacts as
    the gateway counted them (cumulative in every state)."""
    if cfg.scenario not in ("walk", "push"):
        return {}
    touchdowns = [(r.header.t, None, r.touchdown) for _, r in sorted(refs.items()) if r.touchdown is not None]
    return walking_summary(
        rec,
        touchdowns,
        states[-1].leg_contacts,
        getattr(cfg, "clearance", None),
        getattr(cfg, "velocity_changes", None),
        commanded_lateral_path(cfg, rec.samples[-1].t - 0.5 if rec.samples else 0.0),
    )


def build_report(
    mcap_path: str | Path, out_dir: str | Path | None = None, plots: bool = True, with_recorder: bool = False
):
    """The summary (and, with `with_recorder`, the per-tick samples) rebuilt from a log."""
    mcap_path = Path(mcap_path)
    if not mcap_path.exists():
        raise ReportError(f"no such log: {mcap_path}")
    by_topic = messages_by_topic(mcap_path)
    robot_name = None
    for t in by_topic:
        if t.startswith(f"{PREFIX}/") and t.endswith("/config"):
            robot_name = t.split("/")[1]
    if robot_name is None:
        raise ReportError(f"{mcap_path}: no run configuration in the log")
    k = lambda name: key(robot_name, name)  # noqa: E731
    cfg_msgs = _parse(by_topic.get(k("config"), []), RunConfigMsg)
    if not cfg_msgs:
        raise ReportError(f"{mcap_path}: unreadable run configuration")
    stack = StackConfig.model_validate(cfg_msgs[-1].config)
    cfg = stack.run_config()
    desc = load_description(cfg.robot)
    robot = RobotModel(desc)
    standing_z = float(robot.standing_com()[2])
    specs = cfg.effective_barriers(standing_z)
    mj = build_mujoco(desc, cfg.sim_dt)
    data = mujoco.MjData(mj)
    smap = StateMap(robot.model, mj, desc.actuated_joints)
    rec = Recorder(
        desc, cfg.settle_s, specs=specs, measured=MeasuredBarriers.for_description(mj, specs, desc)
    )

    states = _parse(by_topic.get(k("state"), []), RobotState)
    refs = {m.tick: m for m in _parse(by_topic.get(k("references"), []), TaskReferences)}
    cmds = {m.tick: m for m in _parse(by_topic.get(k("command"), []), TorqueCommand)}
    diags = {m.tick: m for m in _parse(by_topic.get(k("diagnostics"), []), WbcDiagnostics)}
    events = _parse(by_topic.get(k("events"), []), ServiceEvent)
    statuses = _parse(by_topic.get(k("safety/status"), []), SafetyStatus)
    gateway = _parse(by_topic.get(k("gateway/status"), []), GatewayStatus)
    estops = _parse(by_topic.get(k("safety/estop"), []), EStop)
    if not states:
        raise ReportError(f"{mcap_path}: no robot states in the log")

    failures = 0
    for st in states:
        r, c, dg = refs.get(st.tick), cmds.get(st.tick), diags.get(st.tick)
        if r is None or c is None:
            continue  # a tick without an answer (e.g. after the wbc died) has nothing to score
        load_state(mj, data, smap, np.asarray(st.q), np.asarray(st.v))
        wrenches = {name: np.asarray(w) for name, w in st.wrenches.items()}
        ok = dg.ok if dg is not None else c.ok
        failures += 0 if ok else 1
        tick_us = (
            dg.timings_us if dg is not None else {"model": 0.0, "assembly": 0.0, "solve": 0.0, "total": 0.0}
        )
        bctrl = {
            n: {kk: (float("nan") if vv is None else vv) for kk, vv in b.model_dump().items()}
            for n, b in (dg.barriers.items() if dg is not None else [])
        }
        rec.record(
            st.header.t,
            mj,
            data,
            wrenches,
            st.other_contacts,
            tuple(r.contacts),
            r.com.pos,
            r.torso.pos,
            r.arms.pos if r.arms is not None else None,
            np.asarray(c.torque),
            robot.torque_limit,
            ok,
            c.fallback,
            tick_us,
            bctrl,
            swing_refs={sf.frame: sf.ref.pos for sf in r.swing_feet},
        )

    done = [e for e in events if e.service == "sim" and e.event == "done"]
    loop = json.loads(done[-1].detail) if done else {}
    monitor = {}
    for e in events:
        detail = json.loads(e.detail) if e.detail.startswith("{") else {}
        if e.event == "start" and detail.get("scheduling"):
            loop.setdefault("scheduling", {})[e.service] = detail["scheduling"]
        elif e.event == "stop" and e.service == "safety_monitor" and detail:
            monitor = detail
        elif e.event == "stop" and e.service == "wbc" and "wait" in detail:
            loop["wbc_wait"] = detail["wait"]  # block / spin (realtime) or lockstep
    fell = loop.get("end") == "fell"
    duration = done[-1].header.t if done else states[-1].header.t
    summary = summarize(
        rec,
        cfg.scenario,
        desc.name,
        duration,
        fell,
        failures,
        extra={
            "control_hz": cfg.control_hz,
            "sim_dt": cfg.sim_dt,
            "formulation": cfg.formulation,
            "mode": stack.mode,
            "source": str(mcap_path),
            "loop": loop,
            "messages": {t.split("/", 2)[-1]: len(v) for t, v in by_topic.items()},
            "safety": {
                "status_messages": len(statuses),
                "violations_reported": sum(1 for s in statuses if not s.ok),
                "estops": [e.reason for e in estops],
                "gateway_modes": sorted({g.mode for g in gateway}),
                "damping_reasons": sorted({g.reason for g in gateway if g.mode == "damping"}),
                # the monitor's own account (None if it was killed before it could write it)
                "monitor_states_checked": monitor.get("states_checked"),
                "missing_from_log": monitor.get("missing_from_log"),
            },
            "service_events": [
                f"{e.service}:{e.event}" + (f" ({e.detail[:120]})" if e.detail and e.event != "done" else "")
                for e in events
            ],
            "config": cfg.model_dump(mode="json"),
            **_walking(cfg, rec, refs, states),
        },
    )
    if out_dir is not None:
        out = Path(out_dir)
        write_summary(summary, out)
        if plots:
            from .plots import write_plots

            write_plots(rec, out, cfg.scenario)
    return (summary, rec) if with_recorder else summary
