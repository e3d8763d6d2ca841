"""A humanoid URDF loaded for kinematics: MuJoCo model with a floating base, limits, FK.

Visuals and collisions are dropped before loading (IK needs no meshes, so any URDF loads even if
its meshes are elsewhere); links joined by fixed joints stay separate bodies, so keypoints may
name them.  Joint limits come from the URDF (``<limit lower upper velocity>``).
"""
from __future__ import annotations

import os
import warnings
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from typing import Sequence

import mujoco
import numpy as np


@dataclass(frozen=True)
class JointLimits:
    lower: np.ndarray  # (n,) rad or m
    upper: np.ndarray
    velocity: np.ndarray  # (n,) rad/s or m/s (inf where the URDF gives none)


def read_urdf_joints(urdf_path: str) -> dict[str, dict]:
    """``{joint name: {type, lower, upper, velocity}}`` for the movable joints of a URDF."""
    try:
        root = ET.parse(urdf_path).getroot()
    except ET.ParseError as e:
        raise ValueError(f"{urdf_path}: not valid XML ({e})") from e
    if root.tag != "robot":
        raise ValueError(f"{urdf_path}: the root element must be <robot>, got <{root.tag}>")
    out = {}
    for j in root.findall("joint"):
        kind = j.get("type")
        if kind not in ("revolute", "prismatic", "continuous"):
            continue
        lim = j.find("limit")
        get = (lambda k, d: float(lim.get(k, d))) if lim is not None else (lambda k, d: float(d))
        lo, hi = (get("lower", "-inf"), get("upper", "inf")) if kind != "continuous" else (-np.inf, np.inf)
        out[j.get("name")] = dict(type=kind, lower=lo, upper=hi, velocity=get("velocity", "inf"))
    return out


@dataclass(frozen=True)
class ContactGeometry:
    """The collision geometry of a link (and of the links fixed to it) as points in the link
    frame: a point ``p`` with radius ``r`` touches the floor at ``z(p) - r`` (spheres: their centre
    and radius; boxes and meshes: the vertices of their convex hull, radius 0)."""

    points: np.ndarray  # (K, 3)
    radii: np.ndarray  # (K,)
    skipped: tuple = ()  # collision meshes that could not be read (why), left out


def _origin(el) -> np.ndarray:
    """4x4 transform of a URDF ``<origin xyz rpy>`` (R = Rz(yaw) Ry(pitch) Rx(roll))."""
    t = np.eye(4)
    if el is None:
        return t
    r, p, y = (float(v) for v in el.get("rpy", "0 0 0").split())
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    t[:3, :3] = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]]) @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]]) \
        @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    t[:3, 3] = [float(v) for v in el.get("xyz", "0 0 0").split()]
    return t


def _geometry_points(geom, urdf_dir: str) -> tuple[np.ndarray, np.ndarray, str]:
    """(points, radii, why skipped or '') of one URDF ``<geometry>`` in its own frame."""
    g = geom[0] if len(geom) else None
    if g is None:
        return np.zeros((0, 3)), np.zeros(0), ""
    if g.tag == "sphere":
        return np.zeros((1, 3)), np.array([float(g.get("radius"))]), ""
    if g.tag == "box":
        half = np.array([float(v) for v in g.get("size").split()]) / 2
        corners = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)]) * half
        return corners, np.zeros(8), ""
    if g.tag == "cylinder":
        r, h = float(g.get("radius")), float(g.get("length"))
        a = np.linspace(0, 2 * np.pi, 16, endpoint=False)
        rim = np.stack([r * np.cos(a), r * np.sin(a), np.zeros_like(a)], -1)
        pts = np.concatenate([rim + [0, 0, -h / 2], rim + [0, 0, h / 2]])
        return pts, np.zeros(len(pts)), ""
    if g.tag == "mesh":
        fn = g.get("filename", "")
        path = fn[len("file://"):] if fn.startswith("file://") else fn
        path = path if os.path.isabs(path) else os.path.join(urdf_dir, path)
        if "://" in path or not os.path.isfile(path):
            return np.zeros((0, 3)), np.zeros(0), f"{fn}: not found"
        import trimesh

        try:
            hull = trimesh.load(path, force="mesh").convex_hull
        except Exception as e:  # noqa: BLE001 -- an unreadable mesh is reported by the caller
            return np.zeros((0, 3)), np.zeros(0), f"{fn}: {type(e).__name__}: {e}"
        scale = np.array([float(v) for v in g.get("scale", "1 1 1").split()])
        pts = np.asarray(hull.vertices) * scale
        return pts, np.zeros(len(pts)), ""
    return np.zeros((0, 3)), np.zeros(0), f"<{g.tag}>: unknown geometry"


