"""What a robot or the avatar publishes for a plan (no ROS): URDF text and joint sequences.

- ``describe(robot, root_link)``: the ``robot_description`` URDF.  For the avatar, the generated
  URDF; for a robot, its URDF with a floating base in front of the base link (``gmd_base_x``,
  ``_y``, ``_z``, ``_yaw``, ``_pitch``, ``_roll`` from ``root_link``, R = Rz Ry Rx, as the avatar's)
  and its relative mesh paths made absolute (``file://``), so robot_state_publisher + rviz show
  it on the map without a separate TF.
- ``joint_sequence(joints, robot, yaw)``: the joint states (floating base + joints, for
  robot_state_publisher) and the trajectory joints (for a JointTrajectoryController: a robot's own
  joints; the floating base travels as ``base_position`` / ``base_orientation``), with the plan's
  figures: limits and tracking (:mod:`gmd_ros.robots.quality`) and, for a robot, self-collisions
  and balance (:mod:`gmd_ros.robots.balance`).
"""
from __future__ import annotations

import os
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from gmd_ros.motion import skeleton as sk
from gmd_ros.robots import avatar, balance, quality
from gmd_ros.robots.retarget import Retargeter
from gmd_ros.types import FPS

BASE_PREFIX = "gmd_base_"
BASE_AXES = [("x", "prismatic", "1 0 0"), ("y", "prismatic", "0 1 0"), ("z", "prismatic", "0 0 1"),
             ("yaw", "revolute", "0 0 1"), ("pitch", "revolute", "0 1 0"), ("roll", "revolute", "1 0 0")]


@dataclass
class JointSequence:
    fps: int
    state_names: list[str]
    state_positions: np.ndarray  # (T, n_state)
    state_velocities: np.ndarray
    trajectory_names: list[str]
    trajectory_positions: np.ndarray  # (T, n_traj)
    trajectory_velocities: np.ndarray
    lower: np.ndarray  # (n_traj,) limits of the trajectory joints
    upper: np.ndarray
    velocity_limit: np.ndarray
    base_position: Optional[np.ndarray] = None  # (T, 3) robots only
    base_orientation: Optional[np.ndarray] = None  # (T, 4) w, x, y, z
    figures: dict = field(default_factory=dict)  # per-plan checks (quality, balance), name -> number

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.trajectory_positions.shape[0]) / float(self.fps)

    def configuration(self, frame: int) -> Optional[np.ndarray]:
        """A robot's configuration at ``frame``: base position, base orientation (wxyz) and joint
        positions, as the retargeting's IK holds it; None for the avatar (no IK state)."""
        if self.base_position is None:
            return None
        return np.concatenate([self.base_position[frame], self.base_orientation[frame],
                               self.trajectory_positions[frame]])


def add_floating_base(urdf_xml: str, base_link: str, root_link: str = "map", urdf_dir: str = "") -> str:
    """The URDF with the six ``gmd_base_*`` joints from ``root_link`` to ``base_link`` (module doc)."""
    root = ET.fromstring(urdf_xml)
    if root.find(f"link[@name='{base_link}']") is None:
        raise ValueError(f"URDF has no link {base_link!r}")
    if urdf_dir:
        for mesh in root.iter("mesh"):
            fn = mesh.get("filename", "")
            if fn and "://" not in fn and not os.path.isabs(fn):
                mesh.set("filename", "file://" + os.path.normpath(os.path.join(urdf_dir, fn)))
    parent = root_link
    ET.SubElement(root, "link", name=root_link)
    for k, (axis, kind, xyz) in enumerate(BASE_AXES):
        child = base_link if k == len(BASE_AXES) - 1 else f"{BASE_PREFIX}{axis}_link"
        if child != base_link:
            ET.SubElement(root, "link", name=child)
        j = ET.SubElement(root, "joint", name=f"{BASE_PREFIX}{axis}", type=kind)
        ET.SubElement(j, "parent", link=parent)
        ET.SubElement(j, "child", link=child)
        ET.SubElement(j, "axis", xyz=xyz)
        ET.SubElement(j, "limit", lower="-1000", upper="1000", effort="0", velocity="1000")
        parent = child
    return ET.tostring(root, encoding="unicode")


