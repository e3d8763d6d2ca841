"""One rigid skeleton for the delivered body: fixed bone lengths, joints that turn with the root.

The motion model predicts every joint's position (the ``ric`` feature dims) on its own, so its
bones change length from frame to frame, its spine jitters and its hips twist away from the root
heading it predicts.  :func:`rigid_body` turns those positions into a motion of one fixed skeleton:

1. the body is taken into its root's heading frame (the root yaw the plan publishes);
2. the hips sit on the pelvis rigidly (the model's median hip placement), facing the root yaw
   plus the model's own twist about it, that twist low-pass filtered (weighted by the hips' width:
   the model's hips sometimes nearly meet) and limited to :data:`MAX_TWIST` (the procedural data's
   hips stay within 8 degrees of their root heading; the model's wander 20 and more), so the body
   turns with the published root;
3. every other bone keeps the model's direction, low-pass filtered over time: the trunk's bones
   (pelvis to neck) over :data:`SIGMA_POSTURE` frames, wild frames down-weighted
   (:data:`OUTLIER_ANGLE`), so the trunk keeps its posture but not the
   model's gait-rate rocking (tens of degrees; the data's and the CMU clips' spine stays nearly
   still), the head, collars and shoulders over :data:`SIGMA_SPINE`, the limbs over
   :data:`SIGMA_LIMBS`;
4. the bones are laid end to end from the model's root position with the lengths of the project
   skeleton (:data:`BONE_LENGTHS`, from :func:`~gmd_ros.motion.skeleton.rest_offsets`, the lengths
   the procedural training data is built with: a 1.7 m adult).

:func:`rigid_projection` keeps every bone's direction and sets its length, from the root outwards:
after a position-level post-process (the foot clean-up) it restores the exact lengths.

Joints are ``(T, 22, 3)`` HumanML3D frame (metres, y up); yaw is local ROS yaw (``atan2(x, z)``).
"""
from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import gaussian_filter1d

from .. import frames
from ..types import FPS
from . import skeleton as sk
from .ik import two_bone_ik

__all__ = ["BONE_LENGTHS", "MAX_TWIST", "SIGMA_SPINE", "SIGMA_LIMBS", "rigid_body", "rigid_projection",
           "lead_in_features", "continued_features", "in_motion", "MOVING_SPEED", "blend_join", "fade_weights", "planted",
           "CONTACT_HEIGHT", "CONTACT_SPEED", "LEGS"]

BONE_LENGTHS = np.linalg.norm(np.asarray(sk.rest_offsets(), np.float64), axis=-1)  # (22,), 0 for the root
MAX_TWIST = math.radians(8.0)
SIGMA_TWIST = 3.0
SIGMA_SPINE = 2.0
SIGMA_LIMBS = 1.0
SPINE_JOINTS = (3, 6, 9, 12, 13, 14)  # spine1-3, neck, collars: the joints that turn the torso and head
HIPS = (1, 2)
TRUNK_BONES = (3, 6, 9, 12)  # pelvis -> spine1 -> spine2 -> spine3 -> neck
SIGMA_POSTURE = 10.0  # frames: the trunk's bones low-pass filtered; the model's gait-rate sway removed
OUTLIER_ANGLE = math.radians(35.0)  # a trunk bone this far from its low-passed direction weighs 1/e
LEGS = ((1, 4, 7, 10), (2, 5, 8, 11))  # hip, knee, ankle, foot of the left and the right leg
CONTACT_HEIGHT = 0.05  # m above the motion's lowest point ...
CONTACT_SPEED = 0.5  # m/s ... and slower: a foot that stands on the floor
MOVING_SPEED = 0.3  # m/s of the pelvis over the ground: a body above it is walking, not standing
JOIN_FRAMES = 10  # frames over which a plan that continues another fades its first frame's offset out


def _rot_y(v: np.ndarray, yaw: np.ndarray) -> np.ndarray:
    """Rotate points (T, J, 3) about +y by ``yaw`` (T,) radians (local yaw grows by ``yaw``)."""
    c, s = np.cos(yaw)[:, None], np.sin(yaw)[:, None]
    x, z = v[..., 0], v[..., 2]
    return np.stack([c * x + s * z, v[..., 1], -s * x + c * z], -1)


