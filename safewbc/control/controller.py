"""Whole-body controller: state + task references -> motor torques, one QP per control tick.

`WholeBodyController.compute(q, v, refs)` updates the model once, evaluates the tasks, assembles
the contact constraints of the active domain (set of contacts in `refs.contacts`) and solves the
QP of eq. (16) with the A-ECBF rows (30) of the barriers enabled in this domain.

When the nominal problem has no valid solution, the command degrades in a fixed order, reported
in `ControlOutput.degraded`, `status` and `binding`:
1. `nominal`: the QP as configured (hard barriers as hard rows).
2. `barrier_slack`: every barrier soft — the A-ECBF decay gives way by a slack s ≥ 0 penalised
   by 1e4 s² (G q̈ + s ≥ −K_α η − F), while the dynamics, contact, friction, CoP/ZMP and torque rows
   stay hard; the hard barriers whose slack is used are named as binding. The slack is not
   bounded on purpose: the next level drops the robot, which is worse than any relaxation.
3. `damping`: τ = −D q̇ clipped (the last resort, counted in `failures`).
A barrier that becomes active (a domain switch) from a state Theorem 1 cannot certify (outside
its set, or nearing its boundary faster than its poles allow, eq. 26) is left unarmed, its row
open, until the first tick it can be certified (`status` names it, `barrier_log` says when it was
armed); only at the first tick is that a configuration error. NaN never leaves this class.
"""

from __future__ import annotations

import math
import time
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np

from ..physics import domain_of
from ..robot.description import RobotDescription
from ..robot.model import LOCAL, RobotModel
from . import compiled
from .barriers import (
    Barrier,
    BarrierState,
    TheoremOneError,
    auto_poles,
    build_barriers,
    check_theorem1,
    ecbf_gains,
)
from .contacts import contact_wrench_rows, support_polygon, world_wrench_map, zmp_from_wrench, zmp_rows
from .joint_feedback import SwingJointFeedback
from .prediction import CommandDelayPredictor
from .qp import INF, QPSolution, make_qp
from .references import References
from .tasks import ComTask, EulerZYXTask, FramePoseTask, IntegralAction, JointTask, Task

try:
    from ._kernels.contacts import ContactKinematics as CompiledContactKinematics
except ImportError:  # not built (no C++ compiler at install time): `_Domain._update_python` runs
    CompiledContactKinematics = None
CONTACTS_BACKEND = compiled.backend(CompiledContactKinematics)


class BarrierReport(Mapping):
    """A tick's barrier diagnostics, name -> {"h", "hdot", "margin", "slack"} (a read-only
    mapping): the tick keeps its four columns (lists, one entry per barrier of the domain) and
    a name's dict is made when it is read, so a tick costs the same whatever the number of
    barriers until someone looks (the recorder, the wbc service's diagnostics message)."""

    __slots__ = ("_index", "_h", "_hdot", "_margin", "_slack")
    _FIELDS = ("h", "hdot", "margin", "slack")

    def __init__(self, index: dict[str, int], h: list, hdot: list, margin: list, slack: list):
        self._index = index  # name -> row (the domain's, shared: never modified)
        self._h, self._hdot, self._margin, self._slack = h, hdot, margin, slack

    def __getitem__(self, name: str) -> dict:
        i = self._index[name]
        return {"h": self._h[i], "hdot": self._hdot[i], "margin": self._margin[i], "slack": self._slack[i]}

    def __iter__(self):
        return iter(self._index)

    def __len__(self) -> int:
        return len(self._index)

    def __repr__(self) -> str:
        return f"BarrierReport({dict(self.items())!r})"

    def wire(self) -> dict:
        """The report as plain dicts in one pass, a non-finite number as None (JSON has no NaN):
        what the wbc service publishes."""
        cols = (self._h, self._hdot, self._margin, self._slack)
        return {
            name: {k: (v if math.isfinite(v) else None) for k, v in zip(self._FIELDS, (c[i] for c in cols))}
            for name, i in self._index.items()
        }