def base_joint_values(position: np.ndarray, orientation_wxyz: np.ndarray) -> np.ndarray:
    """(T, 6) x, y, z, yaw, pitch, roll (R = Rz Ry Rx, unwrapped over time) of a base pose path."""
    m = sk.quat_to_matrix(np.asarray(orientation_wxyz, dtype=np.float64))
    zyx = avatar._euler_zyx(m)
    return np.concatenate([position, np.unwrap(zyx, axis=0)], axis=-1)


class RobotOutput:
    """``robot``: 'avatar', 'g1', 'h1' or a robot YAML path; builds descriptions and sequences."""

    def __init__(self, robot: str, root_link: str = "map"):
        self.robot, self.root_link = robot, root_link
        self.retargeter = None if robot == "avatar" else Retargeter(robot)
        self.balance, self.balance_error = None, ""
        if self.retargeter is not None:
            try:  # a URDF whose collision meshes MuJoCo cannot read still retargets, without these figures
                self.balance = balance.for_retargeter(self.retargeter)
            except Exception as e:  # noqa: BLE001 -- reported by the caller (balance_error)
                self.balance_error = f"no balance figures for {robot}: {type(e).__name__}: {e}"

    def describe(self) -> str:
        if self.retargeter is None:
            return avatar.avatar_urdf(root_link=self.root_link)
        cfg = self.retargeter.cfg
        with open(cfg.urdf) as f:
            text = f.read()
        return add_floating_base(text, cfg.base_link, self.root_link, os.path.dirname(cfg.urdf))

    def joint_sequence(self, joints: np.ndarray, yaw=None, fps: int = FPS, should_cancel=None,
                       start: Optional[np.ndarray] = None) -> JointSequence:
        """Joint states and trajectory of a plan's ``joints (T, 22, 3)`` (map frame); a robot's
        retargeting stops with :class:`~gmd_ros.robots.retarget.Cancelled` once ``should_cancel()``.
        ``start``: a robot's configuration at the first frame (:meth:`JointSequence.configuration`
        of the motion this one continues); the avatar has none."""
        if self.retargeter is None:
            q = avatar.joint_angles(joints, fps)
            v = _velocities(q, fps)
            names = avatar.joint_names()
            lo, hi, vmax = avatar.joint_limits()
            figures = quality.limit_figures(q, v, lo, hi, vmax)
            figures["fk_error_max_m"] = float(np.linalg.norm(avatar.forward_kinematics(q) - joints, axis=-1).max())
            return JointSequence(fps, names, q, v, names, q, v, lo, hi, vmax, figures=figures)
        tr = self.retargeter.run(joints, fps, yaw, should_cancel, start=start)
        figures = quality.plan_figures(tr)
        if self.balance is not None:
            figures.update(self.balance.figures(tr))
        base = base_joint_values(tr.base_position, tr.base_orientation)
        names = [f"{BASE_PREFIX}{a}" for a, _, _ in BASE_AXES] + tr.joint_names
        q = np.concatenate([base, tr.positions], axis=-1)
        return JointSequence(fps, names, q, _velocities(q, fps), tr.joint_names, tr.positions, tr.velocities,
                             tr.lower, tr.upper, tr.velocity_limit, tr.base_position, tr.base_orientation,
                             figures=figures)


def _velocities(q: np.ndarray, fps: int) -> np.ndarray:
    return np.gradient(q, 1.0 / fps, axis=0) if len(q) > 1 else np.zeros_like(q)


def main(argv=None) -> int:
    import argparse

    ap = argparse.ArgumentParser(description="Write the robot_description the node publishes for --robot.")
    ap.add_argument("--robot", required=True, help="avatar, g1, h1 or a robot YAML path")
    ap.add_argument("--urdf", required=True, help="output file")
    ap.add_argument("--root-link", default="map")
    a = ap.parse_args(argv)
    with open(a.urdf, "w") as f:
        f.write(RobotOutput(a.robot, a.root_link).describe())
    print("wrote", a.urdf)
    return 0


if __name__ == "__main__":
    import sys

    sys.exit(main())
