"""An SDF robot (e.g. Cassie's `cassie_v2.sdf`) as a URDF tree plus loop closures.

Neither Pinocchio's pip build nor MuJoCo reads SDF here, and a closed-chain robot is a graph,
not a tree: some links have two parent joints. `sdf_to_tree` cuts the joints named in `cut` (one
per loop), writes the remaining spanning tree as URDF text (which both builders read, as for G1)
and returns each cut joint as a point constraint between its two links (`LoopClosureSpec`, the
paper's closed-chain rows, eq. 2; in MuJoCo a `<connect>` equality).

SDF 1.6 frames (what this reads): a link's `<pose>` is in the model frame, its `<inertial>` and
`<collision>` poses in the link frame, a joint's `<pose>` in its child link's frame, a joint axis
in the joint frame (in the model frame with `<use_parent_model_frame>`). A pose is x y z roll
pitch yaw with R = Rz(yaw) Ry(pitch) Rx(roll). URDF puts a child link's frame at its parent
joint, so with X_L a link's SDF pose and X_J = X_C P_J the joint frame in the model frame, the
URDF frame of a link is F_C = X_J (of its tree parent joint; the root keeps F = X_root), a joint's
origin is F_P⁻¹ F_C, and every link-frame pose moves by F_L⁻¹ X_L. A cut joint at the point
p = X_J's translation becomes anchor F_P⁻¹ p on the parent and F_C⁻¹ p on the child (both
coincide at the SDF's configuration: all tree joints at zero).

Read: links (inertials, primitive collision shapes: box, sphere, cylinder; meshes are left out),
revolute, prismatic and fixed joints with their limits; a joint type other than those, a pose
given in a named frame, or a graph that stays a non-tree after the cuts is refused with its name.
Motor limits are not in the SDF: the caller gives them (`efforts`; others are written as 0).
A revolute joint without limits (Cassie's springs and rods) gets [-π, π]: one coordinate per
joint (nq = nv + 1 with the free flyer), where URDF's `continuous` would take two.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from .description import LoopClosureSpec

TREE_JOINTS = ("revolute", "prismatic", "fixed")
INERTIA = ("ixx", "ixy", "ixz", "iyy", "iyz", "izz")
DIAGONAL = ("ixx", "iyy", "izz")


class SdfError(ValueError):
    """An SDF this converter cannot turn into a tree (named element and why)."""


@dataclass(frozen=True)
class SdfTree:
    """The spanning tree as URDF text, its root link and the cut joints as loop closures."""

    urdf: str
    root: str
    loop_closures: tuple[LoopClosureSpec, ...]
    tree_joints: tuple[str, ...]


def _rot(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp, cy, sy = (f(a) for a in (roll, pitch, yaw) for f in (math.cos, math.sin))
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _rpy(R: np.ndarray) -> tuple[float, float, float]:
    """roll, pitch, yaw of R = Rz(yaw) Ry(pitch) Rx(roll)."""
    pitch = math.atan2(-R[2, 0], math.hypot(R[0, 0], R[1, 0]))
    if abs(math.cos(pitch)) < 1e-9:  # gimbal lock: put the rotation into yaw
        return 0.0, pitch, math.atan2(-R[0, 1], R[1, 1])
    return math.atan2(R[2, 1], R[2, 2]), pitch, math.atan2(R[1, 0], R[0, 0])


def _pose(el: ET.Element | None, where: str) -> np.ndarray:
    """4x4 homogeneous transform of an SDF <pose> (identity when absent)."""
    T = np.eye(4)
    if el is None:
        return T
    if el.get("frame"):
        raise SdfError(
            f"{where}: a pose in frame {el.get('frame')!r} is not supported (only the default frames)"
        )
    try:
        v = [float(x) for x in (el.text or "").split()]
    except ValueError as e:
        raise SdfError(f"{where}: pose {el.text!r} is not six numbers") from e
    if len(v) != 6:
        raise SdfError(f"{where}: pose {el.text!r} is not six numbers")
    T[:3, :3], T[:3, 3] = _rot(*v[3:]), v[:3]
    return T


def _inv(T: np.ndarray) -> np.ndarray:
    out = np.eye(4)
    out[:3, :3] = T[:3, :3].T
    out[:3, 3] = -T[:3, :3].T @ T[:3, 3]
    return out


def _origin(T: np.ndarray) -> str:
    xyz = " ".join(f"{x:.12g}" for x in T[:3, 3])
    rpy = " ".join(f"{x:.12g}" for x in _rpy(T[:3, :3]))
    return f'<origin xyz="{xyz}" rpy="{rpy}"/>'


def _num(el: ET.Element, path: str, default: float | None = None) -> float | None:
    child = el.find(path)
    if child is None or child.text is None:
        return default
    return float(child.text)


@dataclass
class _Joint:
    name: str
    kind: str
    parent: str
    child: str
    frame: np.ndarray  # X_J, model frame
    axis: np.ndarray  # in the joint frame
    lower: float | None
    upper: float | None
    velocity: float | None


def _joints(model: ET.Element, links: dict[str, np.ndarray]) -> list[_Joint]:
    out = []
    for j in model.findall("joint"):
        name, kind = j.get("name"), j.get("type")
        parent, child = j.findtext("parent"), j.findtext("child")
        for end, link in (("parent", parent), ("child", child)):
            if link not in links:
                raise SdfError(f"joint {name!r}: its {end} link {link!r} is not a link of the model")
        X_J = links[child] @ _pose(j.find("pose"), f"joint {name!r}")
        axis = np.array([0.0, 0.0, 1.0])
        ax = j.find("axis")
        if ax is not None and ax.findtext("xyz"):
            axis = np.array([float(x) for x in ax.findtext("xyz").split()])
            if (ax.findtext("use_parent_model_frame") or "").strip().lower() in ("1", "true"):
                axis = X_J[:3, :3].T @ axis
            if not np.linalg.norm(axis) > 0:
                raise SdfError(f"joint {name!r}: axis {ax.findtext('xyz')!r} has no direction")
            axis = axis / np.linalg.norm(axis)
        lim = ax.find("limit") if ax is not None else None
        lower = upper = velocity = None
        if lim is not None:
            lower, upper, velocity = _num(lim, "lower"), _num(lim, "upper"), _num(lim, "velocity")
        out.append(_Joint(name, kind, parent, child, X_J, axis, lower, upper, velocity))
    return out


def sdf_to_tree(
    text: str, cut: Iterable[str], robot_name: str | None = None, efforts: dict[str, float] | None = None
) -> SdfTree:
    """The SDF model in `text` with the joints named in `cut` removed from the tree and returned
    as loop closures (module doc); `efforts`: joint -> torque limit written into the URDF (else 0)."""
    try:
        root_el = ET.fromstring(text)
    except ET.ParseError as e:
        raise SdfError(f"not an SDF document: {e}") from e
    model = root_el.find("model")
    if root_el.tag != "sdf" or model is None:
        raise SdfError("not an SDF document with a <model>")
    name = robot_name or model.get("name") or "robot"
    links = {
        ln.get("name"): _pose(ln.find("pose"), f"link {ln.get('name')!r}") for ln in model.findall("link")
    }
    joints = _joints(model, links)
    by_name = {j.name: j for j in joints}
    cut = list(cut)
    if unknown := [c for c in cut if c not in by_name]:
        raise SdfError(f"cut joints {unknown} are not joints of the model (joints: {sorted(by_name)})")
    efforts = dict(efforts or {})
    tree = [j for j in joints if j.name not in cut]
    if unknown := sorted(set(efforts) - {j.name for j in tree if j.kind in ("revolute", "prismatic")}):
        raise SdfError(f"efforts name joints that are not moving joints of the tree: {unknown}")
    if bad := [f"{j.name} ({j.kind})" for j in tree if j.kind not in TREE_JOINTS]:
        raise SdfError(f"joints {bad} are not {'/'.join(TREE_JOINTS)}: cut them (loop closures) or convert")
    parent_joint: dict[str, _Joint] = {}
    for j in tree:
        if j.child in parent_joint:
            raise SdfError(
                f"link {j.child!r} has two parent joints ({parent_joint[j.child].name!r}, {j.name!r}): "
                "cut one of them to open the loop"
            )
        parent_joint[j.child] = j
    roots = [ln for ln in links if ln not in parent_joint]
    if len(roots) != 1:
        raise SdfError(f"the tree after the cuts must have one root link, it has {roots}")
    root = roots[0]
    for ln in links:  # every link's parents lead to the root (else the others form a cycle)
        seen, up = set(), ln
        while up != root:
            if up in seen:
                raise SdfError(f"the joints form a cycle through {up!r}")
            seen.add(up)
            up = parent_joint[up].parent
    # F_L: each link's URDF frame in the model frame: its parent joint's (the root's own pose)
    frame = {root: links[root], **{child: j.frame for child, j in parent_joint.items()}}
    parts = [f'<robot name="{name}">']
    for el in model.findall("link"):
        ln = el.get("name")
        parts.append(_urdf_link(el, _inv(frame[ln]) @ links[ln]))
    for j in tree:
        parts.append(_urdf_joint(j, _inv(frame[j.parent]) @ frame[j.child], efforts.get(j.name, 0.0)))
    parts.append("</robot>")
    closures = []
    for c in cut:
        j = by_name[c]
        p = np.append(j.frame[:3, 3], 1.0)
        closures.append(
            LoopClosureSpec(
                name=c,
                body_a=j.parent,
                anchor_a=tuple(float(x) for x in (_inv(frame[j.parent]) @ p)[:3]),
                body_b=j.child,
                anchor_b=tuple(float(x) for x in (_inv(frame[j.child]) @ p)[:3]),
            )
        )
    return SdfTree("\n".join(parts), root, tuple(closures), tuple(j.name for j in tree))


def _urdf_link(el: ET.Element, to_urdf: np.ndarray) -> str:
    """A link with its inertial and primitive collisions; `to_urdf` = F_L⁻¹ X_L maps its SDF link
    frame into its URDF frame."""
    name = el.get("name")
    out = [f'  <link name="{name}">']
    inertial = el.find("inertial")
    if inertial is not None:
        T = to_urdf @ _pose(inertial.find("pose"), f"link {name!r} inertial")
        mass = _num(inertial, "mass")
        ii = {k: _num(inertial, f"inertia/{k}", None if k in DIAGONAL else 0.0) for k in INERTIA}
        if mass is None or any(ii[k] is None for k in DIAGONAL):
            # SDF would default to 1 kg and 1 kg m^2: never a robot's link (refused, not guessed)
            raise SdfError(f"link {name!r}: its <inertial> needs <mass> and <ixx>, <iyy>, <izz>")
        tensor = " ".join(f'{k}="{v:.12g}"' for k, v in ii.items())
        out.append(f'    <inertial>{_origin(T)}<mass value="{mass:.12g}"/><inertia {tensor}/></inertial>')
    for col in el.findall("collision"):
        geo = col.find("geometry")
        shape = _shape(geo) if geo is not None else None
        if shape is None:
            continue  # meshes (and empty geometries) are left out (module doc)
        T = to_urdf @ _pose(col.find("pose"), f"link {name!r} collision {col.get('name')!r}")
        out.append(
            f'    <collision name="{col.get("name")}">{_origin(T)}<geometry>{shape}</geometry></collision>'
        )
    out.append("  </link>")
    return "\n".join(out)


def _shape(geo: ET.Element) -> str | None:
    if (s := geo.find("sphere")) is not None:
        return f'<sphere radius="{_num(s, "radius"):.12g}"/>'
    if (c := geo.find("cylinder")) is not None:
        return f'<cylinder radius="{_num(c, "radius"):.12g}" length="{_num(c, "length"):.12g}"/>'
    if (b := geo.find("box")) is not None:
        return f'<box size="{b.findtext("size").strip()}"/>'
    return None


def _urdf_joint(j: _Joint, origin: np.ndarray, effort: float) -> str:
    kind = j.kind
    limit = ""
    if kind in ("revolute", "prismatic"):
        lower, upper = j.lower, j.upper
        if lower is None or upper is None:
            if kind == "prismatic":
                raise SdfError(f"joint {j.name!r}: a prismatic joint needs limits")
            lower, upper = -math.pi, math.pi  # one turn (module doc)
        vel = j.velocity or 0.0
        limit = (
            f'<limit lower="{lower:.12g}" upper="{upper:.12g}" effort="{effort:.12g}" velocity="{vel:.12g}"/>'
        )
    axis = "" if kind == "fixed" else f'<axis xyz="{" ".join(f"{x:.12g}" for x in j.axis)}"/>'
    return (
        f'  <joint name="{j.name}" type="{kind}"><parent link="{j.parent}"/><child link="{j.child}"/>'
        f"{_origin(origin)}{axis}{limit}</joint>"
    )
