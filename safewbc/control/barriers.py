"""Acceleration-based exponential control barrier functions, A-ECBF (paper Section III-B).

A barrier keeps the safe set C = {x : h(x) >= 0} (18) forward invariant. It has a relative degree
r, the stacked state η = [h, ḣ, ..., h^(r-1)] (20) and the affine form of its r-th derivative in
the joint accelerations

    h^(r) = F(x) + G(x) q̈                                                       (28)

It enters the QP as the linear inequality  G q̈ >= -K_α η - F  (30), where K_α places the poles
-p_1..-p_r of η̇ = (F_b - G_b K_α) η (21): K_α holds the coefficients of Π (s + p_i).

Every barrier class has one job: `evaluate(robot) -> BarrierState(eta, F, G)` from the model
updated for this tick. Gains come from `ecbf_gains` and Theorem 1 is checked by `check_theorem1`.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
import pinocchio as pin

from ..robot.model import WORLD_ALIGNED, RobotModel
from . import compiled
from .rotations import cross

try:
    from ._kernels import barriers as _compiled_barriers
except ImportError:  # not built (no C++ compiler at install time): the Python arithmetic
    _compiled_barriers = None
_fast = compiled.use(_compiled_barriers)  # FrameAxisBarrier's arithmetic in C++ (`_barriers.cpp`)
BACKEND = compiled.backend(_compiled_barriers)


class BarrierState(NamedTuple):
    eta: np.ndarray  # [h, ḣ, ..., h^(r-1)]   (20)
    F: float  # h^(r) = F + G q̈       (28)
    G: np.ndarray  # (nv,)


class TheoremOneError(ValueError):
    """Poles that violate Theorem 1 (eq. 26) for a barrier at its activation state."""


def ecbf_gains(poles) -> np.ndarray:
    """K_α = [k_0, ..., k_{r-1}] with s^r + k_{r-1} s^{r-1} + ... + k_0 = Π (s + p_i)."""
    coeffs = np.poly(-np.asarray(poles, dtype=float)).real  # highest power first, leading 1
    return coeffs[1:][::-1].copy()


def b_family(eta: np.ndarray, poles) -> np.ndarray:
    """B_0 .. B_{r-1} of eqs. (24)-(25) at a state, from η (state-only members of the family).

    B_i = Ḃ_{i-1} + p_i B_{i-1}, so B_i = Σ_j c_ij h^(j) with c the coefficients of
    Π_{k<=i} (s + p_k); B_i for i < r involves only η.
    """
    r = len(eta)
    out = np.zeros(r)
    poly = np.array([1.0])  # coefficients, highest power first
    for i in range(r):
        if i > 0:
            poly = np.polymul(poly, [1.0, poles[i - 1]])
        # poly has degree i: Σ_j poly[i - j] h^(j)
        out[i] = sum(poly[i - j] * eta[j] for j in range(i + 1))
    return out


def theorem1_lower_bounds(eta: np.ndarray, poles) -> list[float]:
    """p_i >= -Ḃ_{i-1}(x0) / B_{i-1}(x0) for i = 1..r-1 (eq. 26). For i = r the bound involves
    h^(r), i.e. the control; it is what the QP constraint (30) itself enforces."""
    B = b_family(eta, poles)
    bounds = []
    for i in range(1, len(eta)):
        B_prev = B[i - 1]
        B_dot_prev = _b_dot(eta, poles, i - 1)
        if B_prev > 0:
            bounds.append(-B_dot_prev / B_prev)
        else:
            bounds.append(math.inf if B_dot_prev < 0 else -math.inf)
    return bounds


def _b_dot(eta: np.ndarray, poles, i: int) -> float:
    """Ḃ_i from η: B_i = Σ_j c_j h^(j) -> Ḃ_i = Σ_j c_j h^(j+1) (needs j+1 < r)."""
    poly = np.array([1.0])
    for k in range(i):
        poly = np.polymul(poly, [1.0, poles[k]])
    return float(sum(poly[i - j] * eta[j + 1] for j in range(i + 1)))


def check_theorem1(name: str, eta: np.ndarray, poles) -> None:
    """Raise TheoremOneError naming the barrier and the violated bound (eq. 26)."""
    poles = list(map(float, poles))
    if len(poles) != len(eta):
        raise TheoremOneError(
            f"barrier {name!r}: relative degree {len(eta)} needs {len(eta)} poles, got {len(poles)}"
        )
    for i, p in enumerate(poles, start=1):
        if not p > 0:
            raise TheoremOneError(f"barrier {name!r}: pole p_{i} = {p} must be > 0 (Theorem 1, eq. 26)")
    if eta[0] < 0:
        raise TheoremOneError(
            f"barrier {name!r}: h(x0) = {eta[0]:.6g} < 0, the initial state is outside the safe set"
        )
    for i, lb in enumerate(theorem1_lower_bounds(eta, poles), start=1):
        if poles[i - 1] < lb:
            raise TheoremOneError(
                f"barrier {name!r}: pole p_{i} = {poles[i - 1]:.6g} violates Theorem 1 (eq. 26): "
                f"p_{i} >= -dB_{i - 1}/B_{i - 1} = {lb:.6g} at the activation state"
            )


def auto_poles(eta: np.ndarray, poles, margin: float = 1e-3) -> list[float]:
    """Smallest change to `poles` that satisfies Theorem 1: raise p_i to its bound (+ margin)."""
    out = [max(float(p), margin) for p in poles]
    for i in range(1, len(eta)):
        lb = theorem1_lower_bounds(eta, out)[i - 1]
        if not math.isfinite(lb):
            raise TheoremOneError(
                f"no pole satisfies Theorem 1 at this state (B_{i - 1} = 0 with dB_{i - 1} < 0)"
            )
        if out[i - 1] < lb:
            out[i - 1] = lb + margin
    return out


# --- barrier types -------------------------------------------------------------------------


class Barrier:
    """Base: a named scalar safe set with relative degree `relative_degree`."""

    # source of truth for r (the length of the η that `evaluate` returns); specs must agree (build_barriers)
    relative_degree = 2
    group = None  # a class evaluating several of this kind together (`JointLimitGroup`, ...), if any

    def __init__(self, name: str):
        self.name = name

    def evaluate(self, robot: RobotModel) -> BarrierState:
        raise NotImplementedError


_AXES = {"x": 0, "y": 1, "z": 2}


class FrameAxisBarrier(Barrier):
    """Position of frame A along an axis of frame B (or the world), bounded on one side.

    y = e · (p_A - p_B), e = R_B e_axis;  h = sign (y - limit) with sign = +1 for a lower bound
    (y >= limit) and -1 for an upper bound (y <= limit). The paper's fist height (33) is A = fist,
    B = torso, axis z, upper bound; the swing-foot clearance of IV-D is A = swing foot, B = stance
    foot, axis y. With d = p_A - p_B and ω the angular velocity of B:

        ẏ = e·ḋ + (ω × e)·d
        ÿ = e·(J_A - J_B) q̈ + (e × d)·J_ω q̈                                     (G)
            + e·(a_A - a_B) + (e × d)·ω̇_0 + d·(ω × (ω × e)) + 2 (ω × e)·ḋ      (F)
    """

    def __init__(self, name: str, frame_a: int, frame_b: int | None, axis: str, limit: float, upper: bool):
        super().__init__(name)
        self.fa, self.fb = frame_a, frame_b
        self.axis = _AXES[axis]
        self.limit = float(limit)
        self.sign = -1.0 if upper else 1.0

    def evaluate(self, robot: RobotModel) -> BarrierState:
        """η, F, G; the arithmetic in C++ where built (`_barriers.cpp`), `_evaluate_python` else."""
        if _fast is None:
            return self._evaluate_python(robot)
        JA = robot.frame_jacobian(self.fa, WORLD_ALIGNED)
        aA = robot.frame_drift(self.fa, WORLD_ALIGNED)
        pA = robot.placement(self.fa).translation
        if self.fb is None:
            eta, F, G = _fast.frame_axis_world(JA, aA, pA, robot.v, self.axis, self.sign, self.limit)
        else:
            oMb = robot.placement(self.fb)
            eta, F, G = _fast.frame_axis_relative(
                JA,
                aA,
                pA,
                robot.frame_jacobian(self.fb, WORLD_ALIGNED),
                robot.frame_drift(self.fb, WORLD_ALIGNED),
                oMb.rotation,
                oMb.translation,
                robot.v,
                self.axis,
                self.sign,
                self.limit,
            )
        return BarrierState(eta, F, G)

    def _evaluate_python(self, robot: RobotModel) -> BarrierState:
        JA = robot.frame_jacobian(self.fa, WORLD_ALIGNED)
        aA = robot.frame_drift(self.fa, WORLD_ALIGNED)
        pA = robot.placement(self.fa).translation
        vA = JA[:3] @ robot.v
        if self.fb is None:
            e = np.zeros(3)
            e[self.axis] = 1.0
            y, yd = e @ pA, e @ vA
            G = e @ JA[:3]
            F = e @ aA[:3]
        else:
            JB = robot.frame_jacobian(self.fb, WORLD_ALIGNED)
            aB = robot.frame_drift(self.fb, WORLD_ALIGNED)
            oMb = robot.placement(self.fb)
            e = oMb.rotation[:, self.axis]
            d = pA - oMb.translation
            dd = vA - JB[:3] @ robot.v
            w = JB[3:] @ robot.v
            we = cross(w, e)
            exd = cross(e, d)
            y = e @ d
            yd = e @ dd + we @ d
            G = e @ (JA[:3] - JB[:3]) + exd @ JB[3:]
            F = e @ (aA[:3] - aB[:3]) + exd @ aB[3:] + d @ cross(w, we) + 2 * we @ dd
        s = self.sign
        return BarrierState(np.array([s * (y - self.limit), s * yd]), float(s * F), s * G)


class SwingClearanceBarrier(FrameAxisBarrier):
    """Paper IV-D: in single support the swing sole stays `min` to its own side of the stance
    sole along the stance sole's y axis. `configure(contacts)` picks stance and swing frames (and
    the side) whenever the contact set changes; the math is FrameAxisBarrier's."""

    def __init__(self, name: str, left: int, right: int, minimum: float):
        super().__init__(name, left, right, "y", minimum, upper=False)
        self.left, self.right, self.minimum = left, right, float(minimum)
        self.frame_of: dict[str, int] = {}

    def configure(self, contact_frames: dict[str, int], contacts: tuple[str, ...]) -> None:
        stance = contact_frames[contacts[0]]
        swing = self.right if stance == self.left else self.left
        side = 1.0 if swing == self.left else -1.0
        self.fa, self.fb = swing, stance
        # side · y >= min  <=>  FrameAxisBarrier with sign = side and limit = side · min
        self.sign, self.limit = side, side * self.minimum


