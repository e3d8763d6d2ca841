"""One rigid skeleton for the delivered body: fixed bone lengths, joints that turn with the root.

The motion model predicts every joint's position (the ``ric`` feature dims) on its own, so its
bones change length from frame to frame, its spine jitters and its hips twist away from the root
heading it predicts.  :func:`rigid_body` turns those positions into a motion of one fixed skeleton:

1. the local joint rotations are read off the positions by the skeleton's IK
   (:func:`~gmd_ros.motion.skeleton.rotations_from_positions`: each bone's direction, the pelvis
   and the chest from their hip / shoulder lines);
2. the pelvis's yaw is set to the root yaw plus its own twist about it, that twist low-pass
   filtered and limited to :data:`MAX_TWIST` (the procedural data's hips stay within 8 degrees of
   their root heading; the model's wander 20 and more), so the body turns with the published root;
3. the rotations are low-pass filtered over time, the spine and head more than the limbs
   (:data:`SIGMA_SPINE`, :data:`SIGMA_LIMBS` frames), with quaternion signs kept continuous;
4. forward kinematics with the skeleton's rest offsets (:func:`~gmd_ros.motion.skeleton.rest_offsets`,
   the bone lengths of the project skeleton that the training data is built with) from the
   model's root position.

:func:`rigid_projection` keeps every bone's direction and sets its length, from the root outwards:
after a position-level post-process (the foot clean-up) it restores the exact lengths.

Joints are ``(T, 22, 3)`` HumanML3D frame (metres, y up); yaw is local ROS yaw (``atan2(x, z)``).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter1d

from . import skeleton as sk

__all__ = ["BONE_LENGTHS", "MAX_TWIST", "SIGMA_SPINE", "SIGMA_LIMBS", "rigid_body", "rigid_projection"]

BONE_LENGTHS = np.linalg.norm(np.asarray(sk.rest_offsets(), np.float64), axis=-1)  # (22,), 0 for the root
MAX_TWIST = math.radians(8.0)
SIGMA_TWIST = 3.0
SIGMA_SPINE = 2.0
SIGMA_LIMBS = 1.0
SPINE_JOINTS = (3, 6, 9, 12, 13, 14)  # spine1-3, neck, collars: the joints that turn the torso and head


def _rot_y(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate points (T, J, 3) about +y by ``yaw`` (T,) radians (local yaw grows by ``yaw``)."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, z = v[..., 0], v[..., 2]
    return np.stack([c * x + s * z, v[..., 1], -s * x + c * z], -1)


def _hip_yaw(j: np.ndarray) -> np.ndarray:
    """(T,) the local yaw of the hip line of joints (T, 22, 3)."""
    across = j[:, 1] - j[:, 2]
    return np.arctan2(-across[:, 2], across[:, 0])


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    return gaussian_filter1d(x, sigma, axis=0, mode="nearest") if sigma > 0 and len(x) > 1 else x


def rigid_body(joints, root_yaw) -> np.ndarray:
    """(T, 22, 3) the motion of the fixed skeleton closest to ``joints`` (see the module doc) whose
    hips face ``root_yaw`` (T,) (local yaw, radians) up to a limited twist."""
    j = np.asarray(joints, np.float64)
    sk.check_array("joints", j, (None, sk.NUM_JOINTS, 3))
    T = len(j)
    root_yaw = np.asarray(root_yaw, np.float64).reshape(T)
    ground = j[:, :1].copy()
    ground[..., 1] = 0.0
    rel = _rot_y(j - ground, -root_yaw)  # the body in its root's heading frame
    twist = np.angle(np.exp(1j * _hip_yaw(rel)))
    rel = _rot_y(rel, np.clip(_smooth(twist, SIGMA_TWIST), -MAX_TWIST, MAX_TWIST) - twist)
    out = rel.copy()
    for c in range(1, sk.NUM_JOINTS):
        p = sk.PARENTS[c]
        d = rel[:, c] - rel[:, p]
        d = _smooth(d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12),
                    SIGMA_SPINE if p in SPINE_JOINTS or p == 0 and c == 3 else SIGMA_LIMBS)
        out[:, c] = out[:, p] + BONE_LENGTHS[c] * d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    return _rot_y(out, root_yaw) + ground


def rigid_projection(joints, lengths: np.ndarray = BONE_LENGTHS) -> np.ndarray:
    """(T, 22, 3) ``joints`` with every bone's length set to ``lengths`` (22,) and its direction kept,
    from the root outwards (the root does not move)."""
    j = np.asarray(joints, np.float64)
    sk.check_array("joints", j, (None, sk.NUM_JOINTS, 3))
    out = j.copy()
    for c in range(1, sk.NUM_JOINTS):
        p = sk.PARENTS[c]
        d = j[:, c] - j[:, p]
        out[:, c] = out[:, p] + lengths[c] * d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
    return out
