"""The avatar: a URDF of the 22-joint skeleton and the joint angles of a planned motion.

Structure (``avatar_urdf()``), all lengths in metres:

- Floating base from the root link (``map`` by default, so robot_state_publisher's TF hangs off
  the map frame): prismatic ``base_x``, ``base_y``, ``base_z`` (map axes), then revolute
  ``base_yaw`` (z), ``base_pitch`` (y), ``base_roll`` (x): the pelvis pose in the map frame.  A
  fixed joint then turns into the skeleton's HumanML3D axes (y up, facing +z).
- Every joint with children is a ball joint made of three revolute joints ``<joint>_rz``,
  ``<joint>_ry``, ``<joint>_rx`` about the parent's z, y, x axes: ``R = Rz Ry Rx``, the order of
  the BVH export (:func:`gmd_ros.motion.export.write_bvh`).  Leaves (feet, head, wrists) carry no
  rotation.
- Bone lengths: the planned skeleton's bones change length from frame to frame (the motion model
  predicts positions; the upper body's bones vary by several cm).  So each bone is a prismatic
  ``<joint>_length`` along its rest direction, and the hips and collars (side bones of the pelvis
  and the chest, whose direction the parent's rotation does not fix) are prismatic
  ``<joint>_x|_y|_z`` offsets in the parent frame.  With these, FK reproduces the planned joints.
- Visuals: a sphere per joint and a box along each bone (its reference length).

Revolute limits are "from the data": ``config/robots/avatar_limits.yaml``, computed by
``python -m gmd_ros.robots.avatar --limits`` from procedural motions (:mod:`gmd_ros.data.synth`).
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import xml.etree.ElementTree as ET
from typing import Optional

import numpy as np
import yaml

from gmd_ros.frames import ros_to_hml
from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.export import _euler_zyx_degrees
from gmd_ros.robots.config import CONFIG_DIR

LIMITS_PATH = os.path.join(CONFIG_DIR, "avatar_limits.yaml")
# HumanML3D axes -> ROS map axes: ros = P @ hml (ROS x, y, z = HumanML3D z, x, y)
P = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
SIDE_BONES = (1, 2, 13, 14)  # hips, collars: offsets free in the parent frame
BASE_JOINTS = ["base_x", "base_y", "base_z", "base_yaw", "base_pitch", "base_roll"]
LENGTH_LIMIT = (0.0, 1.5)  # m: prismatic bone lengths (not from the data, see module doc)
SIDE_LIMIT = 1.0  # m: |hip / collar offset| per axis


def ball_joints() -> list[int]:
    """Skeleton joints with children (the ball joints), root excluded."""
    return [j for j in range(1, sk.NUM_JOINTS) if sk.CHILDREN[j]]


def joint_names() -> list[str]:
    """The avatar's movable joints in the order of :func:`joint_angles`' columns."""
    names = list(BASE_JOINTS)
    for j in range(1, sk.NUM_JOINTS):
        n = sk.JOINT_NAMES[j]
        names += [f"{n}_{a}" for a in "xyz"] if j in SIDE_BONES else [f"{n}_length"]
        if sk.CHILDREN[j]:
            names += [f"{n}_rz", f"{n}_ry", f"{n}_rx"]
    return names


def load_limits(path: str = LIMITS_PATH) -> dict[str, tuple[float, float]]:
    """``{revolute joint name: (lower, upper)}`` radians from the limits YAML."""
    with open(path) as f:
        raw = yaml.safe_load(f)
    return {k: (float(v[0]), float(v[1])) for k, v in raw["limits"].items()}


# ----------------------------------------------------------------------------- angles


def _euler_zyx(m: np.ndarray) -> np.ndarray:
    """(..., 3, 3) -> (..., 3) radians (z, y, x) with R = Rz Ry Rx."""
    return np.radians(_euler_zyx_degrees(sk.matrix_to_quat(m)))


def joint_angles(joints_map: np.ndarray) -> np.ndarray:
    """``(T, len(joint_names()))`` joint values that put the avatar on ``joints_map (T, 22, 3)``.

    Map frame, z up.  Revolute angles are unwrapped over time (no 2 pi jumps between frames).
    """
    sk.check_array("joints_map", joints_map, (None, sk.NUM_JOINTS, 3))
    j_hml = np.asarray(ros_to_hml(np.asarray(joints_map, dtype=np.float64)))
    quats = sk.rotations_from_positions(j_hml, sk.rest_offsets())
    local = sk.quat_to_matrix(quats)  # (T, 22, 3, 3)
    glob = [local[:, 0]]
    for j in range(1, sk.NUM_JOINTS):
        glob.append(glob[sk.PARENTS[j]] @ local[:, j])
    base_rot = P @ glob[0] @ P.T
    cols = [joints_map[:, 0, 0], joints_map[:, 0, 1], joints_map[:, 0, 2], *_euler_zyx(base_rot).T]
    for j in range(1, sk.NUM_JOINTS):
        p = sk.PARENTS[j]
        bone = np.einsum("tji,tj->ti", glob[p], j_hml[:, j] - j_hml[:, p])  # parent frame
        cols += list(bone.T) if j in SIDE_BONES else [np.linalg.norm(bone, axis=-1)]
        if sk.CHILDREN[j]:
            cols += list(_euler_zyx(local[:, j]).T)
    q = np.stack(cols, axis=-1)
    rev = [i for i, n in enumerate(joint_names()) if n.endswith(("_rz", "_ry", "_rx")) or n in BASE_JOINTS[3:]]
    q[:, rev] = np.unwrap(q[:, rev], axis=0)
    return q


# ----------------------------------------------------------------------------- URDF


def _rpy(m: np.ndarray) -> str:
    z, y, x = _euler_zyx(m[None])[0]
    return f"{x:.9f} {y:.9f} {z:.9f}"  # URDF rpy: R = Rz(yaw) Ry(pitch) Rx(roll)


def _xyz(v) -> str:
    return " ".join(f"{float(x):.6f}" for x in v)


class _Builder:
    def __init__(self, name: str, root_link: str, limits: dict[str, tuple[float, float]]):
        self.robot = ET.Element("robot", name=name)
        self.limits = limits
        mat = ET.SubElement(self.robot, "material", name="avatar")
        ET.SubElement(mat, "color", rgba="0.3 0.5 0.9 1")
        self.link(root_link)

    def link(self, name: str, sphere: float = 0.0, box: Optional[tuple] = None):
        el = ET.SubElement(self.robot, "link", name=name)
        if sphere:
            self._visual(el, "0 0 0", "0 0 0", ("sphere", {"radius": f"{sphere}"}))
        if box is not None:
            xyz, rpy, size = box
            self._visual(el, xyz, rpy, ("box", {"size": size}))
        return el

    @staticmethod
    def _visual(link, xyz, rpy, geom):
        v = ET.SubElement(link, "visual")
        ET.SubElement(v, "origin", xyz=xyz, rpy=rpy)
        ET.SubElement(ET.SubElement(v, "geometry"), geom[0], **geom[1])
        ET.SubElement(v, "material", name="avatar")

    def joint(self, name, kind, parent, child, axis=None, xyz="0 0 0", rpy="0 0 0", limit=None):
        el = ET.SubElement(self.robot, "joint", name=name, type=kind)
        ET.SubElement(el, "parent", link=parent)
        ET.SubElement(el, "child", link=child)
        ET.SubElement(el, "origin", xyz=xyz, rpy=rpy)
        if axis is not None:
            ET.SubElement(el, "axis", xyz=axis)
        if limit is not None:
            lo, hi = self.limits.get(name, limit)
            ET.SubElement(el, "limit", lower=f"{lo:.6f}", upper=f"{hi:.6f}", effort="100", velocity="50")

    def chain(self, names_axes, parent, last_child, kind, limit):
        """Joints in series; intermediate links are named after the joints."""
        for k, (name, axis) in enumerate(names_axes):
            child = last_child if k == len(names_axes) - 1 else f"{name}_link"
            if child != last_child:
                self.link(child)
            self.joint(name, kind, parent, child, axis=axis, limit=limit)
            parent = child


AXES = {"x": "1 0 0", "y": "0 1 0", "z": "0 0 1"}


def _bone_box(j: int) -> tuple:
    """Visual box along the bone from joint j towards its first child (in j's link frame)."""
    c = sk._MULTI_CHILD_FRAMES[j][0] if j in sk._MULTI_CHILD_FRAMES else sk.CHILDREN[j][0]
    d = sk.RAW_OFFSETS[c] * sk.BONE_LENGTHS[c]
    length = float(np.linalg.norm(d))
    rot = sk.quat_to_matrix(sk.quat_between(np.array([0.0, 0.0, 1.0]), d / length))
    return (_xyz(d / 2), _rpy(rot), f"0.04 0.04 {length:.4f}")


def avatar_urdf(root_link: str = "map", name: str = "gmd_avatar",
                limits: Optional[dict[str, tuple[float, float]]] = None) -> str:
    """The avatar URDF as a string (module doc); ``limits`` default to :func:`load_limits`."""
    b = _Builder(name, root_link, load_limits() if limits is None else limits)
    big = (-1e3, 1e3)
    b.chain([(n, AXES[a]) for n, a in zip(BASE_JOINTS[:3], "xyz")], root_link, "base_translation", "prismatic", big)
    b.link("base_translation")
    b.chain([("base_yaw", AXES["z"]), ("base_pitch", AXES["y"]), ("base_roll", AXES["x"])],
            "base_translation", "pelvis_map", "revolute", (-1e3, 1e3))
    b.link("pelvis_map")
    b.link("pelvis", sphere=0.05, box=_bone_box(0))
    b.joint("pelvis_axes", "fixed", "pelvis_map", "pelvis", rpy=_rpy(P))
    for j in range(1, sk.NUM_JOINTS):
        n, p = sk.JOINT_NAMES[j], sk.JOINT_NAMES[sk.PARENTS[j]]
        end = f"{n}_offset" if sk.CHILDREN[j] else n
        if j in SIDE_BONES:
            b.chain([(f"{n}_{a}", AXES[a]) for a in "xyz"], p, end, "prismatic", (-SIDE_LIMIT, SIDE_LIMIT))
        else:
            b.joint(f"{n}_length", "prismatic", p, end, axis=_xyz(sk.RAW_OFFSETS[j]), limit=LENGTH_LIMIT)
        if sk.CHILDREN[j]:
            b.link(end)
            b.chain([(f"{n}_r{a}", AXES[a]) for a in "zyx"], end, n, "revolute", (-math.pi, math.pi))
        b.link(n, sphere=0.035, box=_bone_box(j) if sk.CHILDREN[j] else None)
    ET.indent(b.robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(b.robot, encoding="unicode") + "\n"


# ----------------------------------------------------------------------------- limits from the data

LIMIT_MARGIN = math.radians(15.0)


def compute_limits(num: int = 300, seed: int = 0, margin: float = LIMIT_MARGIN) -> dict:
    """Revolute limits from ``num`` procedural motions (:func:`gmd_ros.data.synth.generate_motion`):
    per joint the min / max angle over every frame, widened by ``margin`` radians on each side and
    kept within [-pi, pi] (angles are taken without unwrapping, so each lies in (-pi, pi])."""
    from gmd_ros.data.synth import generate_motion
    from gmd_ros.frames import hml_to_ros

    names = joint_names()
    rev = [i for i, n in enumerate(names) if n.endswith(("_rz", "_ry", "_rx"))]
    lo = np.full(len(rev), np.inf)
    hi = np.full(len(rev), -np.inf)
    for k in range(num):
        joints, _, _ = generate_motion(seed, k)
        q = _wrapped(joint_angles(np.asarray(hml_to_ros(joints))))[:, rev]
        lo, hi = np.minimum(lo, q.min(0)), np.maximum(hi, q.max(0))
    lo, hi = np.maximum(lo - margin, -math.pi), np.minimum(hi + margin, math.pi)
    return {names[i]: (round(float(a), 4), round(float(b), 4)) for i, a, b in zip(rev, lo, hi)}


def _wrapped(q: np.ndarray) -> np.ndarray:
    return (q + math.pi) % (2 * math.pi) - math.pi


def write_limits(path: str = LIMITS_PATH, num: int = 300, seed: int = 0) -> dict:
    limits = compute_limits(num, seed)
    doc = {
        "how": (f"python -m gmd_ros.robots.avatar --limits --num {num} --seed {seed}: min / max of each "
                f"revolute joint over every frame of {num} procedural motions (gmd_ros.data.synth, seed "
                f"{seed}), widened by {math.degrees(LIMIT_MARGIN):.0f} degrees on each side and clipped to "
                "[-pi, pi]. Radians. Base joints and bone lengths are not limited by the data."),
        "limits": {k: [v[0], v[1]] for k, v in limits.items()},
    }
    with open(path, "w") as f:
        yaml.safe_dump(doc, f, sort_keys=False, width=100, default_flow_style=None)
    return limits


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description="Write the avatar URDF or recompute its joint limits.")
    ap.add_argument("--urdf", help="write the avatar URDF here")
    ap.add_argument("--root-link", default="map")
    ap.add_argument("--limits", action="store_true", help=f"recompute {LIMITS_PATH}")
    ap.add_argument("--num", type=int, default=300)
    ap.add_argument("--seed", type=int, default=0)
    a = ap.parse_args(argv)
    if a.limits:
        write_limits(num=a.num, seed=a.seed)
        print("wrote", LIMITS_PATH)
    if a.urdf:
        with open(a.urdf, "w") as f:
            f.write(avatar_urdf(root_link=a.root_link))
        print("wrote", a.urdf)
    return 0


if __name__ == "__main__":
    sys.exit(main())