class ComHeightBarrier(Barrier):
    """h = c_z - z_min (lower) or z_max - c_z (upper); h¨ = ±(J̇_com q̇ + J_com q̈)_z (after eq. 30)."""

    def __init__(self, name: str, limit: float, upper: bool):
        super().__init__(name)
        self.limit = float(limit)
        self.sign = -1.0 if upper else 1.0

    def evaluate(self, robot: RobotModel) -> BarrierState:
        s = self.sign
        return BarrierState(
            np.array([s * (robot.com()[2] - self.limit), s * robot.com_velocity()[2]]),
            float(s * robot.com_drift()[2]),
            s * robot.com_jacobian()[2],
        )


class TiltBarrier(Barrier):
    """Tilt of a frame's z axis from the vertical below `max_tilt`: h = u_z - cos(max_tilt),
    u = R e_z. ü = ω̇ × u + ω × (ω × u) -> G = (u × e_z)ᵀ J_ω, F = (u × e_z)·ω̇_0 + [ω × (ω × u)]_z."""

    def __init__(self, name: str, frame: int, max_tilt: float):
        super().__init__(name)
        self.frame = frame
        self.cos_max = math.cos(max_tilt)

    def evaluate(self, robot: RobotModel) -> BarrierState:
        u = robot.placement(self.frame).rotation[:, 2]
        J = robot.frame_jacobian(self.frame, WORLD_ALIGNED)[3:]
        w = J @ robot.v
        c = np.array([u[1], -u[0], 0.0])  # u × e_z
        hd = cross(w, u)[2]
        F = c @ robot.frame_drift(self.frame, WORLD_ALIGNED)[3:] + cross(w, cross(w, u))[2]
        return BarrierState(np.array([u[2] - self.cos_max, hd]), float(F), c @ J)