def contact_geometry(urdf_path: str, link: str) -> ContactGeometry:
    """The collision geometry of ``link`` and of every link fixed to it (module doc of
    :class:`ContactGeometry`), in ``link``'s frame.  Unreadable meshes are left out with a warning."""
    root = ET.parse(urdf_path).getroot()
    links = {el.get("name"): el for el in root.findall("link")}
    if link not in links:
        raise ValueError(f"{urdf_path}: no link {link!r}")
    fixed = {}
    for j in root.findall("joint"):
        if j.get("type") == "fixed":
            fixed.setdefault(j.find("parent").get("link"), []).append((j.find("child").get("link"), _origin(j.find("origin"))))
    pts, rad, skipped = [], [], []
    todo = [(link, np.eye(4))]
    while todo:
        name, tf = todo.pop()
        for c in links[name].findall("collision"):
            p, r, why = _geometry_points(c.find("geometry"), os.path.dirname(urdf_path))
            if why:
                skipped.append(f"{name}: {why}")
            t = tf @ _origin(c.find("origin"))
            pts.append(p @ t[:3, :3].T + t[:3, 3])
            rad.append(r)
        todo += [(child, tf @ t) for child, t in fixed.get(name, [])]
    if skipped:
        warnings.warn(f"{urdf_path}: collision geometry of {link!r} left out: {'; '.join(skipped)}", stacklevel=2)
    return ContactGeometry(np.concatenate(pts) if pts else np.zeros((0, 3)),
                           np.concatenate(rad) if rad else np.zeros(0), tuple(skipped))


def floor_candidates(geom: ContactGeometry, max_pitch: float = 0.8, max_roll: float = 0.5,
                     spacing: float = 0.015) -> np.ndarray:
    """Indices of the points of ``geom`` that can be its lowest: for each foot orientation on a grid
    of pitch in [-max_pitch, max_pitch] and roll in [-max_roll, max_roll] (rad), the lowest point;
    then thinned so that no two kept points lie closer than ``spacing`` (m)."""
    if not len(geom.points):
        return np.zeros(0, int)
    keep = set()
    for p in np.linspace(-max_pitch, max_pitch, 17):
        for r in np.linspace(-max_roll, max_roll, 11):
            cp, sp, cr, sr = np.cos(p), np.sin(p), np.cos(r), np.sin(r)
            # z row of Ry(p) Rx(r)
            z = geom.points @ np.array([-sp, cp * sr, cp * cr]) - geom.radii
            keep.add(int(np.argmin(z)))
    order = sorted(keep, key=lambda i: geom.points[i, 2] - geom.radii[i])
    out: list[int] = []
    for i in order:
        if all(np.linalg.norm(geom.points[i] - geom.points[k]) >= spacing for k in out):
            out.append(i)
    return np.array(sorted(out), int)


def _kinematic_xml(urdf_path: str, collisions: bool = False) -> str:
    """The URDF as MuJoCo reads it: visuals dropped, collisions too unless ``collisions`` (their
    meshes are then read from beside the URDF)."""
    root = ET.parse(urdf_path).getroot()
    for link in root.findall("link"):
        for tag in ("visual",) if collisions else ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for m in root.findall("mujoco"):
        root.remove(m)
    mj = ET.SubElement(root, "mujoco")
    extra = {"meshdir": os.path.dirname(os.path.abspath(urdf_path)), "strippath": "false"} if collisions else {}
    ET.SubElement(mj, "compiler", fusestatic="false", discardvisual="true", boundmass="1e-3",
                  boundinertia="1e-6", angle="radian", **extra)
    return ET.tostring(root, encoding="unicode")


