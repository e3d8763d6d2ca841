"""The avatar (gmd_ros.robots.avatar): its URDF parses and its FK reproduces a plan, its joint angles
keep the URDF's limits, the BVH rotation order, limits taken from the data (no ROS)."""
from __future__ import annotations

import io

import numpy as np
import pytest
from harness import plan_joints, synth_joints


def parsed_avatar():
    yourdfpy = pytest.importorskip("yourdfpy")
    from gmd_ros.robots import avatar

    return yourdfpy.URDF.load(io.StringIO(avatar.avatar_urdf()), load_meshes=False, build_collision_scene_graph=False)


def test_avatar_urdf_parses_with_yourdfpy_and_fk_reproduces_the_plan():
    """yourdfpy's FK of the published angles is the avatar's own FK; it reproduces a clean walk
    (inside the limits) and, without limits, a plan of the shipped models."""
    from gmd_ros.motion.skeleton import JOINT_NAMES
    from gmd_ros.robots import avatar

    urdf = parsed_avatar()
    assert urdf.actuated_joint_names == avatar.joint_names()
    assert urdf.base_link == "map"
    walk, plan = synth_joints(frames=40), plan_joints()[0]
    for joints, limited, tol in ((walk, True, 0.03), (walk[::8], False, 0.03), (plan[::8], False, 0.3)):
        q = avatar.joint_angles(joints, limited=limited)
        fk = avatar.forward_kinematics(q)
        assert np.linalg.norm(fk - joints, axis=-1).max() < tol
        for t in range(0, len(q), 8):
            urdf.update_cfg(q[t])
            pos = np.array([urdf.get_transform(n, "map")[:3, 3] for n in JOINT_NAMES])
            assert np.abs(pos - fk[t]).max() < 1e-6


def test_avatar_angles_stay_within_the_avatar_urdfs_own_limits(tmp_path):
    """Position and velocity limits as the avatar URDF declares them, on a plan whose exact angles
    break them (the model's noisy spine and collars)."""
    from gmd_ros.robots import avatar
    from gmd_ros.robots.model import read_urdf_joints

    path = str(tmp_path / "avatar.urdf")
    with open(path, "w") as f:
        f.write(avatar.avatar_urdf())
    declared = read_urdf_joints(path)
    names = avatar.joint_names()
    lo = np.array([declared[n]["lower"] for n in names])
    hi = np.array([declared[n]["upper"] for n in names])
    vmax = np.array([declared[n]["velocity"] for n in names])
    joints = plan_joints()[0]
    exact = avatar.joint_angles(joints, limited=False)
    assert ((exact < lo) | (exact > hi)).sum() > 100  # the plan alone would break them
    q = avatar.joint_angles(joints, fps=20)
    v = np.gradient(q, 1 / 20, axis=0)
    assert np.all(q >= lo - 1e-9) and np.all(q <= hi + 1e-9)
    assert np.all(np.abs(v) <= vmax + 1e-6)
    ball = [i for i, n in enumerate(names) if n.endswith(("_rz", "_ry", "_rx"))]
    assert np.all(np.abs(q[:, ball]) <= np.pi)  # continuous angles, never a turn and a half
    assert np.median(np.linalg.norm(avatar.forward_kinematics(q) - joints, axis=-1)) < 0.05


def test_avatar_ball_joints_use_the_bvh_rotation_order():
    from gmd_ros.robots import avatar

    names = avatar.joint_names()
    i = names.index("left_knee_rz")
    assert names[i:i + 3] == ["left_knee_rz", "left_knee_ry", "left_knee_rx"]  # BVH: Z, Y, X
    assert "left_foot_rz" not in names  # leaves carry no rotation
    with pytest.raises(ValueError, match="shape"):
        avatar.joint_angles(np.zeros((5, 21, 3)))


def test_avatar_limits_come_from_the_data():
    """The stored limits (300 procedural motions of seed 0 and the real clips, 0.5 / 99.5
    percentiles + margin) hold nearly every angle of other data motions (seed 1), describe a
    person (a knee bends one way, a spine a little), and every ball joint of the URDF has one."""
    from gmd_ros.data.synth import generate_motion
    from gmd_ros.frames import hml_to_ros
    from gmd_ros.robots import avatar

    stored = avatar.load_limits()
    names = avatar.joint_names()
    rot = [n for n in names if n.endswith(("_rz", "_ry", "_rx"))]
    assert set(stored) == set(rot)
    lo, hi = (np.array([stored[n][k] for n in rot]) for k in (0, 1))
    assert np.all(lo < hi) and np.all(hi - lo < 2 * np.pi)
    assert stored["left_knee_rx"][0] > -0.3 and stored["left_knee_rx"][1] > 2.0  # flexion, little hyperextension
    assert max(stored[f"spine{k}_r{a}"][1] - stored[f"spine{k}_r{a}"][0] for k in (1, 2, 3) for a in "zyx") < 1.2
    inside = []
    for k in range(3):
        joints, _, _ = generate_motion(1, k)
        q = avatar._canonical_angles(np.asarray(hml_to_ros(joints), dtype=np.float64))
        inside.append((q >= lo) & (q <= hi))
    assert np.concatenate(inside).mean() > 0.99