class JointLimitBarrier(Barrier):
    """h = q_max - q_j (upper) or q_j - q_min (lower); h¨ = ∓ q̈_j (F = 0).

    Only for a 1-dof joint (one q and one v coordinate, e.g. revolute or prismatic); q_j and q̇_j
    are read at the joint's own `idx_q` / `idx_v` in the model."""

    def __init__(self, name: str, robot: RobotModel, joint: str, limit: float, upper: bool):
        super().__init__(name)
        jm = _one_dof_joint(robot, name, joint)
        self.qi, self.vi = int(jm.idx_q), int(jm.idx_v)
        self.limit = float(limit)
        self.sign = -1.0 if upper else 1.0
        self.G = np.zeros(robot.nv)
        self.G[self.vi] = self.sign

    def evaluate(self, robot: RobotModel) -> BarrierState:
        s = self.sign
        return BarrierState(
            np.array([s * (robot.q[self.qi] - self.limit), s * robot.v[self.vi]]), 0.0, self.G
        )


class AngularMomentumBarrier(Barrier):
    """Centroidal angular momentum bound, relative degree 1: h = L_max² - |k|², k = A_G,ω v.

    ḣ = -2 kᵀ (A_G,ω q̈ + Ȧ_G,ω v) -> F = -2 kᵀ Ȧ_G,ω v, G = -2 kᵀ A_G,ω.
    """

    relative_degree = 1

    def __init__(self, name: str, max_norm: float):
        super().__init__(name)
        self.max_sq = float(max_norm) ** 2
        self._data = None

    def evaluate(self, robot: RobotModel) -> BarrierState:
        # its own Data: the centroidal pass rewrites data.com, which the tasks and the barriers
        # evaluated after this one read from the shared robot.data
        m = robot.model
        if self._data is None:
            self._data = m.createData()
        d = self._data
        pin.computeCentroidalMapTimeVariation(m, d, robot.q, robot.v)
        Ag = d.Ag[3:]
        k = Ag @ robot.v
        F = -2.0 * k @ (d.dAg[3:] @ robot.v)
        return BarrierState(np.array([self.max_sq - k @ k]), float(F), -2.0 * k @ Ag)