class RobotModel:
    """MuJoCo model of a URDF with a free joint on ``base_link`` and named sites for keypoints.

    ``sites``: ``{site name: (link, offset xyz)}``; ``collisions``: keep the collision geometry
    (its meshes read from beside the URDF).  ``joint_names`` are the URDF's movable joints
    in MuJoCo's order (= ``q[7:]``); ``q`` layout: base xyz, base quaternion wxyz, joints.
    """

    def __init__(self, urdf_path: str, base_link: str, sites: dict[str, tuple[str, Sequence[float]]],
                 collisions: bool = False):
        self.urdf_path = urdf_path
        spec = mujoco.MjSpec.from_string(_kinematic_xml(urdf_path, collisions=collisions))
        bodies = {b.name: b for b in spec.bodies}
        root = spec.worldbody.first_body()
        if root is None or root.name != base_link:
            raise ValueError(f"{urdf_path}: base_link {base_link!r} must be the URDF's root link "
                             f"(got {None if root is None else root.name!r})")
        root.add_freejoint(name="floating_base")
        for name, (link, offset) in sites.items():
            if link not in bodies:
                raise ValueError(f"{urdf_path}: no link {link!r} (keypoint {name!r})")
            bodies[link].add_site(name=name, pos=list(map(float, offset)))
        self.model = spec.compile()
        self.data = mujoco.MjData(self.model)
        urdf = read_urdf_joints(urdf_path)
        names = [self.model.joint(i).name for i in range(1, self.model.njnt)]
        missing = [n for n in names if n not in urdf]
        if missing:
            raise ValueError(f"{urdf_path}: joints without a URDF entry: {missing}")
        self.joint_names = names
        self.limits = JointLimits(lower=np.array([urdf[n]["lower"] for n in names]),
                                  upper=np.array([urdf[n]["upper"] for n in names]),
                                  velocity=np.array([urdf[n]["velocity"] for n in names]))
        self.site_names = list(sites)

    @property
    def num_joints(self) -> int:
        return len(self.joint_names)

    def site_positions(self, q: np.ndarray) -> np.ndarray:
        """``(T, S, 3)`` world positions of the sites for configurations ``q (T, 7 + n)``."""
        q = np.atleast_2d(q)
        out = np.empty((q.shape[0], len(self.site_names), 3))
        ids = [self.model.site(n).id for n in self.site_names]
        for t in range(q.shape[0]):
            self.data.qpos[:] = q[t]
            mujoco.mj_kinematics(self.model, self.data)
            out[t] = self.data.site_xpos[ids]
        return out

    def body_positions(self, q: np.ndarray, names: Sequence[str]) -> np.ndarray:
        """``(T, B, 3)`` world positions of the named links' origins."""
        q = np.atleast_2d(q)
        ids = [self.model.body(n).id for n in names]
        out = np.empty((q.shape[0], len(ids), 3))
        for t in range(q.shape[0]):
            self.data.qpos[:] = q[t]
            mujoco.mj_kinematics(self.model, self.data)
            out[t] = self.data.xpos[ids]
        return out

    def body_poses(self, q: np.ndarray, names: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
        """World positions ``(T, B, 3)`` and rotation matrices ``(T, B, 3, 3)`` of the named links."""
        q = np.atleast_2d(q)
        ids = [self.model.body(n).id for n in names]
        pos, rot = np.empty((q.shape[0], len(ids), 3)), np.empty((q.shape[0], len(ids), 3, 3))
        for t in range(q.shape[0]):
            self.data.qpos[:] = q[t]
            mujoco.mj_kinematics(self.model, self.data)
            pos[t], rot[t] = self.data.xpos[ids], self.data.xmat[ids].reshape(-1, 3, 3)
        return pos, rot

    def link_tree(self) -> list[tuple[str, str]]:
        """(child link, parent link) pairs of the kinematic tree, for stick drawings."""
        m = self.model
        return [(m.body(b).name, m.body(int(m.body_parentid[b])).name) for b in range(2, m.nbody)]
