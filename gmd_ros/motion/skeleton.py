"""The 22-joint HumanML3D (SMPL body) skeleton: topology, rest offsets, rotations, FK and IK.

Coordinates are HumanML3D's: metres, y up, the rest pose faces +z and has its left side on +x.

Rotation convention (BVH-like, standard hierarchy)
--------------------------------------------------
``rotations[..., j, :]`` is the *local* rotation of joint ``j`` (unit quaternion, ``w, x, y, z``)
relative to its parent; joint 0's rotation is global.  With ``G[j] = G[parent(j)] * R[j]``::

    pos[0] = root_pos
    pos[j] = pos[parent(j)] + G[parent(j)] (offsets[j])

so the rotation of joint ``j`` turns the bones that start at ``j`` (towards its children).  Leaf
joints (feet 10/11, head 15, wrists 20/21) carry identity rotations.  This is the convention of
BVH files, which is why :mod:`gmd_ros.motion.export` can write it directly.  (HumanML3D's own
``Skeleton`` stores at index ``j`` the rotation of the bone that *ends* at ``j`` and restarts every
kinematic chain from the root; the positions are the same, only the bookkeeping differs.)

All quaternion / 6D / FK / IK functions accept numpy arrays or torch tensors and return the same
kind; torch paths are differentiable.  Internally everything is computed in torch.
"""
from __future__ import annotations

import functools
from typing import Callable, Optional

import numpy as np
import torch

NUM_JOINTS = 22

JOINT_NAMES: list[str] = [
    "pelvis", "left_hip", "right_hip", "spine1", "left_knee", "right_knee", "spine2",
    "left_ankle", "right_ankle", "spine3", "left_foot", "right_foot", "neck", "left_collar",
    "right_collar", "head", "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist",
]

PARENTS: list[int] = [-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19]

KINEMATIC_CHAIN: list[list[int]] = [
    [0, 2, 5, 8, 11], [0, 1, 4, 7, 10], [0, 3, 6, 9, 12, 15], [9, 14, 17, 19, 21], [9, 13, 16, 18, 20],
]

# r_hip, l_hip, r_shoulder, l_shoulder: the facing direction is up x (right - left).
FACE_JOINTS: list[int] = [2, 1, 17, 16]

# left ankle, right ankle, left foot (toe base), right foot
FOOT_JOINTS: list[int] = [7, 8, 10, 11]
LEFT_FOOT_JOINTS: list[int] = [7, 10]
RIGHT_FOOT_JOINTS: list[int] = [8, 11]

# HumanML3D's published unit bone directions ("raw offsets", paramUtil.t2m_raw_offsets facts):
# hips sideways, legs and arms straight down, spine up, toes and head forward (+z).
RAW_OFFSETS = np.array(
    [
        [0, 0, 0], [1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, -1, 0], [0, 1, 0],
        [0, -1, 0], [0, -1, 0], [0, 1, 0], [0, 0, 1], [0, 0, 1], [0, 1, 0], [1, 0, 0],
        [-1, 0, 0], [0, 0, 1], [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0], [0, -1, 0],
        [0, -1, 0],
    ],
    dtype=np.float64,
)

# Bone lengths (metres) of the reference body, a person about 1.7 m tall (joint centres, so the
# head joint sits about 1.5 m above the ankles).  Index = the joint the bone ends at.
BONE_LENGTHS = np.array(
    [
        0.0,  # pelvis (root)
        0.11, 0.11,  # hips
        0.11,  # spine1
        0.40, 0.40,  # knees
        0.14,  # spine2
        0.40, 0.40,  # ankles
        0.06,  # spine3
        0.14, 0.14,  # feet (toe base)
        0.22,  # neck
        0.14, 0.14,  # collars
        0.10,  # head
        0.12, 0.12,  # shoulders
        0.26, 0.26,  # elbows
        0.25, 0.25,  # wrists
    ],
    dtype=np.float64,
)

