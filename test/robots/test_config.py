"""Robot configs (gmd_ros.robots.config): errors that name the problem, a custom robot YAML with a
relative URDF (no ROS)."""
from __future__ import annotations

import os

import pytest
from harness import synth_joints, traj_urdf


def test_robot_config_errors_name_the_problem(tmp_path):
    from gmd_ros.robots.config import load_robot_config

    g1 = load_robot_config("g1")
    assert g1.urdf.endswith("g1_29dof.urdf") and os.path.isfile(g1.urdf)
    bad = tmp_path / "bad.yaml"
    bad.write_text("urdf: holosoma://models/g1/g1_29dof.urdf\nbase_link: pelvis\nfeet: {}\n")
    with pytest.raises(ValueError, match="missing 'keypoints'"):
        load_robot_config(str(bad))
    bad.write_text("urdf: holosoma://models/g1/g1_29dof.urdf\nbase_link: pelvis\n"
                   "keypoints: {elbow: {link: pelvis}}\nfeet: {}\n")
    with pytest.raises(ValueError, match="'elbow' is not a skeleton joint"):
        load_robot_config(str(bad))
    bad.write_text("urdf: nowhere.urdf\nbase_link: pelvis\nkeypoints: {pelvis: {link: pelvis}}\nfeet: {}\n")
    with pytest.raises(FileNotFoundError, match="nowhere.urdf"):
        load_robot_config(str(bad))
    bad.write_text(open(g1.source).read().replace("urdf: holosoma://", "arm_collisions: yes please\nurdf: holosoma://"))
    with pytest.raises(ValueError, match="'arm_collisions' must be true or false"):
        load_robot_config(str(bad))


def test_custom_robot_yaml_with_a_relative_urdf(tmp_path):
    """Any humanoid URDF + keypoint YAML: here the H1 URDF copied next to a YAML of our own."""
    import shutil

    from gmd_ros.robots.config import load_robot_config
    from gmd_ros.robots.retarget import retarget

    shutil.copy(traj_urdf("h1"), tmp_path / "robot.urdf")
    text = open(load_robot_config("h1").source).read().replace("holosoma://models/h1/h1_19dof.urdf", "robot.urdf")
    (tmp_path / "mine.yaml").write_text(text.replace("name: h1", "name: mine"))
    traj = retarget(synth_joints(frames=10), str(tmp_path / "mine.yaml"))
    assert traj.robot == "mine" and len(traj.joint_names) == 19
    # its collision meshes stayed behind: the plan is still retargeted and published, without the
    # balance figures, and the reason is there to log
    from gmd_ros.robots.balance import FIGURES
    from gmd_ros.robots.output import RobotOutput

    out = RobotOutput(str(tmp_path / "mine.yaml"))
    assert out.balance is None and "no balance figures for" in out.balance_error and ".obj" in out.balance_error
    seq = out.joint_sequence(synth_joints(frames=10))
    assert seq.figures["limit_violations"] == 0 and not set(FIGURES) & set(seq.figures)
