"""`safewbc report run.mcap`: the summary and plots of a distributed run, from the log alone.

The run configuration, the measured states (q, contact wrenches), the references, the commands
and the controller's diagnostics are all in the log; measured quantities are recomputed from the
logged q with MuJoCo's kinematics, through the same `Recorder` as the single-process runner, so
both produce the same summary for the same trajectory. A run on a robot stand-in (`--gateway
unitree-g1 --robot-sim`) logged estimates; its `ground_truth.mcap` beside the log then takes their
place for judging, and the estimates are compared with it (`EstimationAccount`).
"""

from __future__ import annotations

from pathlib import Path

import mujoco
import numpy as np
import pinocchio as pin

from schemas import (
    ActuationMode,
    EStop,
    GatewayStatus,
    MonitorAccount,
    RobotState,
    RunConfigMsg,
    SafetyStatus,
    ServiceEvent,
    ServiceStart,
    ServiceStop,
    TaskReferences,
    TorqueCommand,
    WbcDiagnostics,
)
from schemas.topics import PREFIX, key

from ..experiments import RunSetup, experiment
from ..physics import fall_reason, weight
from ..robot.conventions import StateMap
from ..robot.loader import build_mujoco
from ..runtime.mcap_log import LogError, messages_by_topic
from ..runtime.stack import StackConfig
from ..safety.measured_barriers import MeasuredBarriers
from ..sim.mujoco_sim import load_state
from ..sim.perturbation import perturb
from .metrics import Recorder, RunRecord, summarize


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


TRUTH_LOG = "ground_truth.mcap"  # written by the stand-in (`safewbc robot-sim --truth-log`)


def _truth_by_ms(path: Path, robot: str, tick0_ms: int = 0) -> dict | None:
    """The stand-in's ground-truth states by the run's time in ms (the robot's tick less its tick
    at the run's start, `LoopReport.robot_tick0_ms`: the stand-in's clock starts when it does), or
    None without a truth log (a MuJoCo gateway's states are the simulator's own). Each is
    re-stamped with the run's time."""
    if not path.exists():
        return None
    try:
        rows = messages_by_topic(path).get(key(robot, "state"), [])
    except LogError as e:
        raise ReportError(f"unreadable ground truth {path}: {e}") from e
    out = {}
    for m in _parse(rows, RobotState):
        ms = round(m.header.t * 1e3) - tick0_ms
        if ms >= 0:
            out[ms] = m.model_copy(update={"header": m.header.model_copy(update={"t": ms * 1e-3})})
    return out


class EstimationJudge:
    """The gateway's states against the truth at the same robot time (`EstimationAccount`)."""

    def __init__(self, mass: float):
        self.loaded = 0.1 * weight(mass)
        self.missing = 0
        self.ang, self.vel, self.pos, self.contact, self.fz = [], [], [], [], []

    def add(self, est: RobotState, true: RobotState) -> None:
        qe, qt = np.asarray(est.q), np.asarray(true.q)
        Re, Rt = StateMap.base_rotation(qe), StateMap.base_rotation(qt)
        self.ang.append(float(np.linalg.norm(pin.log3(Rt.T @ Re))))
        self.vel.append(Re @ np.asarray(est.v[:3]) - Rt @ np.asarray(true.v[:3]))
        self.pos.append(qe[:3] - qt[:3])
        for name, w in true.wrenches.items():
            we = est.wrenches.get(name)
            if we is not None:
                self.contact.append((we[2] > self.loaded) == (w[2] > self.loaded))
                self.fz.append(we[2] - w[2])

    def account(self, estimated: list[str]) -> dict:
        if not self.ang:
            raise ReportError("no state of the run has a ground-truth state at its time")
        pos = np.array(self.pos)
        return {
            "states_judged": len(self.ang),
            "states_without_truth": self.missing,
            "orientation_rms_rad": float(np.sqrt(np.mean(np.square(self.ang)))),
            "velocity_rms_mps": np.sqrt(np.mean(np.square(self.vel), axis=0)).tolist(),
            "position_drift_max_m": np.abs(pos - pos[0]).max(axis=0).tolist(),
            "contact_right_share": float(np.mean(self.contact)) if self.contact else 1.0,
            "normal_force_rms_n": float(np.sqrt(np.mean(np.square(self.fz)))) if self.fz else 0.0,
            "estimated": estimated,
        }


def _touchdowns(refs: dict) -> list:
    """Touchdowns as the planner announced them on the wire: (t, foot unknown, how)."""
    return [(r.header.t, None, r.touchdown) for _, r in sorted(refs.items()) if r.touchdown is not None]


def first_stop(gateway: list) -> dict:
    """The first gateway status out of torque control (`first_stop_s`, `first_stop`: its mode and
    reason), or nothing: a run that ends in a stop must say so and when."""
    stopped = [g for g in gateway if g.mode != ActuationMode.TORQUE]
    if not stopped:
        return {}
    g = min(stopped, key=lambda g: g.header.t)
    return {"first_stop_s": round(g.header.t, 3), "first_stop": f"{g.mode}: {g.reason}"[:300]}