CHILDREN: list[list[int]] = [[c for c, p in enumerate(PARENTS) if p == j] for j in range(NUM_JOINTS)]

# Joints with several children need a full rotation from two bone directions: (primary child,
# (left child, right child)) -> the primary bone and the left-minus-right vector.
_MULTI_CHILD_FRAMES: dict[int, tuple[int, int, int]] = {0: (3, 1, 2), 9: (12, 13, 14)}


def rest_offsets() -> np.ndarray:
    """(22, 3) rest offsets in metres (joint minus parent in the rest pose, y up, facing +z)."""
    return RAW_OFFSETS * BONE_LENGTHS[:, None]


def rest_pose() -> np.ndarray:
    """(22, 3) joint positions of the rest pose with the pelvis at the origin."""
    off = rest_offsets()
    pos = np.zeros((NUM_JOINTS, 3))
    for j in range(1, NUM_JOINTS):
        pos[j] = pos[PARENTS[j]] + off[j]
    return pos


# ----------------------------------------------------------------------------- validation


def check_array(name: str, a, shape: tuple[Optional[int], ...], leading: bool = False) -> None:
    """Raise ``ValueError`` unless ``a`` has ``shape`` (``None`` = any size) and is finite.

    With ``leading=True`` any number of extra leading (batch) dimensions is allowed.
    """
    if not isinstance(a, (np.ndarray, torch.Tensor)):
        raise ValueError(f"{name} must be a numpy array or torch tensor, got {type(a).__name__}")
    got = tuple(a.shape)
    want = "(" + ", ".join("N" if s is None else str(s) for s in shape) + ("," if len(shape) == 1 else "") + ")"
    if leading:
        want = "(..., " + want[1:]
    ok = len(got) >= len(shape) if leading else len(got) == len(shape)
    if ok:
        tail = got[len(got) - len(shape):]
        ok = all(s is None or s == g for s, g in zip(shape, tail))
    if not ok:
        raise ValueError(f"{name} must have shape {want}, got {got}")
    if isinstance(a, torch.Tensor):
        bad_nan = bool(torch.isnan(a).any()) if a.is_floating_point() else False
        bad_inf = bool(torch.isinf(a).any()) if a.is_floating_point() else False
    else:
        if a.dtype.kind not in "fiub":
            raise ValueError(f"{name} must be numeric, got dtype {a.dtype}")
        bad_nan = bool(np.isnan(a).any()) if a.dtype.kind == "f" else False
        bad_inf = bool(np.isinf(a).any()) if a.dtype.kind == "f" else False
    if bad_nan:
        raise ValueError(f"{name} contains NaN")
    if bad_inf:
        raise ValueError(f"{name} contains inf")


# ----------------------------------------------------------------------------- numpy/torch dual


def _to_torch(a):
    if isinstance(a, torch.Tensor):
        return a
    return torch.from_numpy(np.array(a, dtype=np.float64, copy=True, order="C"))


def dual(fn: Callable) -> Callable:
    """Run ``fn`` in torch; if the first array argument was numpy, return numpy (its float dtype)."""

    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        first = next((a for a in args if isinstance(a, (np.ndarray, torch.Tensor))), None)
        if first is None or isinstance(first, torch.Tensor):
            return fn(*args, **kwargs)
        dtype = first.dtype if first.dtype.kind == "f" else np.float64
        targs = [_to_torch(a) if isinstance(a, np.ndarray) else a for a in args]
        tkw = {k: _to_torch(v) if isinstance(v, np.ndarray) else v for k, v in kwargs.items()}
        out = fn(*targs, **tkw)

        def back(o):
            if isinstance(o, torch.Tensor):
                return o.detach().cpu().numpy().astype(dtype, copy=False)
            if isinstance(o, tuple):
                return tuple(back(x) for x in o)
            return o

        return back(out)

    return wrapper


