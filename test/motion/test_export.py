"""BVH / npz / preview export (gmd_ros.motion.export), and the joint CSV / npz files of a robot
trajectory."""
import numpy as np
import pytest
from harness import synth_joints, walk_joints
from PIL import Image

from gmd_ros import frames
from gmd_ros.motion import export as ex
from gmd_ros.motion import representation as rep
from gmd_ros.motion import skeleton as sk
from gmd_ros.maps import OccupancyGrid, SignedDistanceField
from gmd_ros.types import Pose2D

import bvhio  # noqa: E402  (the independent BVH parser, in requirements.txt)


def bvh_positions(path, T):
    h = bvhio.readAsHierarchy(str(path))
    out = np.full((T, 22, 3), np.nan)
    for t in range(T):
        h.loadPose(t)
        for joint, _, _ in h.layout():
            if joint.Name in sk.JOINT_NAMES:
                out[t, sk.JOINT_NAMES.index(joint.Name)] = np.array(joint.PositionWorld)
    return out


def test_bvh_parsed_by_bvhio_matches_joints(tmp_path):
    j = walk_joints(frames=20, turn_rate=0.5, yaw=0.4, start_xz=(1.0, 2.0))
    path = tmp_path / "walk.bvh"
    ex.write_bvh(path, j)
    text = path.read_text()
    assert "Frames: 20" in text and "Frame Time: 0.05" in text
    assert text.count("JOINT ") == 21 and "ROOT pelvis" in text
    back = bvh_positions(path, 20)
    assert not np.isnan(back).any()
    assert np.abs(back - j).max() < 1e-3


def test_bvh_from_features_and_scale(tmp_path):
    j = walk_joints(frames=15, turn_rate=-0.4)
    f = rep.joints_to_features(j)
    path = tmp_path / "feat.bvh"
    ex.write_bvh(path, f, scale=100.0)  # centimetres
    back = bvh_positions(path, 14) / 100.0
    assert np.abs(back - rep.features_to_joints(f)).max() < 1e-3


def test_npz_round_trip(tmp_path):
    j = walk_joints(frames=10)
    f = rep.joints_to_features(j)
    path = tmp_path / "m.npz"
    ex.write_npz(path, j, f, text="a person walks", fps=20)
    d = ex.read_npz(path)
    np.testing.assert_allclose(d["joints"], j, atol=1e-6)
    np.testing.assert_allclose(d["features"], f, atol=1e-5)
    assert d["text"] == "a person walks" and d["fps"] == 20


def test_previews_png_and_gif(tmp_path):
    j_hml = walk_joints(frames=24, turn_rate=0.5)
    start = Pose2D(1.0, -2.0, 0.7)
    j_map = frames.canonical_points_to_map(rep.canonicalize_joints(j_hml), start)

    a = np.zeros((100, 100), np.int8)
    a[44:56, 74:86] = 100  # a 0.6 m square at (2, -1) on a 5 x 5 m map from (-2, -3.5)
    sdf = SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(-2.0, -3.5, 0.0)))

    png = tmp_path / "p.png"
    ex.render_preview(png, j_map, sdf=sdf, title="walk", goal_xy=(2.0, -1.5))
    im = Image.open(png)
    assert im.format == "PNG" and im.size[0] > 300
    assert np.asarray(im.convert("L")).std() > 5  # something was drawn
    gif = tmp_path / "p.gif"
    ex.render_preview(gif, j_map, stride=2)
    g = Image.open(gif)
    assert g.format == "GIF" and g.n_frames == 12
    assert g.info.get("duration") == 100
    with pytest.raises(ValueError, match="must end in .png or .gif"):
        ex.render_preview(tmp_path / "p.jpg", j_map)


def test_export_validation(tmp_path):
    with pytest.raises(ValueError, match=r"joints must have shape \(N, 22, 3\), got \(10, 21, 3\)"):
        ex.write_bvh(tmp_path / "x.bvh", np.zeros((10, 21, 3)))
    j = walk_joints(frames=5)
    j[1, 2, 0] = np.nan
    with pytest.raises(ValueError, match="joints contains NaN"):
        ex.write_bvh(tmp_path / "x.bvh", j)
    with pytest.raises(ValueError, match="joints contains NaN"):
        ex.write_npz(tmp_path / "x.npz", j)
    j[1, 2, 0] = np.inf
    with pytest.raises(ValueError, match="joints_map_frame contains inf"):
        ex.render_preview(tmp_path / "x.png", j)
    with pytest.raises(ValueError, match=r"features must have shape"):
        ex.write_npz(tmp_path / "x.npz", walk_joints(frames=5), np.zeros((4, 200)))


def test_joint_csv_npz_and_robot_motion_csv_round_trip(tmp_path):
    from gmd_ros.motion.export import read_joint_csv, write_joint_csv, write_joint_npz, write_robot_motion_csv
    from gmd_ros.robots.output import RobotOutput

    seq = RobotOutput("h1").joint_sequence(synth_joints(frames=8))
    write_joint_csv(tmp_path / "j.csv", seq.trajectory_names, seq.trajectory_positions, seq.trajectory_velocities,
                    20, seq.base_position, seq.base_orientation)
    cols = read_joint_csv(tmp_path / "j.csv")
    assert np.allclose(cols["time"], np.arange(8) / 20)
    assert np.allclose(cols["left_knee_joint"], seq.trajectory_positions[:, seq.trajectory_names.index("left_knee_joint")],
                       atol=1e-6)
    assert "left_knee_joint_vel" in cols and "base_qw" in cols
    write_joint_npz(tmp_path / "j.npz", seq.trajectory_names, seq.trajectory_positions, seq.trajectory_velocities)
    with np.load(tmp_path / "j.npz") as z:
        assert list(z["joint_names"]) == seq.trajectory_names and z["positions"].shape == (8, 19)
    write_robot_motion_csv(tmp_path / "m.csv", seq.base_position, seq.base_orientation, seq.trajectory_positions)
    rows = np.loadtxt(tmp_path / "m.csv", delimiter=",")
    assert rows.shape == (8, 7 + 19)
    assert np.allclose(rows[:, 6], seq.base_orientation[:, 0], atol=1e-6)  # qw last
    with pytest.raises(ValueError, match="joint names"):
        write_joint_csv(tmp_path / "x.csv", ["a"], np.zeros((3, 2)))