@dataclass
class ControlOutput:
    torque: np.ndarray
    ok: bool
    status: str
    fallback: bool
    qdd: np.ndarray
    wrenches: np.ndarray
    zmp: np.ndarray
    iterations: int
    dynamics_residual: float
    timings_us: dict
    task_errors: dict
    barriers: BarrierReport = field(default_factory=lambda: BarrierReport({}, [], [], [], []))
    binding: list = field(default_factory=list)  # hard barriers that made the nominal problem infeasible
    # how far this tick's command degraded from the nominal problem (see WholeBodyController.compute)
    degraded: str = "nominal"


@dataclass
class BarrierInstance:
    """A configured barrier with its poles, gains K_α and activation bookkeeping."""

    spec: object
    barrier: Barrier
    poles: list
    gains: np.ndarray
    active: bool = False

    @property
    def name(self) -> str:
        return self.barrier.name


class _Domain:
    """One contact configuration: its QP (fixed shape) and constant wrench-cone rows."""

    def __init__(
        self,
        robot: RobotModel,
        desc: RobotDescription,
        contacts: tuple[str, ...],
        formulation: str,
        barriers: list[BarrierInstance],
        active_set: bool = True,
    ):
        self.contacts = contacts
        self.label = domain_of(contacts)
        self.barriers = [b for b in barriers if b.spec.enforce and self.label in b.spec.domains]
        nb = len(self.barriers)
        self.G = np.zeros((nb, robot.nv))
        self.lower = np.zeros(nb)
        self._barrier_arrays(barriers)
        self.frame_ids = [robot.frame_id(c) for c in contacts]
        self.soles = [desc.contact(c).cop_region for c in contacts]  # the sole less its CoP margin
        nc = len(contacts)
        self.constraints = robot.constraints  # loop closures (3 rows each), then rigid joints (1 each)
        self.n_contact = 6 * nc  # contact wrenches first, then the closed-chain rows
        self._chain_row0 = np.cumsum([self.n_contact] + [c.rows for c in self.constraints]).tolist()
        self.n_lambda = self._chain_row0[-1]
        self.n_zmp = 4 * nc  # a convex hull of nc rectangles has at most 4 nc edges
        blocks = [contact_wrench_rows(desc.friction, s) for s in self.soles]
        # one more row per contact: fz <= fz_max (infinite unless a contact switch blends it)
        fz_row = np.array([[0, 0, 1.0, 0, 0, 0]])
        blocks = [(np.vstack([R, fz_row]), np.append(b, INF)) for R, b in blocks]
        self.fz_min = desc.friction.fz_min
        self.n_cone = sum(len(b) for _, b in blocks)
        self.rows = np.zeros((self.n_cone + self.n_zmp, self.n_lambda))
        self.bounds = np.zeros(self.n_cone + self.n_zmp)
        r = 0
        for k, (R, b) in enumerate(blocks):
            self.rows[r : r + len(b), 6 * k : 6 * k + 6] = R
            self.bounds[r : r + len(b)] = b
            r += len(b)
        self.row_fz_min = [sum(len(b) for _, b in blocks[:k]) + 4 for k in range(nc)]  # -fz <= -fz_min
        self.row_fz_max = [sum(len(b) for _, b in blocks[: k + 1]) - 1 for k in range(nc)]
        self.J = np.zeros((self.n_lambda, robot.nv))
        self.drift = np.zeros(self.n_lambda)
        self.wrench_map = np.zeros((6, self.n_lambda))  # loop-force columns stay zero (internal forces)
        self._polygon_key: list[float] | None = None
        self.polygon: np.ndarray | None = None
        self._zmp_rows = self.rows[self.n_cone :]  # a view: the ZMP rows of `rows`, written per tick
        # the contacts' arithmetic of `update` in C++ (`_contacts.cpp`), or None: `_update_python`
        cls = compiled.use(CompiledContactKinematics)
        self._contact_kinematics = None if cls is None else cls(nc, robot.nv, 1e-3)
        reg = desc.regularization
        self.gamma = (reg.qdd, reg.torque, reg.wrench)
        self.formulation = formulation
        self.active_set = active_set
        soft = [b.spec.mode == "soft" for b in self.barriers]
        weights = [b.spec.slack_weight for b in self.barriers if b.spec.mode == "soft"]
        self.qp = make_qp(
            formulation,
            robot.nv,
            robot.nu,
            self.n_lambda,
            len(self.bounds),
            nb,
            robot.B,
            robot.torque_limit,
            self.gamma,
            soft=soft,
            slack_weight=max(weights, default=1e4),
            active_set=active_set,
        )
        self._relaxed_qp = None
        self.has_hard_barriers = any(b.spec.mode == "hard" for b in self.barriers)
        self.torque_fraction: dict[str, float] = {}  # what the QP's torque limits were set for
        self.torque_limit = robot.torque_limit.copy()
        self._force_limits = (INF,) * nc  # the bounds set above

    def _barrier_arrays(self, every: list[BarrierInstance]) -> None:
        """Row-wise arrays of the domain's barriers, so that a tick costs numpy calls per kind
        rather than per row: η (padded to relative degree 2), F, K_α (set at activation),
        margins; barriers of a kind with a `group` are evaluated together (`barriers.py`), the
        others one by one."""
        nb = len(self.barriers)
        self.names = [b.name for b in self.barriers]
        self.row_of = {name: i for i, name in enumerate(self.names)}  # for `BarrierReport`
        self.eta = np.zeros((nb, 2))
        self.F = np.zeros(nb)
        self.K = np.zeros((nb, 2))  # K_α of each row, refreshed when a barrier (re)activates
        self.margins = np.array([b.spec.margin for b in self.barriers], float)
        self.degree_one = np.array([b.barrier.relative_degree == 1 for b in self.barriers], bool)
        kinds: dict[type, list[int]] = {}
        for i, b in enumerate(self.barriers):
            if b.barrier.group is not None:
                kinds.setdefault(b.barrier.group, []).append(i)
        self.groups = []
        for group, rows in kinds.items():
            g = group([self.barriers[i].barrier for i in rows])
            self.groups.append((np.array(rows, int), g))
            if g.constant_G:
                self.G[rows] = g.G
        grouped = {i for rows in kinds.values() for i in rows}
        self.single_rows = [i for i in range(nb) if i not in grouped]
        mine = {id(b) for b in self.barriers}
        self.outside = [b for b in every if id(b) not in mine]  # inactive while this domain runs
        self.all_active = False  # every barrier of the domain active (reset on a domain switch)
        self.unarmed: list[int] = []  # rows of barriers that could not be activated yet (open)

    def relaxed_qp(self, robot: RobotModel):
        """The same problem with every barrier soft (the degraded problem): a hard barrier that
        cannot hold together with the balance constraints gives way by its slack, and the slacks
        name the barriers that bind."""
        if self._relaxed_qp is None:
            self._relaxed_qp = make_qp(
                self.formulation,
                robot.nv,
                robot.nu,
                self.n_lambda,
                len(self.bounds),
                len(self.barriers),
                robot.B,
                self.torque_limit,
                self.gamma,
                soft=[True] * len(self.barriers),
                active_set=self.active_set,
            )
        return self._relaxed_qp

    def set_torque_limit(self, limit: np.ndarray) -> None:
        """Per-tick torque bounds, for the nominal and the degraded problem alike."""
        self.torque_limit[:] = limit
        self.qp.set_torque_limit(limit)
        if self._relaxed_qp is not None:
            self._relaxed_qp.set_torque_limit(limit)

    def set_force_limits(self, limits: dict[str, float]) -> None:
        """Upper bounds on the contacts' normal forces (lower bound min(fz_min, fz_max))."""
        key = tuple(limits.get(c, INF) for c in self.contacts)
        if key == self._force_limits:  # the usual case: unchanged since the last tick
            return
        self._force_limits = key
        for k, c in enumerate(self.contacts):
            fmax = limits.get(c, INF)
            self.bounds[self.row_fz_max[k]] = fmax
            self.bounds[self.row_fz_min[k]] = -min(self.fz_min, fmax)

    def update(self, robot: RobotModel) -> None:
        """Contact Jacobians/drifts (eq. 3) and the ZMP rows (eqs. 8-10) at the current state; the
        contacts' arithmetic in C++ where built (`_contacts.cpp`), `_update_python` otherwise."""
        if self._contact_kinematics is None:
            return self._update_python(robot)
        placements = [robot.placement(fid) for fid in self.frame_ids]
        Rs = [m.rotation for m in placements]
        ps = [m.translation for m in placements]
        moved = self._contact_kinematics.update(
            [robot.frame_jacobian(fid, LOCAL) for fid in self.frame_ids],
            [robot.frame_drift(fid, LOCAL) for fid in self.frame_ids],
            Rs,
            ps,
            self.J,
            self.drift,
        )
        if moved:  # the same rebuild as `_update_python` (a sole moved by more than 1 mm or 1 mrad)
            self._rebuild_polygon(list(zip(Rs, ps)))
        self._loop_rows(robot)
        self._contact_kinematics.wrench_rows(
            self.origin, self.zmp_world_rows, self.wrench_map, self._zmp_rows
        )

    def _rebuild_polygon(self, poses) -> None:
        self.polygon = support_polygon(poses, self.soles)
        self.origin = np.mean([p for _, p in poses], axis=0)
        Z = zmp_rows(self.polygon, self.origin)
        self.zmp_world_rows = np.vstack([Z, np.repeat(Z[-1:], self.n_zmp - len(Z), axis=0)])  # fixed shape

    def _loop_rows(self, robot: RobotModel) -> None:
        for i, c in enumerate(self.constraints):  # closed chains and rigid joints, eq. (2)
            r0, r1 = self._chain_row0[i], self._chain_row0[i + 1]
            self.J[r0:r1], self.drift[r0:r1] = c.compute(robot.model, robot.data)

    def _update_python(self, robot: RobotModel) -> None:
        poses = []
        for k, fid in enumerate(self.frame_ids):
            self.J[6 * k : 6 * k + 6] = robot.frame_jacobian(fid, LOCAL)
            self.drift[6 * k : 6 * k + 6] = robot.frame_drift(fid, LOCAL)
            oMf = robot.placement(fid)
            poses.append((oMf.rotation, oMf.translation))
        # The support polygon is the real convex hull of all active soles; it and the ZMP rows on
        # the world wrench are rebuilt only when a sole moved by more than 1 mm (or 1 mrad).
        # (The sole positions and x axes as Python floats: fewer numpy calls than an array.)
        key = [x for R, p in poses for x in p.tolist() + R[:, 0].tolist()]
        if self._polygon_key is None or max(abs(a - b) for a, b in zip(key, self._polygon_key)) > 1e-3:
            self._polygon_key = key
            self._rebuild_polygon(poses)
        self._loop_rows(robot)
        world_wrench_map(poses, self.origin, out=self.wrench_map[:, : self.n_contact])
        np.matmul(self.zmp_world_rows, self.wrench_map, out=self._zmp_rows)