class SphereDistanceBarrier(Barrier):
    """Self-collision: spheres of radii r_a, r_b at points fixed on two frames stay apart.

    h = |d| - (r_a + r_b + margin), d = p_a - p_b, n = d/|d|:
    ḣ = n·ḋ;  ḧ = n·(J_a - J_b) q̈ + n·(a_a - a_b) + (|ḋ|² - (n·ḋ)²)/|d|.
    A capsule pair is represented by spheres along its axis (several barriers).
    """

    def __init__(
        self, name: str, frame_a: int, frame_b: int, radius_a: float, radius_b: float, margin: float = 0.0
    ):
        super().__init__(name)
        self.fa, self.fb = frame_a, frame_b
        self.clearance = float(radius_a + radius_b + margin)

    def evaluate(self, robot: RobotModel) -> BarrierState:
        JA = robot.frame_jacobian(self.fa, WORLD_ALIGNED)[:3]
        JB = robot.frame_jacobian(self.fb, WORLD_ALIGNED)[:3]
        d = robot.placement(self.fa).translation - robot.placement(self.fb).translation
        dist = float(np.linalg.norm(d))
        n = d / dist
        dd = (JA - JB) @ robot.v
        nd = n @ dd
        F = (
            n
            @ (robot.frame_drift(self.fa, WORLD_ALIGNED)[:3] - robot.frame_drift(self.fb, WORLD_ALIGNED)[:3])
            + (dd @ dd - nd * nd) / dist
        )
        return BarrierState(np.array([dist - self.clearance, nd]), float(F), n @ (JA - JB))


# --- evaluated together ----------------------------------------------------------------------
# A controller with many barriers of one kind evaluates them in one pass (the same math as their
# `evaluate`, one numpy call per quantity instead of one per row): `Barrier.group(barriers)`.


