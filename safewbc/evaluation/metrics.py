"""Closed-loop measurements and the run summary, computed from the simulator's state.

Physics is the judge: tracking errors use MuJoCo's CoM, body orientations and joint positions;
the ZMP and friction margins use MuJoCo's contact forces — never the controller's λ.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..control.contacts import signed_distance_inside, support_polygon
from ..control.rotations import euler_zyx, wrap_angle
from ..physics import loaded_feet, weight
from ..robot.description import RobotDescription
from .summary import Summary


@dataclass
class Sample:
    t: float
    com: np.ndarray
    com_ref: np.ndarray
    torso: np.ndarray
    torso_ref: np.ndarray
    arms: np.ndarray
    arms_ref: np.ndarray
    zmp: np.ndarray
    zmp_margin: float
    friction_margin: float
    other_contacts: int
    base_height: float
    torque_ratio: float
    qp_ok: bool
    fallback: bool
    tick_us: dict
    barrier_h: dict  # measured in MuJoCo, per barrier spec name
    barrier_ctrl: dict  # the controller's per-tick barrier diagnostics (h, hdot, margin, slack)
    # walking: {"frame", "pos", "ref", "stance", "stance_pos", "stance_rot"} (Figs. 11, 12)
    swing: dict | None = None
    com_axes: tuple[bool, bool, bool] = (True, True, True)  # CoM axes that were a task this tick
    degraded: bool = False  # solved only with the hard barriers relaxed (their slack)


@dataclass
class Recorder:
    desc: RobotDescription
    settle_s: float
    specs: list = field(default_factory=list)
    measured: object = None  # MeasuredBarriers
    samples: list[Sample] = field(default_factory=list)

    def __post_init__(self):
        self._arm_qpos: np.ndarray | None = None
        self._torso_body: int | None = None

    def record(
        self,
        t: float,
        model,
        data,
        wrenches: dict[str, np.ndarray],
        other_contacts: int,
        contacts: tuple[str, ...],
        com_ref,
        torso_ref,
        arms_ref,
        torque: np.ndarray,
        torque_limit: np.ndarray,
        ok: bool,
        fallback: bool,
        tick_us: dict,
        barrier_ctrl: dict,
        swing_refs: dict | None = None,
        com_axes: tuple[bool, bool, bool] = (True, True, True),
        degraded: bool = False,
    ) -> Sample:
        """One sample from a MuJoCo state (`model`, `data` with kinematics computed) and the
        measured per-foot wrenches (world frame, about each sole site) — the same inputs whether
        they come from the in-process simulator or from a logged `RobotState`."""
        import mujoco

        if self._arm_qpos is None:
            self._arm_qpos = np.array(
                [
                    model.jnt_qposadr[mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, j)]
                    for j in self.desc.arm_joints
                ],
                dtype=int,
            )
            self._torso_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.desc.torso_frame)
            self._root_body = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, self.desc.base_link)
            self._site = {
                c.name: mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, c.name) for c in self.desc.contacts
            }
        # the support: the planner's contacts and any foot that carries load before the planner
        # has declared it (a touchdown is seen one tick after the touch)
        body_weight = weight(np.sum(model.body_mass))
        support = list(contacts) + [c for c in loaded_feet(wrenches, body_weight) if c not in contacts]
        poses = [
            (data.site_xmat[self._site[c]].reshape(3, 3), data.site_xpos[self._site[c]]) for c in support
        ]
        polygon = support_polygon(poses, [self.desc.contact(c).sole for c in support])
        cop = measured_cop(wrenches, {c: data.site_xpos[self._site[c]] for c in wrenches})
        if cop is not None:
            margin = signed_distance_inside(polygon, cop)
        else:
            cop, margin = np.full(2, np.nan), -np.inf
        mu = self.desc.friction.mu
        fric = np.inf
        for c in loaded_feet({c: wrenches[c] for c in contacts}, body_weight):
            w = wrenches[c]
            fric = min(fric, mu - float(np.hypot(w[0], w[1])) / w[2])
        arms = data.qpos[self._arm_qpos].copy()
        s = Sample(
            t=t,
            com=data.subtree_com[self._root_body].copy(),
            com_ref=np.array(com_ref, float),
            torso=euler_zyx(data.xmat[self._torso_body].reshape(3, 3)),
            torso_ref=np.array(torso_ref, float),
            arms=arms,
            arms_ref=np.array(arms_ref, float) if arms_ref is not None else arms.copy(),
            zmp=cop,
            zmp_margin=margin,
            friction_margin=fric,
            other_contacts=int(other_contacts),
            base_height=float(data.qpos[2]),
            torque_ratio=float(np.max(np.abs(torque) / torque_limit)),
            qp_ok=bool(ok),
            fallback=bool(fallback),
            tick_us=dict(tick_us),
            barrier_h=self.measured.evaluate(data, contacts) if self.measured is not None else {},
            barrier_ctrl=barrier_ctrl,
            com_axes=tuple(bool(a) for a in com_axes),
            degraded=bool(degraded),
        )
        if swing_refs and len(contacts) == 1:
            frame, ref = next(iter(swing_refs.items()))
            st = contacts[0]
            s.swing = {
                "frame": frame,
                "pos": data.site_xpos[self._site[frame]].copy(),
                "ref": np.array(ref, float),
                "stance": st,
                "stance_pos": data.site_xpos[self._site[st]].copy(),
                "stance_rot": data.site_xmat[self._site[st]].reshape(3, 3).copy(),
                "side": 1.0 if frame == self.desc.contacts[0].name else -1.0,
            }  # as MeasuredBarriers
        self.samples.append(s)
        return s


def measured_cop(wrenches: dict[str, np.ndarray], sites: dict[str, np.ndarray], min_fz: float = 1e-6):
    """Centre of pressure (= ZMP on flat ground) of measured per-foot wrenches (world frame,
    moments about each foot's sole site): the total wrench about the mean site, then
    p = o + (-M_y, M_x) / F_z. None when the feet carry no load."""
    names = [n for n in wrenches if n in sites]
    if not names:
        return None
    if len(names) == 1:  # one sole: the moments are already about its site (r = 0)
        w, p = wrenches[names[0]], sites[names[0]]
        return None if w[2] <= min_fz else np.array([p[0] - w[4] / w[2], p[1] + w[3] / w[2]])
    o = sum(sites[n] for n in names) / len(names)
    fz = mx = my = 0.0
    for n in names:
        w = wrenches[n]
        rx, ry, rz = sites[n] - o
        fx, fy, f_z = w[0], w[1], w[2]
        fz += f_z
        mx += w[3] + ry * f_z - rz * fy  # x and y of m + r × f (only these enter the CoP)
        my += w[4] + rz * fx - rx * f_z
    if fz <= min_fz:
        return None
    return np.array([o[0] - my / fz, o[1] + mx / fz])


def num(x, nd=6):
    """A finite float rounded, else None (JSON has no NaN/inf)."""
    x = float(x)
    return round(x, nd) if np.isfinite(x) else None


def _err_stats(err: np.ndarray, per_axis: bool) -> dict:
    if len(err) == 0:
        return {"rmse": None, "max": None}
    if per_axis and np.isnan(err).any():  # axes not controlled on some ticks: each over its own
        rmse, mx = [], []
        for column in err.T:
            e = column[~np.isnan(column)]
            rmse.append(round(float(np.sqrt(np.mean(e**2))), 6) if e.size else None)
            mx.append(round(float(np.max(np.abs(e))), 6) if e.size else None)
        return {"rmse": rmse, "max": mx}
    if per_axis:
        return {
            "rmse": np.sqrt(np.mean(err**2, axis=0)).round(6).tolist(),
            "max": np.max(np.abs(err), axis=0).round(6).tolist(),
        }
    return {"rmse": round(float(np.sqrt(np.mean(err**2))), 6), "max": round(float(np.max(np.abs(err))), 6)}


def summarize(
    rec: Recorder,
    scenario: str,
    robot: str,
    duration: float,
    fell: bool,
    qp_failures: int,
    extra: dict | None = None,
) -> Summary:
    """The measured summary; CoM errors only on the axes that were a task at each tick (NaN
    elsewhere, so walking's free horizontal CoM does not count as an error)."""
    S = [s for s in rec.samples if s.t >= rec.settle_s]
    com = np.array([np.where(s.com_axes, s.com - s.com_ref, np.nan) for s in S]).reshape(-1, 3)
    torso = np.array([wrap_angle(s.torso - s.torso_ref) for s in S]).reshape(-1, 3)
    arms = np.array([s.arms - s.arms_ref for s in S])
    ticks = np.array([s.tick_us["total"] for s in rec.samples[5:]] or [np.nan])
    split = (
        {
            k: {
                "median": round(float(np.median([s.tick_us[k] for s in rec.samples[5:]])), 1),
                "p99": round(float(np.percentile([s.tick_us[k] for s in rec.samples[5:]], 99)), 1),
            }
            for k in ("model", "assembly", "solve")
        }
        if len(rec.samples) > 5
        else {}
    )
    summary = {
        "scenario": scenario,
        "robot": robot,
        "duration_s": round(duration, 6),
        "fell": bool(fell),
        "tasks": {
            "com": _err_stats(com, True),
            "torso": _err_stats(torso, True),
            "arms": _err_stats(arms.ravel(), False),
        },
        "zmp_margin_min_m": num(min((s.zmp_margin for s in S), default=np.nan)),
        "friction_margin_min": num(min((s.friction_margin for s in S), default=np.nan)),
        "qp_failures": int(qp_failures),
        "fallback_ticks": int(sum(s.fallback for s in rec.samples)),
        "degraded_ticks": int(sum(s.degraded for s in rec.samples)),
        "torque_ratio_max": num(max((s.torque_ratio for s in rec.samples), default=np.nan)),
        "non_foot_floor_contacts": int(sum(s.other_contacts for s in rec.samples)),
        "tick_us": {
            "median": num(np.median(ticks), 1),
            "p99": num(np.percentile(ticks, 99), 1),
            "split": split,
        },
        "barriers": {},
        "metrics_from": "mujoco",
        "metrics_start_s": rec.settle_s,
    }
    summary["barriers"] = _barrier_summary(rec)
    away = _com_tracking_away_from_floor(rec, S)
    if away:
        summary["tasks"]["com_away_from_floor"] = away
    if extra:
        summary.update(extra)
    return Summary.model_validate(summary)


def _com_tracking_away_from_floor(rec: Recorder, S: list[Sample], clearance: float = 0.02) -> dict | None:
    """CoM tracking over the samples whose reference stays `clearance` above an enforced CoM floor."""
    floors = [s.min for s in rec.specs if s.type == "com_height" and s.enforce and s.min is not None]
    if not floors:
        return None
    floor = max(floors)
    err = np.array([s.com - s.com_ref for s in S if s.com_ref[2] >= floor + clearance]).reshape(-1, 3)
    return {**_err_stats(err, True), "reference_above_floor_by_m": clearance, "samples": len(err)}


def _barrier_summary(rec: Recorder) -> dict:
    """Per barrier: minimum h measured in MuJoCo over the whole run, when, and slack use."""
    out = {}
    for spec in rec.specs:
        hs = [(s.barrier_h[spec.name], s.t) for s in rec.samples if spec.name in s.barrier_h]
        if not hs:
            continue
        h_min, t_min = min(hs)
        slacks = [
            d["slack"]
            for s in rec.samples
            for n, d in s.barrier_ctrl.items()
            if n == spec.name or n.startswith(spec.name + "/")
        ]
        out[spec.name] = {
            "type": spec.type,
            "enforced": spec.enforce,
            "mode": spec.mode,
            "h_min": num(h_min),
            "t_min_s": num(t_min, 4),
            "h_final": num(hs[-1][0]),
            "slack_max": num(max(slacks, default=0.0), 9),
            "slack_ticks": int(sum(x > 1e-9 for x in slacks)),
            "measured_in": "mujoco",
        }
    return out


def lateral_from_stance(sw: dict, point: np.ndarray) -> float:
    """Lateral distance of a point from the stance sole, in the stance sole's frame, positive away
    from the stance foot toward the swing side (the y_sw of the paper's h = y_sw - d)."""
    rel = sw["stance_rot"].T @ (np.asarray(point) - sw["stance_pos"])
    return float(sw["side"] * rel[1])


@dataclass
class RunRecord:
    """A finished run as the experiments' extra metrics see it: the configuration, the recorded
    samples, the planner's touchdowns (t, foot, "contact" | "time") and the leg-leg contacts."""

    cfg: object
    recorder: Recorder
    touchdowns: list = field(default_factory=list)
    leg_collisions: int | None = None