def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    return gaussian_filter1d(x, sigma, axis=0, mode="nearest") if sigma > 0 and len(x) > 1 else x


def _robust_smooth(d: np.ndarray, sigma: float) -> np.ndarray:
    """(T, 3) directions low-pass filtered with frames far from their neighbourhood down-weighted
    (weight ``exp(-(angle / OUTLIER_ANGLE)^2)`` to a first low-pass): a few wild frames (the
    model's first frames sometimes fold the spine by 60-150 degrees) do not bend their neighbours."""
    first = _smooth(d, sigma)
    first /= np.maximum(np.linalg.norm(first, axis=-1, keepdims=True), 1e-12)
    ang = np.arccos(np.clip((d * first).sum(-1), -1.0, 1.0))
    w = np.exp(-(ang / OUTLIER_ANGLE) ** 2)[:, None]
    return _smooth(w * d, sigma) / np.maximum(_smooth(w, sigma), 1e-12)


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
    across = rel[:, 1] - rel[:, 2]
    # the hips' own twist about the root heading, weighted by how wide the hips are (a frame whose
    # hips nearly meet says little about their direction), smoothed and limited
    z = np.sum(across[:, [0, 2]] ** 2, -1) * np.exp(1j * np.arctan2(-across[:, 2], across[:, 0]))
    twist = np.clip(np.angle(_smooth(z.real, SIGMA_TWIST) + 1j * _smooth(z.imag, SIGMA_TWIST)), -MAX_TWIST, MAX_TWIST)
    # the hips rigid on the pelvis: the model's median hip placement, square to the heading
    half = np.median(rel[:, HIPS[0]] - rel[:, HIPS[1]], axis=0) * 0.5
    half = np.array([np.hypot(half[0], half[2]), half[1], 0.0])
    below = np.median(0.5 * (rel[:, HIPS[0]] + rel[:, HIPS[1]]) - rel[:, 0], axis=0) * [0.0, 1.0, 1.0]
    out = np.empty_like(rel)
    out[:, 0] = rel[:, 0]
    for c in range(1, sk.NUM_JOINTS):
        p = sk.PARENTS[c]
        d = rel[:, c] - rel[:, p]
        d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-12)
        if c in HIPS:  # that placement turned by the twist
            rest = below + (half if c == HIPS[0] else -half)
            d = _rot_y(np.broadcast_to(rest / max(np.linalg.norm(rest), 1e-12), (T, 1, 3)), twist)[:, 0]
        else:
            d = _robust_smooth(d, SIGMA_POSTURE) if c in TRUNK_BONES else \
                _smooth(d, SIGMA_SPINE if p in SPINE_JOINTS else SIGMA_LIMBS)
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


def lead_in_features(joints: np.ndarray) -> np.ndarray:
    """(T - 1, 263) the features of frames 1.. of ``joints`` (T >= 2, 22, 3), given in the canonical
    frame of a plan that starts on frame 1 (its root on the ground origin, facing +z): there heading
    0, root at (0, y, 0), the pose relative to the root and the velocity; the frames after it as the
    representation has them in that frame (the last one's velocity kept on).  A plan that continues
    a motion imputes them into its first frames."""
    from .representation import feature_slices, joints_to_features

    j = np.asarray(joints, np.float64)
    sk.check_array("joints", j, (None, sk.NUM_JOINTS, 3))
    if len(j) < 2:
        raise ValueError("a lead-in needs the frame before the plan's first one and that one")
    ext = np.concatenate([j, 2 * j[-1:] - j[-2:-1]])  # the last velocity kept one frame on
    f = np.asarray(joints_to_features(ext, absolute=True, canonicalize=False), np.float64)[1:]
    sl = feature_slices()
    ground = np.array([j[1, 0, 0], 0.0, j[1, 0, 2]])
    f[0, sl["heading"]], f[0, sl["root_xz"]] = 0.0, 0.0
    f[0, sl["ric"]] = (j[1, 1:] - ground).reshape(-1)
    f[0, sl["vel"]] = (j[2] - j[1] if len(j) > 2 else j[1] - j[0]).reshape(-1)
    return f