class WholeBodyController:
    """The paper's task-space inverse-dynamics controller (Section III-A).

    `control_dt` (s, the tick's duration) enables the integral action of the CoM and torso tasks
    whose description gains have `ki > 0` (`tasks.IntegralAction`); without it, pure PD (15)."""

    def __init__(
        self,
        desc: RobotDescription,
        robot: RobotModel | None = None,
        formulation: str = "reduced",
        barriers=(),
        control_dt: float | None = None,
        command_delay_s: float = 0.0,
        qp_active_set: bool = True,
    ):
        """`command_delay_s`: the time from the measured state to the command taking effect, which
        `compute` compensates by solving at the predicted state (`CommandDelayPredictor`).
        `qp_active_set`: solve each QP on the previous tick's active set first (`active_set.py`),
        ProxSuite only when that does not give the optimum; False: ProxSuite every tick."""
        self.desc = desc
        self.formulation = formulation
        self.qp_active_set = bool(qp_active_set)
        self.robot = robot or RobotModel(desc)
        self.barriers = [
            BarrierInstance(spec, b, spec.default_poles(), ecbf_gains(spec.default_poles()))
            for spec, b in build_barriers(barriers, self.robot)
        ]
        self.barrier_log: list[str] = []  # activation events (poles used, Theorem-1 adjustments)
        self.unarmed_since: dict[str, int] = {}  # barriers left open since that tick (`_unarmed`)
        self._ticks = 0
        g = desc.gains
        r = self.robot
        self.com_task = ComTask(g.com.kp, g.com.kd, g.com.weight)
        self.torso_task = EulerZYXTask(r.frame_id(desc.torso_frame), g.torso.kp, g.torso.kd, g.torso.weight)
        if control_dt is not None:  # integral action needs the tick's duration
            for task, gains in ((self.com_task, g.com), (self.torso_task, g.torso)):
                if gains.ki > 0:
                    task.integral = IntegralAction(3, gains.ki, gains.integral_limit, control_dt)
        self.arm_task = (
            JointTask(r, desc.arm_joints, g.arms.kp, g.arms.kd, g.arms.weight, "arms")
            if desc.arm_joints
            else None
        )
        self.waist_task = (
            JointTask(r, desc.waist_joints, g.waist.kp, g.waist.kd, g.waist.weight, "waist")
            if desc.waist_joints
            else None
        )
        posture_joints = [
            j for j in desc.actuated_joints if j not in desc.arm_joints and j not in desc.waist_joints
        ]
        self.posture_task = JointTask(
            r, posture_joints, g.posture.kp, g.posture.kd, g.posture.weight, "posture"
        )
        q0 = r.standing_configuration()
        self.posture_task.set_reference(q0[self.posture_task.q_idx])
        if self.arm_task:
            self.arm_task.set_reference(q0[self.arm_task.q_idx])
        if self.waist_task:
            self.waist_task.set_reference(q0[self.waist_task.q_idx])
        self.swing_tasks = {
            c.name: FramePoseTask(r.frame_id(c.name), g.swing_foot.kp, g.swing_foot.kd, g.swing_foot.weight)
            for c in desc.contacts
        }
        self.swing_joint_feedback = (
            SwingJointFeedback(r, g.swing_joints, control_dt, command_delay_s)
            if g.swing_joints is not None and control_dt is not None
            else None
        )
        self._domains: dict[tuple[str, ...], _Domain] = {}
        self.damping = desc.damping_gain
        self.failures = 0  # ticks that fell back to damping
        self.degraded_ticks = 0  # ticks solved only with the hard barriers relaxed
        self._neg_torque_limit = -r.torque_limit
        self._torque_tolerance = r.torque_limit * (1 + 1e-6) + 1e-6  # accepted |u| of a solution
        # always there: with no delay it passes the state through untouched, and it keeps the last
        # q̈ so that a delay learnt later (`set_command_delay`) predicts from the first tick on
        self.predictor = CommandDelayPredictor(r.model, command_delay_s)

    def set_command_delay(self, delay_s: float) -> None:
        """Compensate `delay_s` from now on (e.g. the delay the gateway measures): the state the
        prediction solves at (`CommandDelayPredictor`) and the swing joint loops' latency."""
        if not math.isfinite(delay_s) or delay_s < 0:
            raise ValueError(f"command delay must be a finite number of seconds >= 0, got {delay_s!r}")
        self.predictor.delay_s = float(delay_s)
        if self.swing_joint_feedback is not None:
            self.swing_joint_feedback.set_delay(float(delay_s))

    def domain(self, contacts: tuple[str, ...]) -> _Domain:
        d = self._domains.get(contacts)
        if d is None:
            for c in contacts:
                self.desc.contact(c)  # raises a clear KeyError for an unknown contact
            d = self._domains[contacts] = _Domain(
                self.robot, self.desc, contacts, self.formulation, self.barriers, self.qp_active_set
            )
        return d

    def safe_command(self, v: np.ndarray) -> np.ndarray:
        """Joint damping, the defined fallback when no valid QP solution exists."""
        r = self.robot
        return np.clip(-self.damping * v[r.actuated_v_index], -r.torque_limit, r.torque_limit)

    def active_tasks(self, refs: References) -> list[Task]:
        tasks: list[Task] = [self.com_task, self.torso_task, self.posture_task]
        if self.arm_task is not None:
            tasks.append(self.arm_task)
        if self.waist_task is not None:
            tasks.append(self.waist_task)
        tasks.extend(self.swing_tasks[f] for f in refs.swing_foot)
        return tasks

    def _fallback(self, v: np.ndarray, status: str, t0: float) -> ControlOutput:
        self.failures += 1
        if self.swing_joint_feedback is not None:
            self.swing_joint_feedback.reset()
        vv = np.where(np.isfinite(v), v, 0.0)
        nan = np.full(2, np.nan)
        return ControlOutput(
            torque=self.safe_command(vv),
            ok=False,
            status=status,
            fallback=True,
            qdd=np.zeros(self.robot.nv),
            wrenches=np.zeros(0),
            zmp=nan,
            iterations=0,
            dynamics_residual=float("inf"),
            timings_us={
                "model": 0.0,
                "assembly": 0.0,
                "solve": 0.0,
                "total": (time.perf_counter() - t0) * 1e6,
            },
            task_errors={},
        )

    def compute(self, q: np.ndarray, v: np.ndarray, refs: References) -> ControlOutput:
        """The command for the measured state (q, v): solved at the state it will take effect at
        when a command delay is configured (`prediction.py`), else at (q, v) itself."""
        out = self._compute(*self.predictor.predict(q, v), refs)
        self.predictor.executed(None if out.fallback else out.qdd)
        return out

    def _compute(self, q: np.ndarray, v: np.ndarray, refs: References) -> ControlOutput:
        t0 = time.perf_counter()
        r = self.robot
        if q.shape != (r.nq,) or v.shape != (r.nv,) or not (np.isfinite(q).all() and np.isfinite(v).all()):
            return self._fallback(v if v.shape == (r.nv,) else np.zeros(r.nv), "INVALID_STATE", t0)
        r.update(q, v)
        t1 = time.perf_counter()
        self.com_task.set_reference(refs.com.pos, refs.com.vel, refs.com.acc)
        self.com_task.axes = refs.com_axes
        self.torso_task.set_reference(refs.torso.pos, refs.torso.vel, refs.torso.acc)
        if refs.arms is not None and self.arm_task is not None:
            self.arm_task.set_reference(refs.arms.pos, refs.arms.vel, refs.arms.acc)
        for frame, (ref, rot) in refs.swing_foot.items():
            self.swing_tasks[frame].set_pose_reference(ref.pos, rot, ref.vel, ref.acc)
        tasks = self.active_tasks(refs)
        terms = [t.compute(r) for t in tasks]
        dom = self.domain(tuple(refs.contacts))
        dom.set_force_limits(refs.contact_force_max)
        if refs.torque_fraction != dom.torque_fraction:
            dom.torque_fraction = dict(refs.torque_fraction)
            limit = r.torque_limit.copy()
            for j, frac in refs.torque_fraction.items():
                if not 0.0 <= frac <= 1.0:
                    raise ValueError(f"torque_fraction of {j!r} must be in [0, 1], got {frac}")
                limit[self.desc.actuated_joints.index(j)] *= frac
            dom.set_torque_limit(limit)
        dom.update(r)
        self._update_barriers(dom)  # raises TheoremOneError only at the first tick (bad poles)
        t2 = time.perf_counter()
        sol: QPSolution = dom.qp.solve(
            r.M, r.h, dom.J, dom.drift, terms, dom.rows, dom.bounds, dom.G, dom.lower
        )
        ok, degraded, binding, status = self._valid(sol), "nominal", [], sol.status
        if dom.unarmed:
            status = f"{status}; unarmed: {', '.join(dom.names[i] for i in dom.unarmed)}"
        if not ok and dom.has_hard_barriers:
            # degrade, in order: the hard barriers' decay (bounded slack), never the dynamics,
            # contact, friction, CoP/ZMP or torque rows; the binding barriers are named
            soft = dom.relaxed_qp(r).solve(
                r.M, r.h, dom.J, dom.drift, terms, dom.rows, dom.bounds, dom.G, dom.lower
            )
            if soft.ok:
                binding = [
                    b.name
                    for i, b in enumerate(dom.barriers)
                    if b.spec.mode == "hard" and soft.slack[i] > 1e-6
                ]
            if self._valid(soft):
                status = f"{sol.status} -> barrier slack ({', '.join(binding) or 'none binding'})"
                sol, ok, degraded = soft, True, "barrier_slack"
                self.degraded_ticks += 1
            elif binding:
                status = f"{sol.status}; binding barriers: {', '.join(binding)}"
        if not ok:
            degraded = "damping"
        if ok:
            u = sol.u
            if self.swing_joint_feedback is not None:
                # joint loops around the QP's accelerations on the swing legs (joint_feedback.py)
                correction = self.swing_joint_feedback.torque(refs.swing_foot, q, v, sol.qdd)
                if correction is not None:
                    u = u + correction
            torque = np.minimum(np.maximum(u, self._neg_torque_limit), r.torque_limit)  # clip
            w = dom.wrench_map @ sol.lam
            zmp = zmp_from_wrench(w, dom.origin) if w[2] > 1e-6 else np.full(2, np.nan)
        else:
            self.failures += 1
            torque = self.safe_command(v)
            if self.swing_joint_feedback is not None:
                self.swing_joint_feedback.reset()  # targets start again from the measurement
            zmp = np.full(2, np.nan)
        timings = {
            "model": (t1 - t0) * 1e6,
            "assembly": (t2 - t1 + sol.assembly_s) * 1e6,
            "solve": sol.solve_s * 1e6,
            "total": (time.perf_counter() - t0) * 1e6,
        }
        errors = {t.name: t.error for t in tasks}  # fresh arrays every tick (see Task)
        diag = BarrierReport({}, [], [], [], [])
        if dom.barriers:
            Gq = dom.G @ sol.qdd
            margin = Gq - dom.lower if ok else np.full(len(dom.barriers), np.nan)  # (30): >= 0 when held
            if dom.unarmed:
                margin[dom.unarmed] = np.nan  # no row to hold
            hdot = np.where(dom.degree_one, dom.F + Gq, dom.eta[:, 1])
            diag = BarrierReport(
                dom.row_of, dom.eta[:, 0].tolist(), hdot.tolist(), margin.tolist(), sol.slack.tolist()
            )
        self._ticks += 1
        return ControlOutput(
            torque=torque,
            ok=ok,
            status=status,
            fallback=not ok,
            qdd=sol.qdd,
            wrenches=sol.lam,
            zmp=zmp,
            iterations=sol.iterations,
            dynamics_residual=sol.dynamics_residual,
            timings_us=timings,
            task_errors=errors,
            barriers=diag,
            binding=binding,
            degraded=degraded,
        )

    def _valid(self, sol: QPSolution) -> bool:
        """A solution the robot can be given: solved, dynamics satisfied, torques within limits."""
        return (
            sol.ok and sol.dynamics_residual < 1e-4 and bool((np.abs(sol.u) <= self._torque_tolerance).all())
        )

    def _update_barriers(self, dom: _Domain) -> None:
        """Evaluate the domain's barriers (kinds with a `group` together, the others one by one); check
        Theorem 1 for those becoming active (eq. 26); the rows of (30)."""
        r = self.robot
        for rows, group in dom.groups:
            eta, F, G = group.evaluate(r)
            dom.eta[rows] = eta
            dom.F[rows] = F
            if not group.constant_G:
                dom.G[rows] = G
        for i in dom.single_rows:
            b = dom.barriers[i].barrier
            if hasattr(b, "configure"):  # barriers whose frames follow the contact schedule
                b.configure(r.contact_frame_ids, dom.contacts)
            st = b.evaluate(r)
            dom.G[i] = st.G
            dom.F[i] = st.F
            dom.eta[i, : len(st.eta)] = st.eta
        if not dom.all_active:  # first tick in this domain: activate its barriers, the others off
            for b in dom.outside:
                b.active = False
            dom.unarmed = []
            for i, b in enumerate(dom.barriers):
                if not b.active:
                    degree = b.barrier.relative_degree
                    try:
                        self._activate(b, BarrierState(dom.eta[i, :degree].copy(), float(dom.F[i]), dom.G[i]))
                    except TheoremOneError as e:
                        if self._ticks == 0:
                            raise  # at the start: a configuration error (bad poles)
                        self._unarmed(b, e)
                        dom.unarmed.append(i)
                        continue
                    self._armed(b)
                dom.K[i] = 0.0
                dom.K[i, : len(b.gains)] = b.gains
            for other in self._domains.values():  # a domain with unarmed barriers retries each tick
                other.all_active = other is dom and not dom.unarmed
        # (30): G q̈ >= -K_α η - F, on h - margin (the controller's set is h >= margin)
        K = dom.K
        dom.lower[:] = -(K[:, 0] * dom.eta[:, 0] + K[:, 1] * dom.eta[:, 1]) - dom.F + K[:, 0] * dom.margins
        if dom.unarmed:
            dom.lower[dom.unarmed] = -INF  # open until the barrier can be certified (`_unarmed`)

    def _unarmed(self, b: BarrierInstance, e: TheoremOneError) -> None:
        """A barrier that becomes active (a domain switch) from a state Theorem 1 cannot certify
        (outside its set, or approaching its boundary faster than its poles allow) stays unarmed:
        its row is left open and it is armed at the first tick it can be certified (damping every
        such tick would drop a robot pushed into the band). The monitor still judges h >= 0."""
        if b.name not in self.unarmed_since:
            self.unarmed_since[b.name] = self._ticks
            self.barrier_log.append(f"tick {self._ticks}: unarmed: {e}")

    def _armed(self, b: BarrierInstance) -> None:
        since = self.unarmed_since.pop(b.name, None)
        if since is not None:
            self.barrier_log.append(
                f"tick {self._ticks}: barrier {b.name!r} armed ({self._ticks - since} ticks unarmed)"
            )

    def _activate(self, b: BarrierInstance, st: BarrierState) -> None:
        poles = b.spec.default_poles()
        eta = st.eta.copy()
        eta[0] -= b.spec.margin  # Theorem 1 on the set the controller keeps
        try:
            check_theorem1(b.name, eta, poles)
        except TheoremOneError:
            if not b.spec.auto_poles or eta[0] < 0:
                raise
            fixed = auto_poles(eta, poles)
            self.barrier_log.append(
                f"barrier {b.name!r}: poles {poles} -> {[round(p, 4) for p in fixed]} (Theorem 1, auto_poles)"
            )
            poles = fixed
        b.poles, b.gains, b.active = poles, ecbf_gains(poles), True
