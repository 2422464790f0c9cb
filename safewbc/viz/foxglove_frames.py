"""The robot as Foxglove draws it: link transforms and joint states from a MuJoCo model's kinematics.

`RobotFrames` turns the kinematics of a loaded state (`data.xpos`, `data.xquat` after
`mj_kinematics`, as the safety monitor has them for its checks) into Foxglove's well-known
messages (foxglove-sdk, protobuf encoding):
- `foxglove.FrameTransforms`: one transform per body, child = the body's name, parent = its parent
  body's (the root's parent is `world`), the pose of the child in the parent's frame:
  p = R_pᵀ (x_c − x_p), q = q_p* ⊗ q_c, so Foxglove's transform tree is the kinematic tree;
- `foxglove.JointStates`: every hinge and slide joint by name, position and velocity;
- `foxglove.SceneUpdate` (`scene`, sent once): the robot's geometry (the MuJoCo model's geoms:
  meshes as triangle lists, spheres, cylinders, boxes) locked to their bodies' frames, each mesh
  simplified by vertex clustering on a `mesh_cell` grid (the vertices of a cell merge into their
  mean, faces that collapse are dropped); and the floor.
Pure functions of (model, data, t): no Zenoh, testable alone.
"""

from __future__ import annotations

import mujoco
import numpy as np
from foxglove import messages as fm

WORLD = "world"