def build_report(
    mcap_path: str | Path, out_dir: str | Path | None = None, plots: bool = True, with_recorder: bool = False
):
    """The summary (and, with `with_recorder`, the per-tick samples) rebuilt from a log."""
    mcap_path = Path(mcap_path)
    if not mcap_path.exists():
        raise ReportError(f"no such log: {mcap_path}")
    try:
        by_topic = messages_by_topic(mcap_path)
    except LogError as e:
        raise ReportError(str(e)) from e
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
    setup = RunSetup.of(cfg)
    desc, robot, specs = setup.desc, setup.robot, setup.specs
    mj = build_mujoco(desc, cfg.sim_dt)
    if cfg.sim_perturbation is not None:  # measured on the robot that ran, not on its model
        perturb(mj, desc, cfg.sim_perturbation)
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

    done = [e for e in events if e.service == "sim" and e.event == "done"]
    tick0 = (done[-1].data.robot_tick0_ms or 0) if done and done[-1].data else 0
    truth = _truth_by_ms(mcap_path.parent / TRUTH_LOG, robot_name, tick0)
    judge = EstimationJudge(robot.mass) if truth is not None else None
    failures = 0
    for st in states:
        r, c, dg = refs.get(st.tick), cmds.get(st.tick), diags.get(st.tick)
        if r is None or c is None:
            continue  # a tick without an answer (e.g. after the wbc died) has nothing to score
        if judge is not None:  # judged on the robot's truth, the gateway's estimate compared with it
            true_st = truth.get(round(st.header.t * 1e3))
            if true_st is None:
                judge.missing += 1
                continue
            judge.add(st, true_st)
            st = true_st.model_copy(update={"tick": st.tick, "header": st.header})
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
            com_axes=tuple(r.com_axes),
            degraded=dg is not None and dg.degraded == "barrier_slack",
        )

    loop = done[-1].data.model_dump(mode="json", exclude={"kind"}) if done and done[-1].data else {}
    monitor = None
    for e in events:
        if isinstance(e.data, ServiceStart):
            loop.setdefault("scheduling", {})[e.service] = e.data.scheduling
        elif isinstance(e.data, MonitorAccount):
            monitor = e.data
        elif isinstance(e.data, ServiceStop) and e.service == "wbc" and "wait" in e.data.stats:
            loop["wbc_wait"] = e.data.stats["wait"]  # block / spin (realtime) or lockstep
    fell = loop.get("end") == "fell"
    duration = done[-1].header.t if done else states[-1].header.t
    fall = {"t_s": duration, "reason": loop.get("fall_reason") or "fell"} if fell else None
    leg_contacts = states[-1].leg_contacts
    if judge is not None:  # a fall is the truth's, whatever the estimate said
        base0 = float(robot.standing_configuration()[2])
        for t_ms, ts in sorted(truth.items()):
            if t_ms <= round(duration * 1e3) and (why := fall_reason(ts.other_contacts, ts.q[2], base0)):
                fell, fall = True, {"t_s": ts.header.t, "reason": why}
                break
        leg_contacts = max(ts.leg_contacts for ts in truth.values())
    record = RunRecord(cfg, rec, _touchdowns(refs), leg_contacts)
    summary = summarize(
        rec,
        cfg.scenario,
        desc.name,
        duration,
        fell,
        failures,
        extra={
            "fall": fall,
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
                "damping_reasons": sorted({g.reason for g in gateway if g.mode == ActuationMode.DAMPING}),
                "stop_reasons": sorted({g.reason for g in gateway if g.mode != ActuationMode.TORQUE}),
                **first_stop(gateway),
                # the monitor's own account (None if it was killed before it could write it)
                "monitor_states_checked": monitor.states_checked if monitor else None,
                "monitor_states_shed": monitor.states_shed if monitor else None,
                "missing_from_log": monitor.missing_from_log if monitor else None,
                "checks_on_estimates": sorted({c for st in statuses for c in st.on_estimates}) or None,
            },
            "service_events": [
                f"{e.service}:{e.event}" + (f" ({e.detail[:120]})" if e.detail and e.event != "done" else "")
                for e in events
            ],
            "config": cfg.model_dump(mode="json"),
            **experiment(cfg.scenario).metrics(record),
            **(
                {"estimation": judge.account(sorted({f for st in states for f in st.estimated}))}
                if judge is not None
                else {}
            ),
        },
    )
    if judge is not None:
        summary.metrics_from = "mujoco (the stand-in's ground truth, ground_truth.mcap)"
    if out_dir is not None:
        out = Path(out_dir)
        summary.write(out)
        if plots:
            from .plots import write_plots

            write_plots(rec, out, cfg.scenario)
    return (summary, rec) if with_recorder else summary