def _like(a: torch.Tensor, ref: torch.Tensor) -> torch.Tensor:
    return a.to(dtype=ref.dtype, device=ref.device)


# ----------------------------------------------------------------------------- quaternions (w, x, y, z)


@dual
def quat_normalize(q):
    """Unit quaternion(s), ``(..., 4)``."""
    return q / torch.linalg.norm(q, dim=-1, keepdim=True).clamp_min(1e-12)


@dual
def quat_conjugate(q):
    """Conjugate (= inverse of a unit quaternion), ``(..., 4)``."""
    return torch.cat([q[..., :1], -q[..., 1:]], dim=-1)


@dual
def quat_mul(a, b):
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), ``(..., 4)``."""
    aw, ax, ay, az = a.unbind(-1)
    bw, bx, by, bz = b.unbind(-1)
    return torch.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        dim=-1,
    )


@dual
def quat_rotate(q, v):
    """Rotate vectors ``v (..., 3)`` by unit quaternions ``q (..., 4)`` (broadcasting)."""
    u, v = torch.broadcast_tensors(q[..., 1:], v)
    w = q[..., :1].expand(u.shape[:-1] + (1,))
    uv = torch.cross(u, v, dim=-1)
    uuv = torch.cross(u, uv, dim=-1)
    return v + 2.0 * (w * uv + uuv)


@dual
def quat_from_axis_angle(axis, angle):
    """Quaternion of a rotation by ``angle (...)`` radians about unit ``axis (..., 3)``."""
    axis = axis / torch.linalg.norm(axis, dim=-1, keepdim=True).clamp_min(1e-12)
    half = 0.5 * angle
    return torch.cat([torch.cos(half)[..., None], torch.sin(half)[..., None] * axis], dim=-1)


@dual
def quat_to_matrix(q):
    """``(..., 4)`` unit quaternions -> ``(..., 3, 3)`` rotation matrices (column vectors)."""
    q = q / torch.linalg.norm(q, dim=-1, keepdim=True).clamp_min(1e-12)
    w, x, y, z = q.unbind(-1)
    m = torch.stack(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dim=-1,
    )
    return m.reshape(q.shape[:-1] + (3, 3))


@dual
def matrix_to_quat(m):
    """``(..., 3, 3)`` rotation matrices -> ``(..., 4)`` unit quaternions with ``w >= 0``."""
    m00, m01, m02 = m[..., 0, 0], m[..., 0, 1], m[..., 0, 2]
    m10, m11, m12 = m[..., 1, 0], m[..., 1, 1], m[..., 1, 2]
    m20, m21, m22 = m[..., 2, 0], m[..., 2, 1], m[..., 2, 2]
    # four candidate (unnormalised) quaternions, pick the best conditioned one per element
    cands = torch.stack(
        [
            torch.stack([1 + m00 + m11 + m22, m21 - m12, m02 - m20, m10 - m01], -1),
            torch.stack([m21 - m12, 1 + m00 - m11 - m22, m01 + m10, m02 + m20], -1),
            torch.stack([m02 - m20, m01 + m10, 1 - m00 + m11 - m22, m12 + m21], -1),
            torch.stack([m10 - m01, m02 + m20, m12 + m21, 1 - m00 - m11 + m22], -1),
        ],
        dim=-2,
    )
    diag = torch.stack([m00 + m11 + m22, m00 - m11 - m22, -m00 + m11 - m22, -m00 - m11 + m22], -1)
    best = diag.argmax(dim=-1)
    q = torch.gather(cands, -2, best[..., None, None].expand(best.shape + (1, 4))).squeeze(-2)
    q = q / torch.linalg.norm(q, dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.where(q[..., :1] < 0, -q, q)


@dual
def quat_between(u, v):
    """Smallest rotation taking direction ``u (..., 3)`` to direction ``v (..., 3)`` (unit quaternion)."""
    u, v = torch.broadcast_tensors(u, v)
    u = u / torch.linalg.norm(u, dim=-1, keepdim=True).clamp_min(1e-12)
    v = v / torch.linalg.norm(v, dim=-1, keepdim=True).clamp_min(1e-12)
    w = 1.0 + (u * v).sum(-1, keepdim=True)
    xyz = torch.cross(u, v, dim=-1)
    # antiparallel: rotate by pi about any axis perpendicular to u
    anti = (w[..., 0] < 1e-9)
    if bool(anti.any()):
        ex = torch.zeros_like(u)
        ex[..., 0] = 1.0
        ey = torch.zeros_like(u)
        ey[..., 1] = 1.0
        pick = torch.where((u[..., :1].abs() < 0.9), ex, ey)
        perp = torch.cross(u, pick, dim=-1)
        w = torch.where(anti[..., None], torch.zeros_like(w), w)
        xyz = torch.where(anti[..., None], perp, xyz)
    q = torch.cat([w, xyz], dim=-1)
    return q / torch.linalg.norm(q, dim=-1, keepdim=True).clamp_min(1e-12)


@dual
def quat_about_y(angle):
    """Quaternion of a rotation by ``angle (...)`` radians about +y: ``(cos a/2, 0, sin a/2, 0)``."""
    half = 0.5 * angle
    z = torch.zeros_like(half)
    return torch.stack([torch.cos(half), z, torch.sin(half), z], dim=-1)


# ----------------------------------------------------------------------------- continuous 6D


@dual
def matrix_to_cont6d(m):
    """``(..., 3, 3)`` -> ``(..., 6)``: the first two matrix columns, concatenated (HumanML3D layout)."""
    return torch.cat([m[..., :, 0], m[..., :, 1]], dim=-1)


@dual
def cont6d_to_matrix(d6):
    """``(..., 6)`` -> ``(..., 3, 3)`` by Gram-Schmidt (Zhou et al. 2019 continuous representation)."""
    a = d6[..., 0:3]
    b = d6[..., 3:6]
    x = a / torch.linalg.norm(a, dim=-1, keepdim=True).clamp_min(1e-12)
    b = b - (x * b).sum(-1, keepdim=True) * x
    y = b / torch.linalg.norm(b, dim=-1, keepdim=True).clamp_min(1e-12)
    z = torch.cross(x, y, dim=-1)
    return torch.stack([x, y, z], dim=-1)


@dual
def quat_to_cont6d(q):
    """``(..., 4)`` quaternions -> ``(..., 6)`` continuous 6D."""
    return matrix_to_cont6d(quat_to_matrix(q))


@dual
def cont6d_to_quat(d6):
    """``(..., 6)`` continuous 6D -> ``(..., 4)`` unit quaternions."""
    return matrix_to_quat(cont6d_to_matrix(d6))


# ----------------------------------------------------------------------------- FK / IK


def _offsets_tensor(offsets, ref: torch.Tensor) -> torch.Tensor:
    if offsets is None:
        offsets = rest_offsets()
    check_array("offsets", offsets, (NUM_JOINTS, 3))
    return _like(_to_torch(offsets), ref)


@dual
def forward_kinematics(root_pos, rotations, offsets=None):
    """Joint positions ``(..., T, 22, 3)`` from root positions ``(..., T, 3)`` and local rotations.

    ``rotations`` are ``(..., T, 22, 4)`` unit quaternions (w, x, y, z) in the convention of the
    module docstring; ``offsets`` default to :func:`rest_offsets`.  Metres, y up.
    """
    check_array("root_pos", root_pos, (None, 3), leading=True)
    check_array("rotations", rotations, (None, NUM_JOINTS, 4), leading=True)
    if tuple(root_pos.shape[:-1]) != tuple(rotations.shape[:-2]):
        raise ValueError(
            f"root_pos {tuple(root_pos.shape)} and rotations {tuple(rotations.shape)} disagree on frames"
        )
    rotations = _like(rotations, root_pos)
    off = _offsets_tensor(offsets, root_pos)
    rotations = rotations / torch.linalg.norm(rotations, dim=-1, keepdim=True).clamp_min(1e-12)
    glob: list[torch.Tensor] = [rotations[..., 0, :]]
    pos: list[torch.Tensor] = [root_pos]
    for j in range(1, NUM_JOINTS):
        p = PARENTS[j]
        pos.append(pos[p] + quat_rotate(glob[p], off[j].expand_as(root_pos)))
        glob.append(quat_mul(glob[p], rotations[..., j, :]))
    return torch.stack(pos, dim=-2)


@dual
def forward_kinematics_cont6d(root_pos, rot6d, offsets=None):
    """Like :func:`forward_kinematics` with ``(..., T, 22, 6)`` continuous-6D local rotations."""
    check_array("rot6d", rot6d, (None, NUM_JOINTS, 6), leading=True)
    return forward_kinematics(root_pos, cont6d_to_quat(rot6d), offsets)


def _normalize(v: torch.Tensor) -> torch.Tensor:
    return v / torch.linalg.norm(v, dim=-1, keepdim=True).clamp_min(1e-12)


def _frame_from(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """Orthonormal frame (columns) with e1 along ``a`` and e2 in the (a, b) plane."""
    e1 = _normalize(a)
    e2 = _normalize(b - (b * e1).sum(-1, keepdim=True) * e1)
    e3 = torch.cross(e1, e2, dim=-1)
    return torch.stack([e1, e2, e3], dim=-1)


@dual
def rotations_from_positions(joints, offsets=None):
    """Inverse kinematics: local rotations ``(..., T, 22, 4)`` from joint positions ``(..., T, 22, 3)``.

    Single-child joints get the smallest rotation that aligns the rest bone with the observed
    bone (twist about the bone is not observable from positions and is set to zero, as in
    HumanML3D's feature extraction).  Joints with several children (pelvis, spine3) get the full
    rotation fixed by the spine bone and the left-right vector.  Leaves get identity.  Feeding the
    result to :func:`forward_kinematics` with the same offsets reproduces the positions whenever
    the bone lengths match the offsets.
    """
    check_array("joints", joints, (None, NUM_JOINTS, 3), leading=True)
    off = _offsets_tensor(offsets, joints)
    batch = joints.shape[:-2]
    ident = torch.zeros(batch + (4,), dtype=joints.dtype, device=joints.device)
    ident[..., 0] = 1.0
    glob: list[Optional[torch.Tensor]] = [None] * NUM_JOINTS
    local: list[torch.Tensor] = [ident] * NUM_JOINTS
    for j in range(NUM_JOINTS):
        p = PARENTS[j]
        parent_glob = ident if p < 0 else glob[p]
        kids = CHILDREN[j]
        if not kids:
            g = parent_glob
        elif len(kids) == 1:
            c = kids[0]
            bone = joints[..., c, :] - joints[..., j, :]
            bone_in_parent = quat_rotate(quat_conjugate(parent_glob), bone)
            r = quat_between(off[c].expand_as(bone_in_parent), bone_in_parent)
            g = quat_mul(parent_glob, r)
        else:
            prim, left, right = _MULTI_CHILD_FRAMES[j]
            rest = _frame_from(off[prim], off[left] - off[right])
            obs = _frame_from(
                joints[..., prim, :] - joints[..., j, :], joints[..., left, :] - joints[..., right, :]
            )
            g = matrix_to_quat(obs @ rest.transpose(-1, -2).expand_as(obs))
        glob[j] = g
        local[j] = ident if p < 0 and not kids else quat_mul(quat_conjugate(parent_glob), g)
    return torch.stack(local, dim=-2)


@dual
def bone_lengths_of(joints):
    """``(..., 22)`` lengths of the bone ending at each joint (0 for the root)."""
    check_array("joints", joints, (None, NUM_JOINTS, 3), leading=True)
    parents = torch.tensor([max(p, 0) for p in PARENTS], device=joints.device)
    return torch.linalg.norm(joints - joints[..., parents, :], dim=-1)


# ----------------------------------------------------------------------------- an example motion


def example_walk(
    frames: int = 60,
    speed: float = 1.2,
    yaw: float = 0.0,
    turn_rate: float = 0.0,
    start_xz: tuple[float, float] = (0.0, 0.0),
    fps: int = 20,
) -> tuple[np.ndarray, np.ndarray]:
    """A simple procedural walk for tests and demos: ``(root_pos (T, 3), rotations (T, 22, 4))``.

    ``yaw`` is the initial rotation about +y (radians; 0 faces +z, pi/2 faces +x); the body turns
    at ``turn_rate`` rad/s and moves along its facing at ``speed`` m/s.  HumanML3D frame, metres.
    Not a realistic gait (feet slide); it only exercises every joint smoothly.
    """
    t = np.arange(frames) / fps
    phase = 2 * np.pi * 1.8 * t
    heading = yaw + turn_rate * t
    ex, ey = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    rot = np.zeros((frames, NUM_JOINTS, 4))
    rot[..., 0] = 1.0

    def ax(axis, ang):
        return quat_from_axis_angle(np.broadcast_to(axis, (frames, 3)), np.asarray(ang, dtype=np.float64))

    # pelvis: heading about y, a little tilt about x and sway about z
    rot[:, 0] = quat_mul(ax(ey, heading), quat_mul(ax(ex, 0.05 * np.sin(phase)), ax(np.array([0, 0, 1.0]), 0.04 * np.sin(phase / 2))))
    # hip joints (bones start at hips -> knees): flex about x, legs in antiphase
    rot[:, 1] = ax(ex, -0.45 * np.sin(phase / 2))
    rot[:, 2] = ax(ex, 0.45 * np.sin(phase / 2))
    rot[:, 4] = ax(ex, 0.5 * (1 + np.sin(phase / 2 + 1.0)))
    rot[:, 5] = ax(ex, 0.5 * (1 - np.sin(phase / 2 + 1.0)))
    rot[:, 7] = ax(ex, 0.15 * np.sin(phase))
    rot[:, 8] = ax(ex, -0.15 * np.sin(phase))
    rot[:, 3] = ax(ey, 0.08 * np.sin(phase / 2))
    rot[:, 6] = ax(ex, 0.05 + 0.02 * np.sin(phase))
    rot[:, 12] = ax(ex, -0.1 * np.sin(phase))
    # arms: shoulders (bones collar->shoulder start at collars 13/14, upper arm at 16/17)
    rot[:, 16] = ax(ex, 0.4 * np.sin(phase / 2))
    rot[:, 17] = ax(ex, -0.4 * np.sin(phase / 2))
    rot[:, 18] = ax(ex, -0.3 - 0.1 * np.sin(phase / 2))
    rot[:, 19] = ax(ex, -0.3 + 0.1 * np.sin(phase / 2))
    rot[:, 13] = ax(np.array([0, 0, 1.0]), 0.1 + 0.0 * t)
    rot[:, 14] = ax(np.array([0, 0, 1.0]), -0.1 + 0.0 * t)
    # root path: integrate the facing direction (+z rotated by heading about y)
    dt = 1.0 / fps
    vel = speed * np.stack([np.sin(heading), np.zeros_like(t), np.cos(heading)], -1)
    root = np.zeros((frames, 3))
    root[1:] = np.cumsum(vel[1:] * dt, axis=0)
    root[:, 0] += start_xz[0]
    root[:, 2] += start_xz[1]
    root[:, 1] = 0.86 + 0.02 * np.cos(phase)
    return root, quat_normalize(rot)
