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
BASE_LIMIT = (-1e3, 1e3)  # m or rad: the floating base joints
VELOCITY_LIMIT = 50.0  # rad/s or m/s: every joint's URDF velocity limit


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


def _euler_candidates(m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The two (z, y, x) triples of ``R = Rz Ry Rx`` for ``m (..., 3, 3)``: ``|y| <= pi/2`` and
    ``(z + pi, pi - y, x + pi)``."""
    y = -np.arcsin(np.clip(m[..., 2, 0], -1.0, 1.0))
    a = np.stack([np.arctan2(m[..., 1, 0], m[..., 0, 0]), y, np.arctan2(m[..., 2, 1], m[..., 2, 2])], -1)
    b = a + np.array([math.pi, 0.0, math.pi])
    b[..., 1] = math.pi - y
    return a, b


def _nearest(cands, ref: np.ndarray) -> np.ndarray:
    """Of the candidate triples (each shifted by the 2 pi multiples nearest ``ref``), the one nearest ``ref``."""
    best, dist = None, np.inf
    for c in cands:
        c = c + 2 * math.pi * np.round((ref - c) / (2 * math.pi))
        d = float(np.abs(c - ref).sum())
        if d < dist:
            best, dist = c, d
    return best


def continuous_euler_zyx(m: np.ndarray) -> np.ndarray:
    """``(T, 3)`` angles (z, y, x), ``R = Rz Ry Rx``, of rotations ``m (T, 3, 3)`` that change
    continuously: the first frame's ``|y| <= pi/2`` triple, then each frame's triple (of its two,
    see :func:`_euler_candidates`, and their 2 pi shifts) nearest the frame before."""
    a, b = _euler_candidates(m)
    out = np.empty_like(a)
    out[0] = a[0]
    for t in range(1, len(a)):
        out[t] = _nearest((a[t], b[t]), out[t - 1])
    return out


def _rot_zyx(e) -> np.ndarray:
    (cz, cy, cx), (sz, sy, sx) = np.cos(e), np.sin(e)
    return np.array([[cz * cy, cz * sy * sx - sz * cx, cz * sy * cx + sz * sx],
                     [sz * cy, sz * sy * sx + cz * cx, sz * sy * cx - cz * sx],
                     [-sy, cy * sx, cy * cx]])


def _rotation_between(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """The smallest rotation matrix turning unit vector ``u`` onto unit vector ``v``."""
    axis, c = np.cross(u, v), float(np.dot(u, v))
    if c < -1.0 + 1e-9:  # opposite: half a turn about any axis normal to u
        axis = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 1.0, 0.0])
        axis /= np.linalg.norm(axis)
        return 2.0 * np.outer(axis, axis) - np.eye(3)
    k = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    return np.eye(3) + k + k @ k / (1.0 + c)


def _planned_frames(joints_map: np.ndarray):
    """HumanML3D joints (T, 22, 3) and the planned global rotations (T, 22, 3, 3) of each joint."""
    sk.check_array("joints_map", joints_map, (None, sk.NUM_JOINTS, 3))
    j_hml = np.asarray(ros_to_hml(np.asarray(joints_map, dtype=np.float64)))
    local = np.asarray(sk.quat_to_matrix(sk.rotations_from_positions(j_hml, sk.rest_offsets())))
    glob = [local[:, 0]]
    for j in range(1, sk.NUM_JOINTS):
        glob.append(glob[sk.PARENTS[j]] @ local[:, j])
    glob[0] = _pelvis_frame(j_hml)
    return j_hml, np.stack(glob, axis=1)


def _pelvis_frame(j_hml: np.ndarray) -> np.ndarray:
    """(T, 3, 3) pelvis frames (columns: left, up, forward; HumanML3D axes) from long vectors: left
    along the hip line, up along pelvis -> spine3 (the model's short pelvis -> spine1 bone points
    anywhere, and the frame it gives flips from frame to frame)."""
    J = {n: i for i, n in enumerate(sk.JOINT_NAMES)}
    left = j_hml[:, J["left_hip"]] - j_hml[:, J["right_hip"]]
    up = j_hml[:, J["spine3"]] - j_hml[:, J["pelvis"]]
    up = up / np.linalg.norm(up, axis=-1, keepdims=True)
    left = left - (left * up).sum(-1, keepdims=True) * up
    left = left / np.linalg.norm(left, axis=-1, keepdims=True)
    return np.stack([left, up, np.cross(left, up)], axis=-1)


def joint_limits(limits: Optional[dict] = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(lower, upper, velocity)`` per :func:`joint_names` entry, as the avatar URDF declares them."""
    limits = load_limits() if limits is None else limits
    lo, hi = [], []
    for n in joint_names():
        if n in limits:
            a, b = limits[n]
        elif n in BASE_JOINTS:
            a, b = BASE_LIMIT
        elif n.endswith("_length"):
            a, b = LENGTH_LIMIT
        else:  # hip / collar offsets
            a, b = -SIDE_LIMIT, SIDE_LIMIT
        lo.append(a)
        hi.append(b)
    return np.array(lo, float), np.array(hi, float), np.full(len(lo), VELOCITY_LIMIT)


def joint_angles(joints_map: np.ndarray, fps: float = 20.0, limits: Optional[dict] = None,
                 limited: bool = True) -> np.ndarray:
    """``(T, len(joint_names()))`` joint values that put the avatar on ``joints_map (T, 22, 3)``
    (map frame, z up) within the limits its URDF declares (``limits``: default :func:`load_limits`).

    Frame by frame and joint by joint from the pelvis out, each joint is placed from where its
    parent actually is: a bone's length (a hip's or collar's offset) reaches the planned joint,
    and a ball joint takes the planned frame of the joint, swung so that its bone to its (first
    non-side) child points at the planned child, as three angles continuous with the previous frame
    (:func:`continuous_euler_zyx`; the first frame's nearest the middle of the joint's range),
    clamped into its range and to ``VELOCITY_LIMIT / fps`` per frame (the base's angles too).
    Where the plan stays inside the limits the avatar's FK is the plan; where a joint stops at a
    limit its children aim from where it got to, so the miss does not add up along the chain.  ``limited=False``: no limits
    (the FK is the plan; the first frame's angles nearest 0)."""
    j_hml, planned = _planned_frames(joints_map)
    names = joint_names()
    col = {n: i for i, n in enumerate(names)}
    lo, hi, vmax = joint_limits(limits)
    if not limited:
        lo, hi, vmax = np.full_like(lo, -np.inf), np.full_like(hi, np.inf), np.full_like(vmax, np.inf)
    mid = np.where(np.isfinite(lo) & np.isfinite(hi), (np.nan_to_num(lo) + np.nan_to_num(hi)) / 2, 0.0)
    step = vmax / float(fps)
    T = len(j_hml)
    q = np.zeros((T, len(names)))
    q[:, 0:3] = joints_map[:, 0]
    q[:, 3:6] = continuous_euler_zyx(P @ planned[:, 0] @ P.T)
    for t in range(1, T):  # the base turns no faster than the velocity limit either
        q[t, 3:6] = np.clip(q[t, 3:6], q[t - 1, 3:6] - step[3:6], q[t - 1, 3:6] + step[3:6])
    for t in range(T):
        rot = [P.T @ _rot_zyx(q[t, 3:6]) @ P]  # actual frames and positions, HumanML3D axes
        pos = [j_hml[t, 0]]
        for j in range(1, sk.NUM_JOINTS):
            n, par = sk.JOINT_NAMES[j], sk.PARENTS[j]
            want = j_hml[t, j] - pos[par]  # from where the parent is to where the plan puts j
            if j in SIDE_BONES:
                c = [col[f"{n}_{a}"] for a in "xyz"]
                q[t, c] = np.clip(rot[par].T @ want, lo[c], hi[c])
                pos.append(pos[par] + rot[par] @ q[t, c])
            else:
                c = col[f"{n}_length"]
                q[t, c] = np.clip(np.linalg.norm(want), lo[c], hi[c])
                pos.append(pos[par] + rot[par] @ (sk.RAW_OFFSETS[j] * q[t, c]))
            if not sk.CHILDREN[j]:
                rot.append(rot[par])
                continue
            goal = planned[t, j]
            kid = next(k for k in sk.CHILDREN[j] if k not in SIDE_BONES)
            aim, now = j_hml[t, kid] - pos[j], goal @ sk.RAW_OFFSETS[kid]
            if np.linalg.norm(aim) > 1e-9:  # swing the planned frame so its bone to ``kid`` points there
                goal = _rotation_between(now, aim / np.linalg.norm(aim)) @ goal
            c = [col[f"{n}_r{a}"] for a in "zyx"]
            ref = q[t - 1, c] if t else mid[c]
            e = _nearest(_euler_candidates(rot[par].T @ goal), ref)
            a, b = lo[c], hi[c]
            if t:
                a, b = np.maximum(a, ref - step[c]), np.minimum(b, ref + step[c])
            q[t, c] = np.clip(e, a, b)
            rot.append(rot[par] @ _rot_zyx(q[t, c]))
    return q


def forward_kinematics(q: np.ndarray) -> np.ndarray:
    """``(T, 22, 3)`` map-frame joint positions of the avatar at joint values ``q`` (:func:`joint_names`)."""
    names = joint_names()
    col = {n: i for i, n in enumerate(names)}
    T = len(q)
    pos = np.zeros((T, sk.NUM_JOINTS, 3))
    for t in range(T):
        rot = [P.T @ _rot_zyx(q[t, 3:6]) @ P]  # the pelvis frame in HumanML3D axes
        p = [ros_to_hml(q[t, 0:3])]
        for j in range(1, sk.NUM_JOINTS):
            n, par = sk.JOINT_NAMES[j], sk.PARENTS[j]
            if j in SIDE_BONES:
                off = q[t, [col[f"{n}_{a}"] for a in "xyz"]]
            else:
                off = sk.RAW_OFFSETS[j] * q[t, col[f"{n}_length"]]
            p.append(p[par] + rot[par] @ off)
            rot.append(rot[par] @ _rot_zyx(q[t, [col[f"{n}_r{a}"] for a in "zyx"]]) if sk.CHILDREN[j] else rot[par])
        pos[t] = np.stack([hml[[2, 0, 1]] for hml in p])
    return pos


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
            ET.SubElement(el, "limit", lower=f"{lo:.6f}", upper=f"{hi:.6f}", effort="100",
                          velocity=f"{VELOCITY_LIMIT:g}")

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
    b.chain([(n, AXES[a]) for n, a in zip(BASE_JOINTS[:3], "xyz")], root_link, "base_translation", "prismatic",
            BASE_LIMIT)
    b.link("base_translation")
    b.chain([("base_yaw", AXES["z"]), ("base_pitch", AXES["y"]), ("base_roll", AXES["x"])],
            "base_translation", "pelvis_map", "revolute", BASE_LIMIT)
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
LIMIT_PERCENTILE = 0.5


def _limit_motions(num: int, seed: int):
    """Map-frame joints of ``num`` procedural motions and of the real mocap clips in
    ``data_real/cmu`` of a checkout (those present)."""
    import glob

    from gmd_ros.data.synth import generate_motion
    from gmd_ros.frames import hml_to_ros

    for k in range(num):
        yield np.asarray(hml_to_ros(generate_motion(seed, k)[0]), dtype=np.float64)
    cmu = os.path.join(os.path.dirname(os.path.dirname(CONFIG_DIR)), "data_real", "cmu")
    if os.path.isdir(cmu):
        from gmd_ros.data.bvh_import import import_clip

        for amc in sorted(glob.glob(os.path.join(cmu, "*.amc"))):
            asf = os.path.join(cmu, os.path.basename(amc).split("_")[0] + ".asf")
            yield np.asarray(hml_to_ros(import_clip(amc, asf=asf)), dtype=np.float64)


def _canonical_angles(joints_map: np.ndarray) -> np.ndarray:
    """``(T, 3 * ball joints)`` each ball joint's local rotation as its ``|y| <= pi/2`` triple, in
    the order of the ``_rz, _ry, _rx`` entries of :func:`joint_names`."""
    _, planned = _planned_frames(joints_map)
    cols = [_euler_candidates(np.swapaxes(planned[:, sk.PARENTS[j]], -1, -2) @ planned[:, j])[0]
            for j in ball_joints()]
    return np.concatenate(cols, axis=-1)


def compute_limits(num: int = 300, seed: int = 0, margin: float = LIMIT_MARGIN,
                   share: float = LIMIT_PERCENTILE) -> dict:
    """Revolute limits from ``num`` procedural motions (:func:`gmd_ros.data.synth.generate_motion`)
    and the real mocap clips of ``data_real/cmu``: per joint the ``share`` and ``100 - share``
    percentiles of each frame's angles (the triple with ``|y| <= pi/2``, in (-pi, pi]; the rest are
    the procedural motions' degenerate frames), widened by ``margin`` radians on each side and kept
    within [-pi, pi]."""
    names = joint_names()
    rev = [i for i, n in enumerate(names) if n.endswith(("_rz", "_ry", "_rx"))]
    q = np.concatenate([_canonical_angles(joints) for joints in _limit_motions(num, seed)])
    lo, hi = np.percentile(q, share, axis=0), np.percentile(q, 100 - share, axis=0)
    lo, hi = np.maximum(lo - margin, -math.pi), np.minimum(hi + margin, math.pi)
    return {names[i]: (round(float(a), 4), round(float(b), 4)) for i, a, b in zip(rev, lo, hi)}


def write_limits(path: str = LIMITS_PATH, num: int = 300, seed: int = 0) -> dict:
    limits = compute_limits(num, seed)
    doc = {
        "how": (f"python -m gmd_ros.robots.avatar --limits --num {num} --seed {seed}: the {LIMIT_PERCENTILE} "
                f"and {100 - LIMIT_PERCENTILE} percentiles of each "
                f"revolute joint over every frame of {num} procedural motions (gmd_ros.data.synth, seed "
                f"{seed}) and the real mocap clips of data_real/cmu (per frame the angles with |y| <= pi/2), "
                f"widened by {math.degrees(LIMIT_MARGIN):.0f} degrees on each side and clipped to [-pi, pi]. "
                "Radians. Base joints and bone lengths are not limited by the data."),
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
