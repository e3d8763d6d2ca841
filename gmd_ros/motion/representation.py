"""HumanML3D's 263-value motion features, relative and absolute-root (GMD) variants.

Per frame, with ``J = 22`` joints (HumanML3D frame: metres, y up, 20 fps):

======== ===== ==================================================================================
dims     count meaning
======== ===== ==================================================================================
0        1     relative: root half-angle velocity ``r[t+1] - r[t]``; absolute: half-angle ``r[t]``
1-2      2     relative: root (x, z) velocity in the heading frame of ``t+1`` (metres per frame);
               absolute: root (x, z) position (metres)
3        1     root height y (metres)
4-66     21x3  joints 1..21 relative to the root's ground point, rotated into the heading frame
67-192   21x6  local joint rotations 1..21, continuous 6D (see :mod:`gmd_ros.motion.skeleton`)
193-258  22x3  joint velocities (metres per frame) in the heading frame of ``t``
259-262  4     foot contacts of joints 7, 10 (left), 8, 11 (right): squared displacement to
               the next frame below 0.002
======== ===== ==================================================================================

Heading: ``r`` is HumanML3D's root angle, the *half* angle of the quaternion ``(cos r, 0, sin r,
0)`` that rotates world vectors into the heading frame.  The body faces hml ``(x, z) =
(-sin 2r, cos 2r)``, i.e. local ROS yaw ``psi = -2r`` (:func:`heading_to_yaw`).  ``r`` is defined
modulo pi and kept unwrapped (continuous) in features.

``joints_to_features`` drops the last frame (its velocities are unknown), as HumanML3D does.
The relative variant always describes a motion that starts at the ground origin facing +z; the
absolute variant carries the actual start, so absolute features of non-canonical joints (with
``canonicalize=False``) still reproduce those joints.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np
import torch

from gmd_ros import frames
from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.skeleton import NUM_JOINTS, check_array

FEATURE_DIM = 263
FOOT_CONTACT_THRESHOLD = 0.002  # squared metres per frame, as HumanML3D

_SLICES: dict[str, slice] = {
    "heading": slice(0, 1),
    "root_xz": slice(1, 3),
    "root_y": slice(3, 4),
    "ric": slice(4, 4 + (NUM_JOINTS - 1) * 3),
    "rot": slice(4 + (NUM_JOINTS - 1) * 3, 4 + (NUM_JOINTS - 1) * 9),
    "vel": slice(4 + (NUM_JOINTS - 1) * 9, 4 + (NUM_JOINTS - 1) * 9 + NUM_JOINTS * 3),
    "contact": slice(4 + (NUM_JOINTS - 1) * 9 + NUM_JOINTS * 3, FEATURE_DIM),
}
assert _SLICES["contact"].stop - _SLICES["contact"].start == 4


def feature_slices() -> dict[str, slice]:
    """Named slices of the 263 dims: heading, root_xz, root_y, ric, rot, vel, contact."""
    return dict(_SLICES)


# ----------------------------------------------------------------------------- helpers


def _rot_y(v, theta):
    """Rotate ``(..., 3)`` vectors about +y by ``theta (...)`` (torch or numpy, broadcasting).

    ``R_y(theta) (x, y, z) = (x cos + z sin, y, -x sin + z cos)``, which equals
    ``quat_rotate(quat_about_y(theta), v)``.
    """
    if isinstance(v, torch.Tensor):
        c, s = torch.cos(theta), torch.sin(theta)
        x, y, z = v.unbind(-1)
        return torch.stack([x * c + z * s, y, -x * s + z * c], dim=-1)
    c, s = np.cos(theta), np.sin(theta)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    return np.stack([x * c + z * s, y, -x * s + z * c], axis=-1)


def _check_joints(joints, min_frames: int = 1) -> None:
    check_array("joints", joints, (None, NUM_JOINTS, 3))
    if joints.shape[0] < min_frames:
        raise ValueError(f"joints must have at least {min_frames} frames, got {joints.shape[0]}")


def _check_features(features, leading: bool = True) -> None:
    check_array("features", features, (None, FEATURE_DIM), leading=leading)
    if features.shape[-2] < 1:
        raise ValueError("features must have at least 1 frame, got 0")


def _as_numpy(a) -> tuple[np.ndarray, bool]:
    if isinstance(a, torch.Tensor):
        return a.detach().cpu().numpy().astype(np.float64), True
    return np.asarray(a, dtype=np.float64), False


def _back(a: np.ndarray, was_torch: bool, like):
    if was_torch:
        return torch.as_tensor(a, dtype=like.dtype, device=like.device)
    return a.astype(like.dtype if like.dtype.kind == "f" else np.float64)


def facing_directions(joints, smooth_sigma: float = 0.0) -> np.ndarray:
    """``(T, 2)`` unit ground facing directions (hml x, z) from hips and shoulders.

    ``across = (r_hip - l_hip) + (r_shoulder - l_shoulder)``; ``forward = up x across``.  With
    ``smooth_sigma > 0`` the directions are Gaussian-smoothed over time first (HumanML3D's
    dataset used sigma 20 frames).
    """
    j, _ = _as_numpy(joints)
    _check_joints(j)
    r_hip, l_hip, r_sh, l_sh = sk.FACE_JOINTS
    across = (j[:, r_hip] - j[:, l_hip]) + (j[:, r_sh] - j[:, l_sh])
    # forward = (0, 1, 0) x across = (across_z, 0, -across_x)
    fwd = np.stack([across[:, 2], -across[:, 0]], axis=-1)
    if smooth_sigma > 0:
        from scipy.ndimage import gaussian_filter1d

        fwd = gaussian_filter1d(fwd, smooth_sigma, axis=0, mode="nearest")
    n = np.linalg.norm(fwd, axis=-1, keepdims=True)
    if np.any(n < 1e-9):
        raise ValueError("joints have frames with no facing direction (hips and shoulders collinear with up)")
    return fwd / n


def _heading_half_angles(fwd: np.ndarray) -> np.ndarray:
    """Unwrapped half angles ``r`` with facing ``(-sin 2r, cos 2r)``."""
    return 0.5 * np.unwrap(np.arctan2(-fwd[:, 0], fwd[:, 1]))


# ----------------------------------------------------------------------------- heading convention


def heading_to_yaw(r):
    """Feature heading ``r`` (half angle) -> local ROS yaw ``psi = -2 r`` wrapped to [-pi, pi)."""
    return frames.wrap_angle(-2.0 * r)


def yaw_to_heading(psi):
    """Local ROS yaw -> feature heading ``r = -psi / 2`` (one of the two ``r`` modulo pi)."""
    return -0.5 * psi


# ----------------------------------------------------------------------------- canonicalisation


def canonicalize_joints(joints, smooth_sigma: float = 0.0):
    """Move a motion so frame 0's root is at the ground origin facing +z and the floor is y = 0.

    As HumanML3D: subtract the lowest y of all joints and frames, move frame 0's root (x, z) to
    the origin, rotate about y so frame 0's facing (:func:`facing_directions`) is +z.  ``(T, 22, 3)``
    numpy or torch in, same out (not differentiable).
    """
    j, was_torch = _as_numpy(joints)
    _check_joints(j)
    out = j.copy()
    out[..., 1] -= out[..., 1].min()
    out[..., 0] -= j[0, 0, 0]
    out[..., 2] -= j[0, 0, 2]
    fwd0 = facing_directions(j, smooth_sigma)[0]
    theta = np.arctan2(-fwd0[0], fwd0[1])  # R_y(theta) maps the facing onto +z
    out = _rot_y(out, theta)
    return _back(out, was_torch, joints)


# ----------------------------------------------------------------------------- joints -> features


def joints_to_features(
    joints,
    absolute: bool = True,
    canonicalize: bool = True,
    smooth_sigma: float = 0.0,
    contact_threshold: float = FOOT_CONTACT_THRESHOLD,
):
    """``(T, 22, 3)`` joint positions (HumanML3D frame, metres) -> ``(T-1, 263)`` features.

    With ``canonicalize`` (default) the motion is first put into the canonical frame
    (:func:`canonicalize_joints`), as HumanML3D's extraction does; then
    ``features_to_joints(joints_to_features(j)) == canonicalize_joints(j)[:-1]``.  Without it the
    joints are used as given: the absolute variant then still reproduces them, the relative one
    reproduces them moved to a canonical start.  The rotation dims come from
    :func:`skeleton.rotations_from_positions` with the reference rest offsets.  Not differentiable;
    numpy or torch in, same out.
    """
    j, was_torch = _as_numpy(joints)
    _check_joints(j, min_frames=2)
    if canonicalize:
        j = canonicalize_joints(j, smooth_sigma)
    T = j.shape[0]
    r = _heading_half_angles(facing_directions(j, smooth_sigma))  # (T,)
    theta = 2.0 * r
    root = j[:, 0]

    # ric: relative to the root's ground point, in the heading frame
    rel = j.copy()
    rel[..., 0] -= root[:, None, 0]
    rel[..., 2] -= root[:, None, 2]
    ric = _rot_y(rel, theta[:, None])[:, 1:].reshape(T, -1)

    quats = sk.rotations_from_positions(j)
    rot6d = sk.quat_to_cont6d(quats[:, 1:]).reshape(T, -1)

    vel = _rot_y(j[1:] - j[:-1], theta[:-1, None]).reshape(T - 1, -1)

    def contact(ids):
        d = ((j[1:, ids] - j[:-1, ids]) ** 2).sum(-1)
        return (d < contact_threshold).astype(np.float64)

    feet = np.concatenate([contact(sk.LEFT_FOOT_JOINTS), contact(sk.RIGHT_FOOT_JOINTS)], axis=-1)

    root_feat = np.zeros((T - 1, 4))
    root_feat[:, 3] = root[:-1, 1]
    if absolute:
        root_feat[:, 0] = r[:-1]
        root_feat[:, 1] = root[:-1, 0]
        root_feat[:, 2] = root[:-1, 2]
    else:
        root_feat[:, 0] = np.diff(r)
        step = _rot_y(root[1:] - root[:-1], theta[1:])
        root_feat[:, 1] = step[:, 0]
        root_feat[:, 2] = step[:, 2]
    feats = np.concatenate([root_feat, ric[:-1], rot6d[:-1], vel, feet], axis=-1)
    assert feats.shape[1] == FEATURE_DIM
    return _back(feats, was_torch, joints)


# ----------------------------------------------------------------------------- features -> root / joints


def _to_torch(features):
    if isinstance(features, torch.Tensor):
        return features, False
    arr = np.asarray(features)
    return torch.from_numpy(np.ascontiguousarray(arr, dtype=np.float64)), True


def _root_torch(f: torch.Tensor, absolute: bool):
    if absolute:
        return f[..., 0], f[..., 1:3], f[..., 3]
    # r[0] = 0, r[t] = sum_{k<t} dr[k]
    dr = f[..., 0]
    r = torch.cat([torch.zeros_like(dr[..., :1]), torch.cumsum(dr[..., :-1], dim=-1)], dim=-1)
    # step into frame t (t >= 1) is stored at t-1, in the heading frame of t
    step_local = torch.stack(
        [f[..., :-1, 1], torch.zeros_like(f[..., :-1, 1]), f[..., :-1, 2]], dim=-1
    )
    step_world = _rot_y(step_local, -2.0 * r[..., 1:])
    xz = torch.cat(
        [torch.zeros_like(step_world[..., :1, :]), torch.cumsum(step_world, dim=-2)], dim=-2
    )[..., [0, 2]]
    return r, xz, f[..., 3]


def root_from_features(features, absolute: bool = True):
    """Root of ``(..., T, 263)`` features: ``(r (..., T), xz (..., T, 2), y (..., T))``.

    ``r`` is the heading half angle, ``xz`` the root ground position (metres, HumanML3D frame),
    ``y`` the root height.  torch (differentiable) or numpy in, same out.
    """
    _check_features(features)
    f, np_in = _to_torch(features)
    out = _root_torch(f, absolute)
    if np_in:
        dt = features.dtype if features.dtype.kind == "f" else np.float64
        return tuple(o.numpy().astype(dt) for o in out)
    return out


def features_to_joints(features, absolute: bool = True):
    """``(..., T, 263)`` features -> ``(..., T, 22, 3)`` joint positions (recover-from-ric).

    Only the root dims and the ric dims are used.  torch (differentiable) or numpy in, same out.
    """
    _check_features(features)
    f, np_in = _to_torch(features)
    r, xz, y = _root_torch(f, absolute)
    ric = f[..., _SLICES["ric"]].reshape(f.shape[:-1] + (NUM_JOINTS - 1, 3))
    world = _rot_y(ric, -2.0 * r[..., None])
    world = torch.stack(
        [world[..., 0] + xz[..., None, 0], world[..., 1], world[..., 2] + xz[..., None, 1]], dim=-1
    )
    root = torch.stack([xz[..., 0], y, xz[..., 1]], dim=-1)
    out = torch.cat([root[..., None, :], world], dim=-2)
    if np_in:
        return out.numpy().astype(features.dtype if features.dtype.kind == "f" else np.float64)
    return out


# ----------------------------------------------------------------------------- variant conversion


def relative_to_absolute(features):
    """Relative-variant features -> absolute-root variant (dims 0-2 replaced; torch or numpy)."""
    _check_features(features)
    f, np_in = _to_torch(features)
    r, xz, _ = _root_torch(f, absolute=False)
    out = torch.cat([r[..., None], xz, f[..., 3:]], dim=-1)
    return out.numpy().astype(features.dtype) if np_in else out


def start_at_origin(features):
    """Absolute-root features of the same motion moved on the ground so that it starts at the origin
    facing +z (``r[0] = 0``, ``xz[0] = 0``): dims 0-2 change, the others are root-relative already."""
    return relative_to_absolute(absolute_to_relative(features))


def absolute_to_relative(features):
    """Absolute-root features -> relative variant.

    The relative variant assumes the motion starts at the origin facing +z (``r[0] = 0``,
    ``xz[0] = 0``); a different start is lost.  The last frame's root velocities are unknown and
    repeat the previous frame's (0 for a single frame); recovery never reads them.
    """
    _check_features(features)
    f, np_in = _to_torch(features)
    r, xz = f[..., 0], f[..., 1:3]
    T = f.shape[-2]
    if T > 1:
        dr = r[..., 1:] - r[..., :-1]
        d = xz[..., 1:, :] - xz[..., :-1, :]
        d3 = torch.stack([d[..., 0], torch.zeros_like(d[..., 0]), d[..., 1]], dim=-1)
        step = _rot_y(d3, 2.0 * r[..., 1:])[..., [0, 2]]
        dr = torch.cat([dr, dr[..., -1:]], dim=-1)
        step = torch.cat([step, step[..., -1:, :]], dim=-2)
    else:
        dr = torch.zeros_like(r)
        step = torch.zeros_like(xz)
    out = torch.cat([dr[..., None], step, f[..., 3:]], dim=-1)
    return out.numpy().astype(features.dtype) if np_in else out


# ----------------------------------------------------------------------------- normalisation


def compute_mean_std(features_list: Sequence, min_std: float = 1e-6) -> tuple[np.ndarray, np.ndarray]:
    """Per-dimension mean and group-averaged std over a list of ``(T_i, 263)`` feature arrays.

    Within each group of :func:`feature_slices` the per-dim stds are replaced by their mean (as
    HumanML3D's ``cal_mean_variance``).  A group whose std is below ``min_std`` (constant in the
    data, e.g. contacts of a synthetic set) gets std 1 so normalising never divides by zero.
    Returns float32 arrays of shape (263,).
    """
    if len(features_list) == 0:
        raise ValueError("features_list must contain at least one (T, 263) array, got none")
    arrays = []
    for i, f in enumerate(features_list):
        a, _ = _as_numpy(f)
        check_array(f"features_list[{i}]", a, (None, FEATURE_DIM))
        arrays.append(a)
    data = np.concatenate(arrays, axis=0)
    mean = data.mean(axis=0)
    std = data.std(axis=0)
    for sl in _SLICES.values():
        g = std[sl].mean()
        std[sl] = g if g >= min_std else 1.0
    return mean.astype(np.float32), std.astype(np.float32)


def normalize(features, mean, std):
    """``(x - mean) / std`` (broadcast over leading dims)."""
    _check_features(features)
    mean, std = _stats_like(mean, features), _stats_like(std, features)
    return (features - mean) / std


def denormalize(features, mean, std):
    """``x * std + mean``."""
    _check_features(features)
    mean, std = _stats_like(mean, features), _stats_like(std, features)
    return features * std + mean


def _stats_like(a, ref):
    check_array("mean/std", a, (FEATURE_DIM,))
    if isinstance(ref, torch.Tensor):
        return torch.as_tensor(np.asarray(a) if not isinstance(a, torch.Tensor) else a, dtype=ref.dtype, device=ref.device)
    return np.asarray(a, dtype=ref.dtype if ref.dtype.kind == "f" else np.float64)