class JointLimitGroup:
    """Several `JointLimitBarrier`s: η = [s (q_j - limit), s q̇_j], F = 0, G constant."""

    constant_G = True

    def __init__(self, barriers: list[JointLimitBarrier]):
        self.qi = np.array([b.qi for b in barriers], int)
        self.vi = np.array([b.vi for b in barriers], int)
        self.sign = np.array([b.sign for b in barriers], float)
        self.limit = np.array([b.limit for b in barriers], float)
        self.F = np.zeros(len(barriers))
        self.G = np.array([b.G for b in barriers])

    def evaluate(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(η (n, 2), F (n,), G (n, nv))."""
        eta = np.empty((len(self.qi), 2))
        eta[:, 0] = self.sign * (robot.q[self.qi] - self.limit)
        eta[:, 1] = self.sign * robot.v[self.vi]
        return eta, self.F, self.G


class SphereDistanceGroup:
    """Several `SphereDistanceBarrier`s, their formulas stacked over the pairs (each frame's
    Jacobian, position and drift fetched once)."""

    constant_G = False

    def __init__(self, barriers: list[SphereDistanceBarrier]):
        self.frames = sorted({f for b in barriers for f in (b.fa, b.fb)})
        where = {f: k for k, f in enumerate(self.frames)}
        self.S = np.zeros((len(barriers), len(self.frames)))  # pair k: frame a minus frame b
        for k, b in enumerate(barriers):
            self.S[k, where[b.fa]] += 1.0
            self.S[k, where[b.fb]] -= 1.0
        self.clearance = np.array([b.clearance for b in barriers], float)
        self.pair_a = [where[b.fa] for b in barriers]  # the pairs' frames, as indices into `frames`
        self.pair_b = [where[b.fb] for b in barriers]
        self._out: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None  # the compiled path's

    def evaluate(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(η (n, 2), F (n,), G (n, nv)); the arithmetic in C++ where built (`_barriers.cpp`,
        into this group's buffers: valid until the next call), `_evaluate_python` else."""
        if _fast is None:
            return self._evaluate_python(robot)
        frames = self.frames
        J = [robot.frame_jacobian(f, WORLD_ALIGNED) for f in frames]
        p = [robot.placement(f).translation for f in frames]
        a = [robot.frame_drift(f, WORLD_ALIGNED) for f in frames]
        if self._out is None:  # a group belongs to one robot: its nv never changes
            n = len(self.clearance)
            self._out = (np.empty((n, 2)), np.empty(n), np.empty((n, robot.nv)))
        eta, F, G = self._out
        _fast.sphere_pairs(J, p, a, self.pair_a, self.pair_b, self.clearance, robot.v, eta, F, G)
        return eta, F, G

    def _evaluate_python(self, robot: RobotModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        J = np.array([robot.frame_jacobian(f, WORLD_ALIGNED)[:3] for f in self.frames])
        p = np.array([robot.placement(f).translation for f in self.frames])
        a = np.array([robot.frame_drift(f, WORLD_ALIGNED)[:3] for f in self.frames])
        S = self.S
        D, d, acc = (S @ J.reshape(len(J), -1)).reshape(len(S), 3, -1), S @ p, S @ a
        dist = np.sqrt((d * d).sum(axis=1))
        n = d / dist[:, None]
        dd = D @ robot.v  # (n, 3)
        nd = (n * dd).sum(axis=1)
        F = (n * acc).sum(axis=1) + ((dd * dd).sum(axis=1) - nd * nd) / dist
        G = np.matmul(n[:, None, :], D)[:, 0]
        eta = np.empty((len(S), 2))
        eta[:, 0] = dist - self.clearance
        eta[:, 1] = nd
        return eta, F, G


JointLimitBarrier.group = JointLimitGroup
SphereDistanceBarrier.group = SphereDistanceGroup


# --- from configuration ---------------------------------------------------------------------


class BarrierConfigError(ValueError):
    """A barrier spec names something the robot does not have (or cannot be built from it)."""


def _one_dof_joint(robot: RobotModel, barrier: str, joint: str):
    """The Pinocchio joint model of `joint`, which must exist and have nq = nv = 1."""
    m = robot.model
    jid = m.getJointId(joint) if m.existJointName(joint) else 0
    if jid == 0:  # 0: not found, or the universe (not a joint of the robot)
        raise BarrierConfigError(f"barrier {barrier!r}: unknown joint {joint!r} on robot {robot.desc.name!r}")
    jm = m.joints[jid]
    if jm.nq != 1 or jm.nv != 1:
        raise BarrierConfigError(
            f"barrier {barrier!r}: joint {joint!r} on robot {robot.desc.name!r} is a {jm.shortname()} "
            f"(nq = {jm.nq}, nv = {jm.nv}); a joint limit needs a 1-dof joint (nq = nv = 1)"
        )
    return jm


def _frame(robot: RobotModel, spec, name: str | None) -> int | None:
    if name is None:
        return None
    try:
        return robot.frame_id(name)
    except KeyError:
        raise BarrierConfigError(
            f"barrier {spec.name!r}: unknown frame {name!r} on robot {robot.desc.name!r}"
        ) from None


def build_barriers(specs, robot: RobotModel) -> list[tuple[object, Barrier]]:
    """Barrier objects for a list of `BarrierSpec`s; joint_limits expands to one per joint bound."""
    out = []
    for spec in specs:
        t = spec.type
        if t == "frame_position":
            upper = spec.max is not None
            b = FrameAxisBarrier(
                spec.name,
                _frame(robot, spec, spec.frame),
                _frame(robot, spec, spec.relative_to),
                spec.axis,
                spec.max if upper else spec.min,
                upper,
            )
            out.append((spec, b))
        elif t == "frame_distance":
            b = FrameAxisBarrier(
                spec.name,
                _frame(robot, spec, spec.frame),
                _frame(robot, spec, spec.from_frame),
                spec.axis,
                spec.side * spec.min,
                upper=spec.side < 0,
            )
            out.append((spec, b))
        elif t == "swing_clearance":
            left, right = (robot.frame_id(c.name) for c in robot.desc.contacts[:2])
            out.append((spec, SwingClearanceBarrier(spec.name, left, right, spec.min)))
        elif t == "com_height":
            upper = spec.max is not None
            out.append((spec, ComHeightBarrier(spec.name, spec.max if upper else spec.min, upper)))
        elif t == "torso_tilt":
            out.append(
                (
                    spec,
                    TiltBarrier(
                        spec.name, _frame(robot, spec, spec.frame or robot.desc.torso_frame), spec.max_tilt
                    ),
                )
            )
        elif t == "joint_limits":
            joints = robot.desc.actuated_joints if spec.joints == "all" else spec.joints
            for j in joints:
                iq = _one_dof_joint(robot, spec.name, j).idx_q
                lo = float(robot.model.lowerPositionLimit[iq]) + spec.margin
                hi = float(robot.model.upperPositionLimit[iq]) - spec.margin
                out.append((spec, JointLimitBarrier(f"{spec.name}/{j}/upper", robot, j, hi, upper=True)))
                out.append((spec, JointLimitBarrier(f"{spec.name}/{j}/lower", robot, j, lo, upper=False)))
        elif t == "angular_momentum":
            out.append((spec, AngularMomentumBarrier(spec.name, spec.max_norm)))
        elif t == "self_collision":
            out.append(
                (
                    spec,
                    SphereDistanceBarrier(
                        spec.name,
                        _frame(robot, spec, spec.frame_a),
                        _frame(robot, spec, spec.frame_b),
                        spec.radius_a,
                        spec.radius_b,
                        spec.margin,
                    ),
                )
            )
        else:  # pragma: no cover - the discriminated union rejects unknown types first
            raise BarrierConfigError(f"unknown barrier type {t!r}")
    # the barrier class's r is the math; the spec's (poles, monitor) must agree with it
    for spec, b in out:
        if spec.relative_degree != b.relative_degree:
            raise BarrierConfigError(
                f"barrier {b.name!r}: spec type {spec.type!r} declares relative degree "
                f"{spec.relative_degree}, but {type(b).__name__} has relative degree {b.relative_degree}"
            )
    return out
