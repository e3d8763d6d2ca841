"""A robot's published output (gmd_ros.robots.output): the robot description with a floating base
and absolute mesh paths (no ROS)."""
from __future__ import annotations

import io

import numpy as np
import pytest
from harness import synth_joints


def test_robot_description_has_a_floating_base_and_absolute_meshes():
    yourdfpy = pytest.importorskip("yourdfpy")
    from gmd_ros.robots.output import RobotOutput

    out = RobotOutput("g1")
    desc = out.describe()
    urdf = yourdfpy.URDF.load(io.StringIO(desc), load_meshes=False, build_collision_scene_graph=False)
    assert urdf.base_link == "map"
    seq = out.joint_sequence(synth_joints(frames=12))
    assert set(urdf.actuated_joint_names) == set(seq.state_names)
    assert seq.state_names[:6] == ["gmd_base_x", "gmd_base_y", "gmd_base_z", "gmd_base_yaw", "gmd_base_pitch",
                                   "gmd_base_roll"]
    assert 'filename="assets/' not in desc and "file://" in desc
    # the base joints put the pelvis where the retargeter put it
    urdf.update_cfg(dict(zip(seq.state_names, seq.state_positions[5])))
    assert np.allclose(urdf.get_transform("pelvis", "map")[:3, 3], seq.base_position[5], atol=1e-6)