def timestamp(t: float) -> fm.Timestamp:
    """Robot time t (s, >= 0) as a Foxglove timestamp."""
    ns = int(round(t * 1e9))
    return fm.Timestamp(sec=ns // 1_000_000_000, nsec=ns % 1_000_000_000)


FOXGLOVE_LEVELS = {
    "DEBUG": fm.LogLevel.Debug,
    "INFO": fm.LogLevel.Info,
    "WARNING": fm.LogLevel.Warning,
    "ERROR": fm.LogLevel.Error,
    "FATAL": fm.LogLevel.Fatal,
}


def log_entry(record) -> fm.Log:
    """A service's log record (`schemas.LogRecord`) as a `foxglove.Log` at its robot time; the
    name is the service (the Python logger's name leads the message)."""
    return fm.Log(
        timestamp=timestamp(record.header.t),
        level=FOXGLOVE_LEVELS.get(str(record.level), fm.LogLevel.Unknown),
        message=f"[{record.logger}] {record.message}"
        + (f" ({record.dropped_before} records not sent before this one)" if record.dropped_before else ""),
        name=record.service,
        file=record.file,
        line=record.line,
    )


def _quat_conj_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a* ⊗ b row by row for unit quaternions (n × 4, w x y z)."""
    aw, ax, ay, az = a.T
    bw, bx, by, bz = b.T
    return np.stack(
        [
            aw * bw + ax * bx + ay * by + az * bz,
            aw * bx - ax * bw - ay * bz + az * by,
            aw * by + ax * bz - ay * bw - az * bx,
            aw * bz - ax * by + ay * bx - az * bw,
        ],
        axis=1,
    )


def simplify_mesh(vertices: np.ndarray, faces: np.ndarray, cell: float) -> tuple[np.ndarray, np.ndarray]:
    """Vertex clustering: vertices in one cube of side `cell` become their mean; faces whose
    corners fall into fewer than three cells are dropped. Returns (vertices, faces)."""
    keys = np.floor(vertices / cell).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    merged = np.stack([np.bincount(inverse, vertices[:, k]) / counts for k in range(3)], axis=1)
    f = inverse[faces]
    keep = (f[:, 0] != f[:, 1]) & (f[:, 1] != f[:, 2]) & (f[:, 0] != f[:, 2])
    return merged, f[keep]


class RobotFrames:
    """Foxglove transforms and joint states of one MuJoCo robot model (module doc)."""

    def __init__(self, model: mujoco.MjModel):
        self.model = model
        self.bodies = [(b, int(model.body_parentid[b]), model.body(b).name) for b in range(1, model.nbody)]
        names = [n for _, _, n in self.bodies]
        if len(set(names)) != len(names) or "" in names or WORLD in names:
            raise ValueError("every body needs a unique name other than 'world' to be a Foxglove frame")
        kinds = (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE))
        self.joints = [
            (model.joint(j).name, int(model.jnt_qposadr[j]), int(model.jnt_dofadr[j]))
            for j in range(model.njnt)
            if int(model.jnt_type[j]) in kinds
        ]
        self._child = np.array([b for b, _, _ in self.bodies])
        self._parent = np.array([p for _, p, _ in self.bodies])
        names = {b: n for b, _, n in self.bodies} | {0: WORLD}
        self._pairs = [(names[p], n) for _, p, n in self.bodies]

    def transforms(self, data: mujoco.MjData, t: float) -> fm.FrameTransforms:
        """Every body's pose in its parent body's frame at robot time t (kinematics already run)."""
        stamp = timestamp(t)
        c, p = self._child, self._parent
        R_p = data.xmat[p].reshape(-1, 3, 3)
        d = np.einsum("nji,nj->ni", R_p, data.xpos[c] - data.xpos[p]).tolist()  # R_pᵀ (x_c − x_p)
        q = _quat_conj_mul(data.xquat[p], data.xquat[c]).tolist()
        return fm.FrameTransforms(
            transforms=[
                fm.FrameTransform(
                    timestamp=stamp,
                    parent_frame_id=parent,
                    child_frame_id=child,
                    translation=fm.Vector3(x=dx, y=dy, z=dz),
                    rotation=fm.Quaternion(x=x, y=y, z=z, w=w),
                )
                for (parent, child), (dx, dy, dz), (w, x, y, z) in zip(self._pairs, d, q)
            ]
        )

    def scene(self, robot: str, mesh_cell: float = 0.01, floor_size: float = 10.0) -> fm.SceneUpdate:
        """The robot's geometry, each shape locked to its body's frame, and a floor plate at z = 0
        in `world` (entity ids `<robot>/<body>`, `<robot>/floor`; no lifetime: they stay)."""
        m = self.model
        per_body: dict[int, dict[str, list]] = {}
        kind = mujoco.mjtGeom
        for g in range(m.ngeom):
            t, body = int(m.geom_type[g]), int(m.geom_bodyid[g])
            if body == 0:
                continue
            (px, py, pz), (w, x, y, z) = m.geom_pos[g].tolist(), m.geom_quat[g].tolist()
            pose = fm.Pose(
                position=fm.Vector3(x=px, y=py, z=pz), orientation=fm.Quaternion(x=x, y=y, z=z, w=w)
            )
            r, gr, b, a = m.geom_rgba[g].tolist()
            color = fm.Color(r=r, g=gr, b=b, a=a)
            size = m.geom_size[g].tolist()
            shapes = per_body.setdefault(body, {"triangles": [], "spheres": [], "cylinders": [], "cubes": []})
            if t == int(kind.mjGEOM_MESH):
                i = int(m.geom_dataid[g])
                va, vn, fa, fn = m.mesh_vertadr[i], m.mesh_vertnum[i], m.mesh_faceadr[i], m.mesh_facenum[i]
                verts, faces = simplify_mesh(m.mesh_vert[va : va + vn], m.mesh_face[fa : fa + fn], mesh_cell)
                shapes["triangles"].append(
                    fm.TriangleListPrimitive(
                        pose=pose,
                        points=[fm.Point3(x=u, y=v, z=s) for u, v, s in verts.tolist()],
                        color=color,
                        indices=faces.ravel().tolist(),
                    )
                )
            elif t == int(kind.mjGEOM_SPHERE):
                d = 2 * size[0]
                shapes["spheres"].append(
                    fm.SpherePrimitive(pose=pose, size=fm.Vector3(x=d, y=d, z=d), color=color)
                )
            elif t == int(kind.mjGEOM_CYLINDER):
                d = 2 * size[0]
                shapes["cylinders"].append(
                    fm.CylinderPrimitive(
                        pose=pose,
                        size=fm.Vector3(x=d, y=d, z=2 * size[1]),
                        bottom_scale=1.0,
                        top_scale=1.0,
                        color=color,
                    )
                )
            elif t == int(kind.mjGEOM_BOX):
                hx, hy, hz = size
                shapes["cubes"].append(
                    fm.CubePrimitive(pose=pose, size=fm.Vector3(x=2 * hx, y=2 * hy, z=2 * hz), color=color)
                )
            # capsules and ellipsoids are not drawn (G1's model has none)
        names = {b: n for b, _, n in self.bodies}
        stamp = timestamp(0.0)
        entities = [
            fm.SceneEntity(
                timestamp=stamp,
                frame_id=names[b],
                id=f"{robot}/{names[b]}",
                frame_locked=True,
                **shapes,
            )
            for b, shapes in sorted(per_body.items())
        ]
        floor = fm.CubePrimitive(
            pose=fm.Pose(position=fm.Vector3(x=0.0, y=0.0, z=-0.005), orientation=fm.Quaternion(w=1.0)),
            size=fm.Vector3(x=floor_size, y=floor_size, z=0.01),
            color=fm.Color(r=0.6, g=0.6, b=0.62, a=1.0),
        )
        entities.append(fm.SceneEntity(timestamp=stamp, frame_id=WORLD, id=f"{robot}/floor", cubes=[floor]))
        return fm.SceneUpdate(entities=entities)

    def joint_states(self, data: mujoco.MjData, t: float) -> fm.JointStates:
        """Every hinge/slide joint: name, position, velocity."""
        return fm.JointStates(
            timestamp=timestamp(t),
            joints=[
                fm.JointState(name=n, position=float(data.qpos[a]), velocity=float(data.qvel[v]))
                for n, a, v in self.joints
            ],
        )


def _x_to(direction: np.ndarray) -> fm.Quaternion:
    """The rotation taking +x to the unit vector `direction` (Foxglove's arrows point along +x)."""
    d = direction / np.linalg.norm(direction)
    c = float(d[0])  # cos of the angle between +x and d
    axis = np.array([0.0, -d[2], d[1]])  # x × d
    s = float(np.linalg.norm(axis))
    if s < 1e-9:
        return fm.Quaternion(w=1.0) if c > 0 else fm.Quaternion(x=0.0, y=0.0, z=1.0, w=0.0)
    half = 0.5 * np.arctan2(s, c)
    ax = axis / s * np.sin(half)
    return fm.Quaternion(x=float(ax[0]), y=float(ax[1]), z=float(ax[2]), w=float(np.cos(half)))


def _z_to(direction: np.ndarray) -> fm.Quaternion:
    """The rotation taking +z to the unit vector `direction` (a plate's normal)."""
    d = direction / np.linalg.norm(direction)
    axis = np.array([-d[1], d[0], 0.0])  # z × d
    s, c = float(np.linalg.norm(axis)), float(d[2])
    if s < 1e-9:
        return fm.Quaternion(w=1.0) if c > 0 else fm.Quaternion(x=1.0, y=0.0, z=0.0, w=0.0)
    half = 0.5 * np.arctan2(s, c)
    ax = axis / s * np.sin(half)
    return fm.Quaternion(x=float(ax[0]), y=float(ax[1]), z=float(ax[2]), w=float(np.cos(half)))


def margin_color(h: float, near: float = 0.02, alpha: float = 0.35) -> fm.Color:
    """A barrier's boundary by its margin h: red when violated (h < 0), amber within `near`, green."""
    if h < 0.0:
        return fm.Color(r=0.9, g=0.15, b=0.15, a=alpha + 0.2)
    if h < near:
        return fm.Color(r=1.0, g=0.65, b=0.0, a=alpha)
    return fm.Color(r=0.2, g=0.8, b=0.3, a=alpha)


GOOD, BAD, NEUTRAL = (
    fm.Color(r=0.2, g=0.8, b=0.3, a=0.9),
    fm.Color(r=0.9, g=0.2, b=0.2, a=1.0),
    fm.Color(r=0.2, g=0.5, b=1.0, a=1.0),
)


def _world_line(kind, points: list, thickness: float, color: fm.Color) -> fm.LinePrimitive:
    """A line in `world` (points in world coordinates), `thickness` in metres."""
    return fm.LinePrimitive(
        type=kind,
        pose=fm.Pose(position=fm.Vector3(), orientation=fm.Quaternion(w=1.0)),
        thickness=thickness,
        scale_invariant=False,
        points=points,
        color=color,
    )


def safety_overlay(
    robot: str,
    t: float,
    com: np.ndarray,
    polygon: np.ndarray | None,
    zmp: np.ndarray | None,
    zmp_margin: float | None,
    forces: dict[str, tuple[np.ndarray, np.ndarray]],
    barriers: dict[str, tuple[np.ndarray, np.ndarray, float]] | None = None,
    newton_per_m: float = 1000.0,
    plate_m: float = 0.3,
) -> fm.SceneUpdate:
    """What the monitor judges, in `world`: the support polygon of the loaded soles (green, red
    when the measured ZMP is outside it), the measured ZMP, the CoM and its floor projection, and
    each loaded foot's measured contact force as an arrow from its sole (1 m per `newton_per_m`),
    and each plane barrier's boundary h = 0 (`barriers`: name -> (point, normal, h), from
    `MeasuredBarriers.boundary_planes`) as a `plate_m` square plate coloured by its margin
    (`margin_color`). Entity ids are fixed (`<robot>/safety`): each update replaces the last."""
    stamp = timestamp(t)
    inside = zmp_margin is None or zmp_margin >= 0.0
    lines, spheres, arrows = [], [], []
    if polygon is not None and len(polygon) >= 2:
        pts = [fm.Point3(x=float(x), y=float(y), z=0.002) for x, y in polygon.tolist()]
        lines.append(_world_line(fm.LinePrimitiveLineType.LineLoop, pts, 0.01, GOOD if inside else BAD))
    ball = fm.Vector3(x=0.03, y=0.03, z=0.03)
    if zmp is not None:
        spheres.append(
            fm.SpherePrimitive(
                pose=fm.Pose(position=fm.Vector3(x=float(zmp[0]), y=float(zmp[1]), z=0.002)),
                size=ball,
                color=NEUTRAL if inside else BAD,
            )
        )
    cx, cy, cz = (float(v) for v in com)
    spheres.append(
        fm.SpherePrimitive(pose=fm.Pose(position=fm.Vector3(x=cx, y=cy, z=cz)), size=ball, color=NEUTRAL)
    )
    plumb = [fm.Point3(x=cx, y=cy, z=cz), fm.Point3(x=cx, y=cy, z=0.0)]
    lines.append(_world_line(fm.LinePrimitiveLineType.LineStrip, plumb, 0.005, NEUTRAL))
    for origin, f in forces.values():
        n = float(np.linalg.norm(f))
        if n < 1e-6:
            continue
        ox, oy, oz = (float(v) for v in origin)
        length = n / newton_per_m
        arrows.append(
            fm.ArrowPrimitive(
                pose=fm.Pose(position=fm.Vector3(x=ox, y=oy, z=oz), orientation=_x_to(np.asarray(f, float))),
                shaft_length=0.8 * length,
                shaft_diameter=0.01,
                head_length=0.2 * length,
                head_diameter=0.025,
                color=fm.Color(r=1.0, g=0.6, b=0.0, a=1.0),
            )
        )
    plates, texts = [], []
    for name, (point, normal, h) in (barriers or {}).items():
        px, py, pz = (float(v) for v in point)
        where = fm.Pose(position=fm.Vector3(x=px, y=py, z=pz), orientation=_z_to(np.asarray(normal, float)))
        plates.append(
            fm.CubePrimitive(
                pose=where, size=fm.Vector3(x=plate_m, y=plate_m, z=0.002), color=margin_color(h)
            )
        )
        texts.append(
            fm.TextPrimitive(
                pose=fm.Pose(position=fm.Vector3(x=px, y=py, z=pz + 0.05)),
                billboard=True,
                font_size=12.0,
                scale_invariant=True,
                color=fm.Color(r=1.0, g=1.0, b=1.0, a=1.0),
                text=f"{name} h={h * 1000:+.0f} mm",
            )
        )
    entity = fm.SceneEntity(
        timestamp=stamp,
        frame_id=WORLD,
        id=f"{robot}/safety",
        lines=lines,
        spheres=spheres,
        arrows=arrows,
        cubes=plates,
        texts=texts,
    )
    return fm.SceneUpdate(entities=[entity])


def overlay_of(checker, robot: str, t: float) -> fm.SceneUpdate:
    """`safety_overlay` of a `safety.state_checks.SafetyChecker`'s last state: its support polygon,
    measured ZMP, CoM, loaded feet's forces and barrier boundaries coloured by h."""
    polygon, zmp, margin, loaded = checker.view  # of that state: its kinematics are in checker.data
    d = checker.data
    forces = {c: (d.site_xpos[checker.site[c]], w[:3]) for c, w in loaded.items()}
    com = d.subtree_com[1]  # the floating base's subtree: the whole robot
    hs = checker.status["barriers"]
    planes = {
        n: (p, e, hs[n])
        for n, (p, e) in checker.measured.boundary_planes(d, tuple(loaded)).items()
        if n in hs
    }
    return safety_overlay(robot, t, com, polygon, zmp, margin, forces, planes)
