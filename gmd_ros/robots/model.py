"""A humanoid URDF loaded for kinematics: MuJoCo model with a floating base, limits, FK.

Visuals and collisions are dropped before loading (IK needs no meshes, so any URDF loads even if
its meshes are elsewhere); links joined by fixed joints stay separate bodies, so keypoints may
name them.  Joint limits come from the URDF (``<limit lower upper velocity>``).
"""
from __future__ import annotations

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


def _kinematic_xml(urdf_path: str) -> str:
    root = ET.parse(urdf_path).getroot()
    for link in root.findall("link"):
        for tag in ("visual", "collision"):
            for e in link.findall(tag):
                link.remove(e)
    for m in root.findall("mujoco"):
        root.remove(m)
    mj = ET.SubElement(root, "mujoco")
    ET.SubElement(mj, "compiler", fusestatic="false", discardvisual="true", boundmass="1e-3",
                  boundinertia="1e-6", angle="radian")
    return ET.tostring(root, encoding="unicode")


class RobotModel:
    """MuJoCo model of a URDF with a free joint on ``base_link`` and named sites for keypoints.

    ``sites``: ``{site name: (link, offset xyz)}``.  ``joint_names`` are the URDF's movable joints
    in MuJoCo's order (= ``q[7:]``); ``q`` layout: base xyz, base quaternion wxyz, joints.
    """

    def __init__(self, urdf_path: str, base_link: str, sites: dict[str, tuple[str, Sequence[float]]]):
        self.urdf_path = urdf_path
        spec = mujoco.MjSpec.from_string(_kinematic_xml(urdf_path))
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

    def link_tree(self) -> list[tuple[str, str]]:
        """(child link, parent link) pairs of the kinematic tree, for stick drawings."""
        m = self.model
        return [(m.body(b).name, m.body(int(m.body_parentid[b])).name) for b in range(2, m.nbody)]