def continued_features(joints_map, start) -> np.ndarray:
    """:func:`lead_in_features` of ``joints_map`` (n, 22, 3), map frame (ROS axes), for a plan that
    starts at ``start`` (a Pose2D) on its second frame."""
    return lead_in_features(frames.map_points_to_canonical(np.asarray(joints_map, np.float64), start))


def in_motion(joints, fps: float = FPS) -> bool:
    """Whether the pelvis moves over the ground faster than :data:`MOVING_SPEED` between the last
    two frames of ``joints`` (T >= 2, 22, 3), map frame (z up)."""
    j = np.asarray(joints, np.float64)
    return float(np.linalg.norm(j[-1, 0, :2] - j[-2, 0, :2])) * fps > MOVING_SPEED


def planted(joints, joint: int, fps: float = FPS, speed: float = CONTACT_SPEED) -> np.ndarray:
    """(T,) whether ``joint`` of ``joints`` (T, 22, 3), map frame (z up), stands on the floor: below
    :data:`CONTACT_HEIGHT` over the motion's lowest point and slower than ``speed`` m/s (by default
    :data:`CONTACT_SPEED`, :func:`gmd_ros.motion.metrics.foot_contact_shares`'s rule)."""
    j = np.asarray(joints, np.float64)
    v = np.zeros(len(j))
    if len(j) > 1:
        v[1:] = np.linalg.norm(np.diff(j[:, joint], axis=0), axis=-1) * fps
        v[0] = v[1]
    return (j[:, joint, 2] - j[:, :, 2].min() < CONTACT_HEIGHT) & (v < speed)


def blend_join(before: np.ndarray, after: np.ndarray, frames: int = JOIN_FRAMES) -> np.ndarray:
    """``after`` (T, 22, 3) moved onto the end of ``before`` (T', 22, 3), both map frame (z up):
    both hold the instant where they meet (``after[0]`` and ``before[-1]``); ``after`` is shifted by
    their difference at its first frame, fading out over ``frames`` (smoothstep), so the motion goes
    on from where it was instead of jumping.  A foot that stands at the join stays on the ground
    point where it stands until ``after`` lifts it (also where ``after``'s own foot creeps over the
    floor), and its offset fades out over its swing (the knee placed by
    :func:`~gmd_ros.motion.ik.two_bone_ik`); then the bones are set back to the skeleton's lengths
    (:func:`rigid_projection`)."""
    b, a = np.asarray(before, np.float64), np.asarray(after, np.float64)
    off = b[-1] - a[0]
    w = fade_weights(len(a), frames)
    out = a + w[:, None, None] * off[None]
    for hip, knee, ankle, foot in LEGS:
        if len(b) < 2 or not planted(b[-2 * frames:], foot)[-1]:
            continue
        stands = planted(a, foot)  # ``after``'s own stance of that foot, from the join on
        lift = int(np.argmin(stands)) if not stands.all() else len(a)
        wl = np.ones(len(a))
        wl[lift:] = fade_weights(len(a) - lift, frames)
        wl = np.maximum(wl, w)
        creep = np.zeros((len(a), 2))  # how far after's foot moves over the floor before it lifts
        creep[:lift] = a[:lift, foot, :2] - a[0, foot, :2]
        creep[lift:] = creep[lift - 1] if lift > 0 else 0.0
        for k in (ankle, foot):
            out[:, k] = a[:, k] + wl[:, None] * off[k]
            out[:, k, :2] -= wl[:, None] * creep
        across = out[:, HIPS[0]] - out[:, HIPS[1]]
        forward = np.stack([across[:, 1], -across[:, 0], np.zeros(len(a))], -1)
        out[:, knee], _ = two_bone_ik(out[:, hip], out[:, ankle], out[:, knee], BONE_LENGTHS[knee],
                                      BONE_LENGTHS[ankle], forward, front=True)
    return rigid_projection(out)


def fade_weights(n: int, frames: int = JOIN_FRAMES) -> np.ndarray:
    """(n,) a join's offset weights: 1 at the first frame, falling to 0 over ``frames`` (smoothstep)."""
    u = np.clip(np.arange(n) / max(min(int(frames), n), 1), 0.0, 1.0)
    return 1.0 - u * u * (3.0 - 2.0 * u)

