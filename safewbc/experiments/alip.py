"""ALIP walking planner (paper IV-C, Gong & Grizzle's angular-momentum LIP, ref. [21]).

State about the stance contact point p (world-aligned axes), from the full model:
    x_c, y_c = CoM - p,     L = k_G + m (c - p) × ċ     (angular momentum about p)
Dynamics (H constant CoM height, ℓ = sqrt(g/H)):
    ẋ_c = L_y / (m H),  L̇_y = m g x_c;    ẏ_c = -L_x / (m H),  L̇_x = -m g y_c
One step ahead (t into a step of period T, remaining r = T - t):
    L̂_y(T⁻) = m H ℓ sinh(ℓ r) x_c + cosh(ℓ r) L_y    (same for L'_x = -L_x with y_c)
Foot placement relative to the CoM at touchdown, deadbeat on L at the end of the next step:
    u_x = (cosh(ℓT) L̂_y - L_y^des) / (m H ℓ sinh(ℓT)),  L_y^des = m H v_x ℓT sinh(ℓT) / (2 (cosh(ℓT) - 1))
    (L at the end of a step of the periodic orbit with mean speed v_x; ≈ 1.24 m H v_x for G1's T)
    u_y = (cosh(ℓT) L̂'_x - L'^des) / (m H ℓ sinh(ℓT)),  L'^des = ±½ m H W ℓ sinh(ℓT)/(1+cosh(ℓT)) + m H v_y
(all in the heading frame). Swing foot: eq. (35) with minimum-jerk blends (see `_swing_ref`).

The allowed region (`lateral_bounds`): the lateral distance w between the feet is clamped to
    w ∈ [w_lo, w_max],   w_lo = max(min_step_width, d + 0.01)  with the clearance barrier enforced
(d its clearance), so the planner never asks for a step the barrier forbids. When the deadbeat
w(r) needed at the end of this single support (remaining time r = (1 − x) T_ss + T_ds / 2, x the
phase) is outside it or out of the swing's reach, the single support is retimed
(`_adapt_step_time`):
    T_ss ← argmin_{T ∈ [min_step_period, max_step_period]} |w(r(T)) − w̄(T)|,
    w̄(T) = w(r(T)) clamped to [w_lo, w_max] ∩ [w_foot − v_s (1 − x) T, w_foot + v_s (1 − x) T]
(ties to the T closest to the current one): shorter, the CoM travels less before the new foot
takes over (the recovery the allowed region leaves after a push toward the stance leg); longer,
the swing has the time to reach where a late push sends it. While the placement asked for lies
more than `ankle_assist_margin` inside the inner bound, the single support also gets the ankle
strategy (`ankle_assist`, `_ankle_assist_com`): the passive stance ankle may use
`ankle_assist_fraction` of its limits to put the centre of pressure at the sole's outer edge,
which carries the capture point toward the swing side (ξ̇_y = ℓ (ξ_y − p_y)) and the demanded
placement back into the allowed region.

A push (`push_observer`): F̂, the horizontal force the measured contact forces do not explain
(`estimation.external_force`), shrunk by `push_force_threshold`, is held until touchdown in the
prediction: with F at the CoM, L̇ = m g (x_c + δ), δ = F / (m ℓ²), so (x_c + δ, L) follows the
unforced ALIP (`_predict`). A push late in a step then widens or retimes the step it is still
acting on instead of the one after it.

Phases: `start` (double support, CoM shifts toward the first stance foot) -> alternating single
support (`ss`) separated by short double-support `ds` windows in which the contact forces are
blended (the new stance foot loads while the old one unloads), so the QP never sees a force jump.
Touchdown is detected from the measured normal force of the swing foot (time-based fallback).
In double support the CoM follows the pendulum about a CoP ramping from the old pivot to the new
one (`_ds_com_reference`). The deadbeat law is exact for the ALIP only: integral action from step
to step on the measured speed and step width removes the constant bias G1's heavy legs leave
(`_correct_from_steps`).
"""

from __future__ import annotations

import math
from enum import StrEnum

import numpy as np
import pinocchio as pin

from ..control.references import GaitState
from ..control.rotations import cross
from ..estimation.external_force import ExternalForceObserver
from ..physics import GRAVITY as G
from ..physics import weight
from ..robot.model import RobotModel
from .base import References, RunConfig, ScenarioPlanner, TaskReference, smoothstep5


def _quintic_to_rest(p0, v0, goal, tau: float, T: float):
    """Quintic from (p0, v0, a = 0) at τ = 0 to rest at `goal` at τ = T (held after T):
    position, velocity, acceleration at τ."""
    if tau >= T:
        return goal.copy(), np.zeros_like(goal), np.zeros_like(goal)
    d, v = goal - p0, v0 * T  # in the normalised time x = τ / T
    c3, c4, c5 = 10 * d - 6 * v, -15 * d + 8 * v, 6 * d - 3 * v
    x = tau / T
    pos = p0 + v * x + c3 * x**3 + c4 * x**4 + c5 * x**5
    vel = (v + 3 * c3 * x**2 + 4 * c4 * x**3 + 5 * c5 * x**4) / T
    acc = (6 * c3 * x + 12 * c4 * x**2 + 20 * c5 * x**3) / T**2
    return pos, vel, acc


