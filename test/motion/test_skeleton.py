"""The skeleton (gmd_ros.motion.skeleton): topology, quaternions, FK/IK round trips, 6-d rotations."""
import numpy as np
import torch
from harness import walk_joints

from gmd_ros.motion import skeleton as sk

MM = 1e-3


def test_topology_constants():
    assert len(sk.JOINT_NAMES) == 22 and len(sk.PARENTS) == 22
    assert sk.PARENTS[0] == -1
    for chain in sk.KINEMATIC_CHAIN:
        for a, b in zip(chain[:-1], chain[1:]):
            assert sk.PARENTS[b] == a
    assert sk.FACE_JOINTS == [2, 1, 17, 16]
    assert sk.FOOT_JOINTS == [7, 8, 10, 11]
    off = sk.rest_offsets()
    assert off.shape == (22, 3)
    pose = sk.rest_pose()
    # left hip on +x, toes forward (+z), head above pelvis; about a 1.7 m body
    assert pose[1, 0] > 0 > pose[2, 0]
    assert pose[10, 2] > pose[7, 2]
    assert 1.2 < pose[15, 1] - pose[7, 1] < 1.7


def test_quaternion_utilities_consistent():
    rng = np.random.default_rng(1)
    q = sk.quat_normalize(rng.normal(size=(50, 4)))
    v = rng.normal(size=(50, 3))
    m = sk.quat_to_matrix(q)
    np.testing.assert_allclose(sk.quat_rotate(q, v), np.einsum("nij,nj->ni", m, v), atol=1e-12)
    q2 = sk.matrix_to_quat(m)
    np.testing.assert_allclose(np.abs((q * q2).sum(-1)), 1.0, atol=1e-12)  # same rotation (+-q)
    np.testing.assert_allclose(sk.cont6d_to_matrix(sk.quat_to_cont6d(q)), m, atol=1e-12)
    np.testing.assert_allclose(sk.quat_rotate(sk.quat_mul(q, sk.quat_conjugate(q)), v), v, atol=1e-12)
    u, w = rng.normal(size=(50, 3)), rng.normal(size=(50, 3))
    b = sk.quat_rotate(sk.quat_between(u, w), u / np.linalg.norm(u, axis=-1, keepdims=True))
    np.testing.assert_allclose(b, w / np.linalg.norm(w, axis=-1, keepdims=True), atol=1e-12)
    # antiparallel case
    b = sk.quat_rotate(sk.quat_between(np.array([0, 1.0, 0]), np.array([0, -1.0, 0])), np.array([0, 1.0, 0]))
    np.testing.assert_allclose(b, [0, -1, 0], atol=1e-12)
    # rotation about +y by +90 degrees takes +z to +x
    np.testing.assert_allclose(sk.quat_rotate(sk.quat_about_y(np.array(np.pi / 2)), np.array([0, 0, 1.0])), [1, 0, 0], atol=1e-12)


def test_fk_ik_fk_round_trip_walk_and_random():
    j = walk_joints(frames=40, turn_rate=0.6, yaw=1.0)
    j2 = sk.forward_kinematics(j[:, 0], sk.rotations_from_positions(j))
    assert np.abs(j2 - j).max() < MM
    rng = np.random.default_rng(0)
    rot = sk.quat_normalize(rng.normal(size=(8, 22, 4)))
    j = sk.forward_kinematics(rng.normal(size=(8, 3)), rot)
    j2 = sk.forward_kinematics(j[:, 0], sk.rotations_from_positions(j))
    assert np.abs(j2 - j).max() < MM
    # bone lengths are the rest offsets' lengths
    np.testing.assert_allclose(sk.bone_lengths_of(j), np.broadcast_to(sk.BONE_LENGTHS, (8, 22)), atol=1e-9)


def test_fk_cont6d_and_torch_gradients():
    root, rot = sk.example_walk(frames=10)
    j = sk.forward_kinematics(root, rot)
    j6 = sk.forward_kinematics_cont6d(root, sk.quat_to_cont6d(rot))
    assert np.abs(j - j6).max() < 1e-9
    rt = torch.tensor(rot, requires_grad=True)
    out = sk.forward_kinematics(torch.tensor(root), rt)
    assert isinstance(out, torch.Tensor)
    out[:, 21].sum().backward()
    assert rt.grad is not None and rt.grad.abs().sum() > 0