def _rz(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


class Phase(StrEnum):
    """Gait phase: the initial CoM shift, single support, the force-blending double support."""

    START = "start"
    SINGLE = "ss"
    DOUBLE = "ds"
    STAND = "stand"  # the end of a stop: both feet, the CoM brought to rest over their middle


class WalkPlanner(ScenarioPlanner):
    """Reactive: answers each measured state; takes velocity commands (`set_velocity`)."""

    accepts_velocity_commands = True

    def __init__(self, cfg: RunConfig, robot: RobotModel):  # a WalkConfig (walk, push)
        super().__init__(cfg, robot)
        self.left, self.right = robot.desc.contacts[0].name, robot.desc.contacts[1].name
        self.fid = {n: robot.frame_id(n) for n in (self.left, self.right)}
        # the ALIP pivot: with a passive ankle the centre of pressure lies under the ankle joint,
        # so the contact point is the ankle link's origin projected on the sole plane
        self.pivot_fid = {c.name: robot.frame_id(c.parent_link) for c in robot.desc.contacts[:2]}
        self.sole_offset = np.array(robot.desc.contacts[0].offset[:2])  # sole origin - pivot, foot frame
        regions = {c.name: c.cop_region for c in robot.desc.contacts[:2]}  # where the QP's CoP may go
        self.cop_half_width = {n: min(-s.y_min, s.y_max) for n, s in regions.items()}
        self.m = robot.mass
        self.H = cfg.com_height
        self.ell = math.sqrt(G / self.H)
        self.weight = weight(self.m)
        self.vel_cmd = np.array([cfg.vx, cfg.vy, cfg.yaw_rate])
        self.yaw = 0.0
        self.phase = Phase.START
        self.stance = self.right if cfg.first_stance == "right" else self.left
        self.phase_t0 = 0.0
        self.x, self.step_T = 0.0, cfg.step_period
        self._x_anchor = (0.0, 0.0)
        self.swing_start = np.zeros(3)
        self.target = np.zeros(3)
        self.stance_pos = np.zeros(3)
        self.ground_z = float(self.support_center[2])
        self.com_start = self.com0.copy()
        self.last_t = 0.0
        self._dt = 0.0
        self.touchdowns: list[tuple[float, str, str]] = []  # (t, foot, "contact"|"time")
        self.path_y = None  # lateral position of the commanded path (heading frame)
        self._schedule = sorted(cfg.velocity_changes, key=lambda c: c.t)
        # step-to-step integral action (see `_correct_from_steps`)
        self.bias_vx = self.bias_vy = self.bias_width = 0.0
        self._integral_hold = 0  # touchdowns to wait before integrating again (after a new command)
        self._touchdown_com: list[tuple[float, np.ndarray]] = []
        self.stopping = False  # `stop_walking`: the next touchdown ends in STAND
        self._stop_anchor = np.zeros(2)  # a stop's target stays within reach of this (`_target_rel`)
        self.previous_stance = self.swing()
        self.swing_z0 = 0.0  # height of the swing foot above the ground when its swing began
        self._stand_from = (np.zeros(3), np.zeros(3))  # CoM position, velocity when STAND began
        self.crossing_demand = False  # the placement asked for now lies inside the bound (+ margin)
        self.push_observer = ExternalForceObserver(self.m, cfg.push_observer_tau)
        self.push_estimate = np.zeros(3)  # F̂_ext (world) this tick, shrunk by `push_force_threshold`
        self._push_delta = (0.0, 0.0)  # its pendulum shift δ (heading x, y), set once a tick

    # --- commands --------------------------------------------------------------------------
    def set_velocity(self, vx: float, vy: float, yaw_rate: float) -> str | None:
        """Apply a velocity command; returns None, or the reason it was rejected (the last valid
        command stays in force)."""
        cfg = self.cfg
        for name, val, lim in (
            ("vx", vx, cfg.max_vx),
            ("vy", vy, cfg.max_vy),
            ("yaw_rate", yaw_rate, cfg.max_yaw_rate),
        ):
            if not math.isfinite(val):
                return f"{name} is not finite"
            if abs(val) > lim:
                return f"|{name}| = {abs(val):g} exceeds the limit {lim:g}"
        new = np.array([vx, vy, yaw_rate], float)
        if not np.array_equal(new, self.vel_cmd):
            # the speed integrators start again: their error during the transition to the new
            # speed is not model error (it would wind up and overshoot)
            self.bias_vx = self.bias_vy = 0.0
            self._integral_hold = 3
        self.vel_cmd = new
        return None

    # --- stopping ----------------------------------------------------------------------------
    def stop_walking(self) -> None:
        """Come to a stand: the step in progress ends with a placement for the stand
        (`_stop_placement`, within reach of its current target), and its touchdown begins STAND
        (both feet; the CoM brought to rest over the middle of the pivots) instead of the next
        single support. The speed integrators are cleared (they correct a walking speed)."""
        self.stopping = True
        self.vel_cmd = np.zeros(3)
        self.bias_vx = self.bias_vy = 0.0
        self._schedule = []
        self._stop_anchor = self._rel_of(self.target)

    def gait_state(self) -> GaitState:
        return GaitState(
            str(self.phase),
            self.stance,
            self.previous_stance,
            self.phase_t0,
            self.x,
            self.step_T,
            tuple(self._x_anchor),
            self.swing_start.tolist(),
            self.target.tolist(),
            self.stance_pos.tolist(),
            self.ground_z,
            self.yaw,
        )

    def take_over(self, t: float, q, v, wrenches, gait: GaitState | None = None) -> None:
        """Start this planner in the middle of someone else's gait and stop (the gateway's balance
        stop, when the planner or the wbc that walked the robot is gone).

        With `gait` (the other planner's last `gait_state`), its step is finished: same stance,
        timing and target, the target then free to move toward the stop placement only as far
        as the swing can still reach. Without it, the state decides: a foot carrying more than
        `touchdown_force_ratio` of the weight is a stance foot; one: a new single support on it
        whose swing starts where the other foot is (in the air: `swing_z0` above the ground),
        with the single-support time `_stop_step_time` picks; both (or none): STAND at once."""
        r = self.robot
        r.update(np.asarray(q), np.asarray(v))
        self.last_t = t
        if gait is not None and gait.phase in (Phase.SINGLE, Phase.DOUBLE):
            self.phase, self.stance, self.previous_stance = (
                Phase(gait.phase),
                gait.stance,
                gait.previous_stance,
            )
            self.phase_t0, self.x, self.step_T = gait.phase_t0, gait.x, gait.step_T
            self._x_anchor = tuple(gait.x_anchor)
            self.swing_start, self.target = np.array(gait.swing_start), np.array(gait.target)
            self.stance_pos, self.ground_z, self.yaw = np.array(gait.stance_pos), gait.ground_z, gait.yaw
            self.stop_walking()
            if self.phase == Phase.DOUBLE:
                self._begin_stand(gait.phase_t0)
            return
        base_R = r.placement(r.frame_id(r.desc.base_link)).rotation
        self.yaw = float(math.atan2(base_R[1, 0], base_R[0, 0]))
        loaded = [n for n in self.fid if float(wrenches[n][2]) > self.cfg.touchdown_force_ratio * self.weight]
        if len(loaded) == 1:
            self.stance = loaded[0]
            self._begin_ss(t)
            self.swing_z0 = max(0.0, float(self.swing_start[2]) - self.ground_z)
            self.stop_walking()
            self._alip = self.alip_state(self.stance_pos)
            self.step_T = self._stop_step_time()
        else:  # both feet (or, in the air, none: STAND asks for both and the QP does what it can)
            self.stop_walking()
            self.previous_stance = self.stance
            self._begin_stand(t)

    def _rel_of(self, sole_world: np.ndarray) -> np.ndarray:
        """A sole position (world) as a pivot placement relative to the stance pivot (heading)."""
        rel = _rz(self.yaw).T @ (np.asarray(sole_world) - self.stance_pos)
        return rel[:2] - self.sole_offset

    def _stop_placement(self, remaining: float) -> tuple[np.ndarray, float]:
        """Placement that ends a gait (capture point): with ξ = c + ċ/ℓ the ALIP's capture point
        about the stance pivot, ξ(r) = x(r) + L(r) / (m H ℓ) at touchdown (r from now), the new
        pivot goes to u = 2 ξ(r), so that ξ lies midway between the feet: in the double support
        that follows, the CoM can come to rest over the middle of the two feet (`_stand_refs`)."""
        xc, yc, Ly, Lx = self._alip
        mHl = self.m * self.H * self.ell
        dx, dy = self._push_shift()
        x_end, Ly_end = self._predict(xc, Ly, remaining, dx)
        y_end, Lx_end = self._predict(yc, Lx, remaining, dy)
        xi = np.array([x_end + Ly_end / mHl, y_end + Lx_end / mHl])
        return 2.0 * xi, self.side(self.swing())

    def _stop_step_time(self) -> float:
        """The single-support time of a take-over step: the T in [0.1 s, step_period] whose
        reachable target u(T) (`_target_rel`) leaves the capture point at touchdown closest to the
        middle of the two feet, |ξ(T) - u(T) / 2| (ξ grows as e^{ℓT}: a take-over late in someone
        else's step lands at once near where the foot is, one early in it can wait)."""
        best, best_cost = self.cfg.step_period, math.inf
        for T in np.arange(self.cfg.step_period, self.cfg.min_step_period - 1e-9, -0.02):
            self.step_T = float(T)
            r = self.remaining(self.step_T)
            xi = self._stop_placement(r)[0] / 2.0
            cost = float(np.linalg.norm(xi - self._target_rel(r) / 2.0))
            if cost < best_cost - 1e-4:
                best, best_cost = self.step_T, cost
        return best

    def _begin_stand(self, t: float) -> None:
        self.phase, self.phase_t0 = Phase.STAND, t
        self._stand_from = (self.robot.com().copy(), self.robot.com_velocity().copy())

    def _stand_refs(self, t: float, torso: TaskReference, com_z: float) -> References:
        """STAND: the loads blend onto the new stance foot over `ds_period` (as in double support),
        and the CoM moves from where it was at touchdown, with its velocity, to rest over the
        middle of the two pivots in `stand_s` (a quintic with matched start velocity)."""
        cfg = self.cfg
        tau = t - self.phase_t0
        c0, cd0 = self._stand_from
        goal = 0.5 * (self.pivot(self.left) + self.pivot(self.right))
        goal[2] = com_z
        pos, vel, acc = _quintic_to_rest(c0, cd0, goal, tau, cfg.stand_s)
        pos[2], vel[2], acc[2] = com_z, 0.0, 0.0
        limits = {}
        if cfg.ds_period > 0 and tau < cfg.ds_period and self.previous_stance != self.stance:
            a = min(1.0, (tau + 1.0 / cfg.control_hz) / cfg.ds_period)
            limits = {
                self.stance: max(a, 0.05) * 2 * self.weight,
                self.previous_stance: max(1 - a, 0.0) * 2 * self.weight,
            }
        return References(
            contacts=(self.left, self.right),
            com=TaskReference(pos, vel, acc),
            torso=torso,
            arms=self.arms_reference(t),
            contact_force_max=limits,
        )

    def pivot(self, foot: str) -> np.ndarray:
        """ALIP contact point of a foot: its ankle origin projected on the sole plane."""
        p = self.robot.placement(self.pivot_fid[foot]).translation.copy()
        p[2] = self.robot.placement(self.fid[foot]).translation[2]
        return p

    def swing(self) -> str:
        return self.left if self.stance == self.right else self.right

    def side(self, foot: str) -> float:
        """+1 for the left foot, -1 for the right one (lateral direction of the foot)."""
        return 1.0 if foot == self.left else -1.0

    # --- ALIP ------------------------------------------------------------------------------
    def alip_state(self, stance_p: np.ndarray):
        """(x_c, y_c, L_y, L'_x) about the stance point in the heading frame, from the full model."""
        r = self.robot
        pin.computeCentroidalMomentum(r.model, r.data, r.q, r.v)
        c, cd = r.com(), r.com_velocity()
        k = r.data.hg.angular
        L = k + self.m * cross(c - stance_p, cd)
        R = _rz(self.yaw).T
        rel, Lh = R @ (c - stance_p), R @ L
        return rel[0], rel[1], Lh[1], -Lh[0]

    def lateral_correction(self) -> float:
        """Lateral velocity added to the command to steer the CoM back to the commanded path
        (the deadbeat law regulates momentum, not position, so asymmetries would drift)."""
        c = _rz(self.yaw).T @ self.robot.com()
        if self.path_y is None:
            self.path_y = c[1]
        self.path_y += self.vel_cmd[1] * self._dt
        return float(np.clip(-self.cfg.drift_gain * (c[1] - self.path_y), -0.1, 0.1))

    def _predict(self, x, L, remaining, shift: float = 0.0):
        """ALIP state `remaining` s ahead. With a constant horizontal force F at the CoM (a push,
        `push_estimate`) L̇ = m g (x + δ), δ = F H / (m g) = F / (m ℓ²): (x + δ, L) follows the
        unforced ALIP (`shift` = δ)."""
        a = self.ell * remaining
        mHl = self.m * self.H * self.ell
        x = x + shift
        return math.cosh(a) * x + math.sinh(a) / mHl * L - shift, mHl * math.sinh(a) * x + math.cosh(a) * L

    def _observe_push(self, t: float, wrenches) -> None:
        """This tick's push estimate (`ExternalForceObserver`, from the measured contact forces)
        with its horizontal magnitude shrunk by `push_force_threshold` (F (1 − F_th/|F|), zero
        below): the placements then predict the ALIP with it held until touchdown (`_push_shift`).
        Shrunk rather than cut, the estimate enters and leaves continuously: a cut made the step
        time jump back at 85 % of a step when a 30 N push ended, and the foot slipped at landing."""
        cfg = self.cfg
        self.push_estimate = np.zeros(3)
        self._push_delta = (0.0, 0.0)
        if not cfg.push_observer or wrenches is None:
            return
        total = np.sum([np.asarray(w, dtype=float)[:3] for w in wrenches.values()], axis=0)
        f = self.push_observer.update(t, self.robot.com_velocity(), total)
        size = float(np.linalg.norm(f[:2]))
        if size > cfg.push_force_threshold:  # shrunk by the threshold: no step when it is crossed
            self.push_estimate = f * (1.0 - cfg.push_force_threshold / size)
            heading = _rz(self.yaw).T @ self.push_estimate
            k = 1.0 / (self.m * self.ell**2)
            self._push_delta = (float(heading[0]) * k, float(heading[1]) * k)

    def _push_shift(self) -> tuple[float, float]:
        """δ = F / (m ℓ²) of the push estimate (heading frame, x and y): the pendulum's equilibrium
        moved by the push (`_predict`). Computed once a tick in `_observe_push`: every candidate
        step time of `_adapt_step_time` predicts with it."""
        return self._push_delta

    def lateral_bounds(self) -> tuple[float, float]:
        """The lateral distances between the feet the planner may ask for: the kinematic range,
        with the inner bound raised to the swing-clearance barrier's d (+1 cm) when the barrier is
        enforced (`plan_in_safe_set`): the planner never asks for a step the barrier forbids."""
        cfg = self.cfg
        lo = cfg.min_step_width
        if cfg.plan_in_safe_set and cfg.clearance_barrier:
            lo = max(lo, cfg.clearance + 0.01)
        return lo, cfg.max_step_width

    def remaining(self, step_T: float | None = None) -> float:
        """Time until the centre of pressure reaches the new foot (the middle of the double
        support) if this single support lasts `step_T` (default: as currently planned)."""
        T = self.step_T if step_T is None else step_T
        return max(0.0, (1.0 - self.x) * T + 0.5 * self.cfg.ds_period)

    def foot_target(self, t: float) -> np.ndarray:
        """The swing foot's touchdown point (world, sole frame), clamped to the allowed region."""
        rel = self._target_rel(self.remaining())
        pivot = self.stance_pos + _rz(self.yaw) @ np.array([rel[0], rel[1], 0.0])
        world = pivot + _rz(self.yaw) @ np.array([*self.sole_offset, 0.0])  # the swing task's frame: the sole
        world[2] = self.ground_z
        return world

    def _target_rel(self, remaining: float) -> np.ndarray:
        """The new pivot relative to the stance pivot (heading frame): the placement clamped to the
        step-length and width bounds; in a stop also to the swing's reach, |u - u_0| <= v_s T
        (u_0 where the swing began, v_s = `stop_swing_speed`): a take-over late in a step puts
        the foot down near where it is instead of throwing it across."""
        rel, sign = self._placement(remaining)
        lo, hi = self.lateral_bounds()
        rel[0] = float(np.clip(rel[0], -self.cfg.max_step_length, self.cfg.max_step_length))
        rel[1] = sign * float(np.clip(sign * rel[1], lo, hi))
        if self.stopping:
            d = rel - self._stop_anchor
            reach = self.cfg.stop_swing_speed * max(0.0, 1.0 - self.x) * self.step_T
            if (n := float(np.linalg.norm(d))) > reach:
                rel = self._stop_anchor + d * (reach / n)
                rel[1] = sign * max(sign * rel[1], lo)  # never into the clearance band
        return rel

    def _adapt_step_time(self) -> None:
        """Step timing when the placement the ALIP needs cannot be had (after a push, or because
        the clearance barrier takes away the crossing step). A single support of time T ends in
        r(T) = (1 − x) T + T_ds / 2; the deadbeat demand is w(T) (`_placement`), the achievable
        placement w̄(T) the demand clamped to the allowed region [w_lo, w_max] and to the swing's
        reach from where the swing foot is, |w̄ − w_foot| ≤ v_s (1 − x) T (v_s =
        `max_swing_speed`). The chosen T minimises the shortfall |w(T) − w̄(T)| (the error the
        next step starts with) over [min_step_period, max_step_period], ties to the T closest to
        the current one. Shorter: the CoM travels less before the new foot takes over (the
        recovery after a push toward the stance leg); longer: the foot has the time to get where
        a late push sends it. Shortening only in the first 60 % of the step, lengthening until 90 %,
        so the swing never has to be undone."""
        cfg = self.cfg
        if self.x > 0.9 or self.stopping:
            return
        lo, hi = self.lateral_bounds()
        foot = self._rel_of(self.robot.placement(self.fid[self.swing()]).translation)

        def shortfall(T: float, placement=None) -> float:
            rel, sign = placement or self._placement(self.remaining(T))
            lateral, at = sign * rel[1], sign * foot[1]
            reach = cfg.max_swing_speed * max(0.0, 1.0 - self.x) * T
            ok_lo, ok_hi = max(lo, at - reach), min(hi, at + reach)
            if ok_lo > ok_hi:  # out of the region and out of reach of it: the nearest bound
                ok_lo = ok_hi = lo if at < lo else hi
            return max(ok_lo - lateral, lateral - ok_hi, 0.0)

        current = self._placement(self.remaining())
        # a step the allowed region forbids, by more than the margin: the ankle strategy's cue
        self.crossing_demand = bool(current[1] * current[0][1] < lo - cfg.ankle_assist_margin)
        now = shortfall(self.step_T, current)
        if now == 0.0:
            return
        shortest = cfg.min_step_period if self.x <= 0.6 else self.step_T
        candidates = np.arange(shortest, cfg.longest_step_period + 1e-9, 0.02)
        if len(candidates) == 0:
            return
        costs = np.array([shortfall(float(T)) for T in candidates])
        best = costs.min()
        if best >= now - 1e-4:
            return
        near = candidates[costs <= best + 1e-4]
        self.step_T = float(near[np.argmin(np.abs(near - self.step_T))])
        self._x_anchor = (self.x, self.last_t)

    def _placement(self, remaining: float) -> tuple[np.ndarray, float]:
        """Deadbeat placement (x, y) of the swing pivot relative to the stance pivot (heading
        frame), unclamped, for a single support ending in `remaining` s; and the swing side.
        A stop (`stop_walking`) places for the stand instead (`_stop_placement`)."""
        if self.stopping:
            return self._stop_placement(remaining)
        cfg = self.cfg
        # a step lasts the single support plus the force-blending double support (the CoM keeps
        # moving about the old contact meanwhile): T_step = T + T_ds; the next one is nominal
        T = cfg.step_period + cfg.ds_period
        xc, yc, Ly, Lx = self._alip  # this tick's ALIP state (set in `references`)
        dx, dy = self._push_shift()  # a push held until touchdown (0 without one)
        x_end, Ly_end = self._predict(xc, Ly, remaining, dx)
        y_end, Lx_end = self._predict(yc, Lx, remaining, dy)
        mH, mHl = self.m * self.H, self.m * self.H * self.ell
        cT, sT = math.cosh(self.ell * T), math.sinh(self.ell * T)
        vx, vy, _ = self.vel_cmd
        vx = vx + self.bias_vx
        vy = vy + self.bias_vy + self.lateral_correction()
        width = cfg.step_width + self.bias_width
        # desired L_y at the end of the next step for the periodic orbit of mean speed v_x:
        # steps of length v_x T from -s/2 to +s/2 give L = m H v_x ℓT sinh(ℓT) / (2 (cosh(ℓT) - 1))
        Ly_des = mH * vx * self.ell * T * sT / (2.0 * (cT - 1.0))
        ux = (cT * Ly_end - Ly_des) / (mHl * sT)
        # at the end of the next step the new stance foot is the current swing foot
        sign = self.side(self.swing())  # left stance next: CoM ends moving right (L' < 0)
        Lp_des = -sign * 0.5 * mH * width * self.ell * sT / (1 + cT) + mH * vy
        uy = (cT * Lx_end - Lp_des) / (mHl * sT)
        return np.array([x_end + ux, y_end + uy]), sign

    # --- references ------------------------------------------------------------------------
    def references(self, t: float, q=None, v=None, wrenches=None) -> References:
        """References for time t from the measured state (q, v, contact wrenches)."""
        cfg = self.cfg
        r = self.robot
        if q is None:
            raise ValueError("the walking planner needs the measured state")
        r.update(np.asarray(q), np.asarray(v))
        dt = max(0.0, t - self.last_t)
        self._dt = dt
        self.last_t = t
        while self._schedule and self._schedule[0].t <= t:
            c = self._schedule.pop(0)
            self.set_velocity(c.vx, c.vy, c.yaw_rate)
        if self.phase != Phase.START:
            self.yaw += self.vel_cmd[2] * dt
        loads = {
            n: (float(wrenches[n][2]) if wrenches is not None and n in wrenches else None) for n in self.fid
        }
        self._observe_push(t, wrenches)
        self._advance(t, loads)
        R_heading = _rz(self.yaw)
        torso = TaskReference(
            np.array([self.yaw, 0.0, 0.0]),
            np.array([self.vel_cmd[2] if self.phase != Phase.START else 0.0, 0, 0]),
            np.zeros(3),
        )
        com_z = self.ground_z + self.H
        if self.phase == Phase.START:
            return self._start_refs(t, torso, com_z)
        if self.phase == Phase.STAND:
            return self._stand_refs(t, torso, com_z)
        contacts = (self.stance,) if self.phase == Phase.SINGLE else (self.left, self.right)
        limits = {}
        swing_refs = {}
        com = TaskReference(np.array([0.0, 0.0, com_z]), np.zeros(3), np.zeros(3))
        com_axes = (False, False, True)
        if self.phase == Phase.DOUBLE:
            # the blend reaches 1 on the last double-support tick, so the old foot is already
            # unloaded (in the QP) when single support drops its contact: no torque step
            a = min(1.0, (t - self.phase_t0 + 1.0 / cfg.control_hz) / cfg.ds_period)
            limits = {
                self.stance: max(a, 0.05) * 2 * self.weight,
                self.previous_stance: max(1 - a, 0.0) * 2 * self.weight,
            }
            com, com_axes = self._ds_com_reference(a, com_z), (True, True, True)
        else:
            self._alip = self.alip_state(self.stance_pos)  # once per tick, for every placement below
            self._adapt_step_time()
            self.target = self.foot_target(t)
            swing_refs[self.swing()] = (self._swing_ref(self.x, self.step_T), R_heading)
        fraction = {}
        if self.phase == Phase.SINGLE:
            # passive stance ankle (zero torque, the paper's ALIP), or active: the CoP rows of the
            # stance sole plus a bounded share of the ankle's motor limits
            side = "left" if self.stance == self.left else "right"
            share = 0.0 if cfg.passive_ankle else cfg.active_ankle_torque_fraction
            if cfg.passive_ankle and cfg.ankle_assist and self.crossing_demand:
                share = cfg.ankle_assist_fraction
                com, com_axes = self._ankle_assist_com(com_z), (True, True, True)
            fraction = {
                j: share for j in self.robot.desc.actuated_joints if j.startswith(side) and "ankle" in j
            }
        return References(
            contacts=contacts,
            com=com,
            torso=torso,
            arms=self.arms_reference(t),
            swing_foot=swing_refs,
            com_axes=com_axes,
            contact_force_max=limits,
            torque_fraction=fraction,
        )

    def _ds_com_reference(self, a: float, com_z: float) -> TaskReference:
        """Double support: the centre of pressure moves with the load from the old pivot to the
        new one, p(a) = (1-a) p_old + a p_new, and the CoM follows the pendulum about it,
        c̈_xy = ℓ² (c_xy - p(a)) (feed-forward only: the reference is the measured CoM), so the
        momentum carried through the transfer is the one the foot placement planned with.
        Left free, the QP lets the posture task choose the centre of pressure (the new toe)."""
        r = self.robot
        c, cd = r.com(), r.com_velocity()
        p = (1 - a) * self.stance_pos + a * self.pivot(self.stance)
        acc = np.zeros(3)
        acc[:2] = self.ell**2 * (c[:2] - p[:2])
        return TaskReference(np.array([c[0], c[1], com_z]), np.array([cd[0], cd[1], 0.0]), acc)

    def _ankle_assist_com(self, com_z: float) -> TaskReference:
        """Ankle strategy while the placement the ALIP asks for lies inside the inner bound (the
        capture point ξ = c + ċ/ℓ too far toward the stance side for a step the barrier allows):
        the centre of pressure goes to the stance sole's outer edge (away from the swing side s),
        p_y = −s h (h: 90 % of the half-width of the sole's `cop_region`), so that
        ξ̇_y = ℓ (ξ_y − p_y) carries ξ toward the swing side as fast as the sole allows, and the
        CoM follows the pendulum about it, c̈ = ℓ² (c − p) (feed-forward only, as in double
        support); forward, p_x stays at the pivot (the passive ALIP)."""
        r = self.robot
        R = _rz(self.yaw)
        c, cd = r.com(), r.com_velocity()
        rel = R.T @ (c - self.stance_pos)
        p_y = -self.side(self.swing()) * 0.9 * self.cop_half_width[self.stance]
        acc = R @ np.array([self.ell**2 * rel[0], self.ell**2 * (rel[1] - p_y), 0.0])
        return TaskReference(np.array([c[0], c[1], com_z]), np.array([cd[0], cd[1], 0.0]), acc)

    def _start_refs(self, t: float, torso: TaskReference, com_z: float) -> References:
        """Double support: CoM to the walking height and part-way over the first stance foot."""
        cfg = self.cfg
        T = cfg.start_shift_s
        s, ds, dds = smoothstep5(t / T) if T > 0 else (1.0, 0.0, 0.0)
        r_st = self.pivot(self.stance)
        x_pivots = 0.5 * (self.pivot(self.left)[0] + self.pivot(self.right)[0])
        goal = np.array(
            [x_pivots, self.support_center[1] + cfg.start_shift * (r_st[1] - self.support_center[1]), com_z]
        )
        d = goal - self.com_start
        com = TaskReference(self.com_start + s * d, ds / T * d, dds / T**2 * d)
        limits = {}
        t_blend = T - cfg.ds_period
        if cfg.ds_period > 0 and t >= t_blend:  # unload the first swing foot before it lifts off
            a = min(1.0, (t - t_blend + 1.0 / cfg.control_hz) / cfg.ds_period)
            limits = {self.swing(): (1 - a) * 2 * self.weight}
        return References(
            contacts=(self.left, self.right),
            com=com,
            torso=torso,
            arms=self.arms_reference(t),
            contact_force_max=limits,
        )

    def _swing_ref(self, phase: float, T: float) -> TaskReference:
        """Eq. (35): p = p(τ0) + s (u - p(τ0)) horizontally toward the moving target u, a height bump
        vertically, reaching the ground at T with a small downward speed (so touchdown happens on
        time, as the foot placement assumes) and continuing down past T until contact.

        The paper's s = 1 - e^{-5τ/T} and 0.08 sin(2πτ/T) start with a velocity step (ṡ(0) = 5/T)
        and an acceleration step: on G1 (a 0.2 m swing in T = 0.4 s) that is a 2.5 m/s step at
        lift-off, 60-80 N m torque jumps at the hips and a pelvis spun up to 5 rad/s. We keep the
        form of (35) with blends that start and end at rest with zero acceleration:
        s = smoothstep5(τ/T) (minimum jerk) and z = 64 a x³(1-x)³, x = τ/T (apex a at T/2).
        `phase` is x, integrated as dx/dt = 1/T so that a shortened step (`_adapt_step_time`)
        stays continuous; T is the current single-support time."""
        cfg = self.cfg
        tau = phase * T
        x = min(phase, 1.0)
        s, sd, sdd = smoothstep5(x)
        sd, sdd = sd / T, sdd / T**2
        p0, u = self.swing_start, self.target
        pos = p0 + s * (u - p0)
        vel = sd * (u - p0)
        acc = sdd * (u - p0)
        vt = cfg.touchdown_speed
        if tau < T:  # bump plus a term that reaches the ground at T moving down at `touchdown_speed`
            a = cfg.swing_apex
            b, bd, bdd = (
                x**3 * (1 - x) ** 3,
                3 * x**2 * (1 - x) ** 2 * (1 - 2 * x),
                6 * x * (1 - x) * (1 - 5 * x + 5 * x * x),
            )
            g, gd, gdd = x**4 - x**3, 4 * x**3 - 3 * x**2, 12 * x**2 - 6 * x  # g(1) = 0, g'(1) = 1
            z0 = self.swing_z0  # a swing that starts in the air descends from there: z0 (1 - s)
            z = 64 * a * b - vt * T * g + z0 * (1 - s)
            zd = (64 * a * bd - vt * T * gd) / T - z0 * sd
            zdd = (64 * a * bdd - vt * T * gdd) / T**2 - z0 * sdd
        else:  # late touchdown: keep going down at the same speed until contact
            z, zd, zdd = -vt * (tau - T), -vt, 0.0
        pos[2], vel[2], acc[2] = self.ground_z + z, zd, zdd
        return TaskReference(pos, vel, acc)

    def _landed_lightly(self, foot: str, load: float) -> bool:
        """A light landing: the sole at the ground (within `touchdown_height`, by the measured
        state's kinematics) carrying `touchdown_light_ratio` of the weight. It counts once the
        step's time is up (x ≥ 1): a foot set down where the plan put it while the stance leg still
        carries the robot may stay below `touchdown_force_ratio` for tens of ms (seen with a force
        estimate on a hardware gateway), and the swing reference would keep pushing it down. The
        height rules out a force estimate's error while the foot is in the air."""
        height = float(self.robot.placement(self.fid[foot]).translation[2]) - self.ground_z
        return height < self.cfg.touchdown_height and load > self.cfg.touchdown_light_ratio * self.weight

    def _advance(self, t: float, loads: dict) -> None:
        cfg = self.cfg
        if self.phase == Phase.START:
            if t >= cfg.start_shift_s:
                self._begin_ss(t)
            return
        if self.phase == Phase.DOUBLE:
            if t - self.phase_t0 >= cfg.ds_period:
                self._begin_ss(t)
            return
        if self.phase == Phase.STAND:
            return
        # progress x through the single support: dx/dt = 1/step_T, anchored where step_T changed
        self.x = self._x_anchor[0] + (t - self._x_anchor[1]) / self.step_T
        sw = self.swing()
        load = loads.get(sw)
        by_contact = load is not None and (
            (self.x > 0.5 and load > cfg.touchdown_force_ratio * self.weight)
            or (self.x >= 1.0 and self._landed_lightly(sw, load))
        )
        by_time = (self.x - 1.0) * self.step_T > cfg.touchdown_timeout
        if by_contact or by_time:
            self._correct_from_steps(t, sw)
            self.touchdowns.append((t, sw, "contact" if by_contact else "time"))
            self.previous_stance = self.stance
            self.stance = sw
            if self.stopping:
                self._begin_stand(t)
            else:
                self.phase, self.phase_t0 = Phase.DOUBLE, t

    def _correct_from_steps(self, t: float, landed: str) -> None:
        """Integral action from step to step on what the robot actually did: the mean CoM velocity
        over the last two steps (one gait cycle, so the lateral sway cancels) and the lateral
        distance between the feet at touchdown. The deadbeat law is exact for the ALIP, not for
        G1: the legs' own angular momentum about the CoM (≈ 1 N m s) biases every step the same
        way, which would otherwise leave a constant speed and width error (measured: 0.16 m/s
        and 0.31 m for commands 0.2 m/s and 0.22 m). Gains are per step; outputs are bounded."""
        cfg = self.cfg
        R = _rz(self.yaw).T
        self._touchdown_com.append(
            (t, self.robot.com().copy())
        )  # world: the heading turns between touchdowns
        self._touchdown_com = self._touchdown_com[-3:]
        width = abs((R @ (self.pivot(landed) - self.stance_pos))[1])
        k = cfg.step_integral_gain
        self.bias_width = float(np.clip(self.bias_width + k * (cfg.step_width - width), -0.1, 0.1))
        if self._integral_hold > 0:
            self._integral_hold -= 1
        elif len(self._touchdown_com) == 3 and self.phase_t0 > cfg.start_shift_s:
            (t0, c0), (t2, c2) = self._touchdown_com[0], self._touchdown_com[2]
            v = R @ (c2 - c0) / max(t2 - t0, 1e-6)  # mean velocity over the cycle, heading frame
            self.bias_vx = float(np.clip(self.bias_vx + k * (self.vel_cmd[0] - v[0]), -0.2, 0.2))
            self.bias_vy = float(np.clip(self.bias_vy + k * (self.vel_cmd[1] - v[1]), -0.1, 0.1))

    def _begin_ss(self, t: float) -> None:
        """Single support on `self.stance`: the other foot lifts off from where it is."""
        r = self.robot
        self.phase, self.phase_t0 = Phase.SINGLE, t
        self.x, self.step_T = 0.0, self.cfg.step_period  # progress through this single support, its time
        self._x_anchor = (0.0, t)
        self.ground_z = float(r.placement(self.fid[self.stance]).translation[2])
        self.stance_pos = self.pivot(self.stance)
        self.swing_start = r.placement(self.fid[self.swing()]).translation.copy()
        self.swing_z0 = 0.0
        self.target = self.swing_start.copy()
        self.crossing_demand = False

    def arms_reference(self, t: float) -> TaskReference:
        return TaskReference(self.arms0, np.zeros_like(self.arms0), np.zeros_like(self.arms0))
