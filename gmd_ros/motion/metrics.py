"""Motion quality metrics (numpy; torch inputs are accepted and detached).

Frames and units: unless a name says otherwise (``root_xy`` = ROS map frame), joints are in the
**HumanML3D frame: metres, y up**, and ground positions are hml ``(x, z)``.  Time is 20 fps
(:data:`gmd_ros.types.FPS`).  Distances are metres, speeds m/s, angles radians, jerk m/s^3.

Definitions follow GMD's published evaluation (see ``gmd-implementation-facts.md``):

- foot skating ratio: feet = joints 10 and 11; horizontal foot speed = frame-to-frame (x, z)
  displacement x fps, also smoothed with a 5-frame moving average; a foot is in contact in a frame
  pair when its height is below 5 cm in both frames; the pair skates when a foot in contact moves
  faster than 0.5 m/s (instantaneous and averaged speed); ratio = skating pairs / all pairs.
- keyframe errors: Traj. err = share of samples with any keyframe farther than the threshold,
  Loc. err = share of keyframes farther than it, Avg. err = mean keyframe distance (root x, z).
- trajectory diversity: RMS distance of repeated samples to their mean trajectory.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Sequence

import numpy as np

from gmd_ros import frames as _frames
from gmd_ros.motion.skeleton import NUM_JOINTS, check_array
from gmd_ros.types import FPS

if TYPE_CHECKING:
    from gmd_ros.maps import DistanceMap

SKATING_FEET = (10, 11)


def _np(a, name: str) -> np.ndarray:
    try:
        import torch

        if isinstance(a, torch.Tensor):
            a = a.detach().cpu().numpy()
    except ImportError:  # pragma: no cover
        pass
    if isinstance(a, (list, tuple)):
        a = np.asarray(a, dtype=np.float64)
    if not isinstance(a, np.ndarray):
        raise ValueError(f"{name} must be an array, got {type(a).__name__}")
    return a.astype(np.float64, copy=False)


def _moving_average(x: np.ndarray, window: int, axis: int) -> np.ndarray:
    """Centred moving average; the ends repeat the edge values ("nearest" padding).

    (The published evaluation's padding at the clip ends is not recorded in the facts file; with
    "nearest" a constant speed stays constant up to the last frame.)
    """
    if window <= 1:
        return x
    from scipy.ndimage import uniform_filter1d

    return uniform_filter1d(x, size=window, axis=axis, mode="nearest")


def foot_skating_ratio(
    joints,
    fps: int = FPS,
    height_threshold: float = 0.05,
    speed_threshold: float = 0.5,
    window: int = 5,
):
    """Share of frame pairs in which a foot in contact slides (GMD's definition; see module doc).

    ``joints``: ``(T, 22, 3)`` or ``(B, T, 22, 3)``, HumanML3D frame (metres, **y up**, floor at
    y = 0).  Returns a float (or ``(B,)`` array) in [0, 1].
    """
    j = _np(joints, "joints")
    check_array("joints", j, (None, NUM_JOINTS, 3), leading=True)
    if j.ndim > 4:
        raise ValueError(f"joints must have shape (T, 22, 3) or (B, T, 22, 3), got {j.shape}")
    if j.shape[-3] < 2:
        raise ValueError(f"joints must have at least 2 frames, got {j.shape[-3]}")
    feet = j[..., list(SKATING_FEET), :]  # (..., T, 2, 3)
    step = feet[..., 1:, :, :] - feet[..., :-1, :, :]
    speed = np.linalg.norm(step[..., [0, 2]], axis=-1) * fps  # (..., T-1, 2)
    speed_avg = _moving_average(speed, window, axis=-2)
    h = feet[..., 1]
    contact = (h[..., :-1, :] < height_threshold) & (h[..., 1:, :] < height_threshold)
    skating = contact & (speed > speed_threshold) & (speed_avg > speed_threshold)
    ratio = skating.any(axis=-1).mean(axis=-1)
    return float(ratio) if np.ndim(ratio) == 0 else ratio


def foot_contact_shares(joints, fps: int = FPS, height_threshold: float = 0.05, speed_threshold: float = 0.5) -> dict:
    """How much of the time the feet stand on the floor: the check beside the skating ratio.

    A foot (toe joint 10 / 11) *stands* in a frame when it is below ``height_threshold`` and moves
    slower than ``speed_threshold`` (horizontal, central differences).  Returns ``per_foot`` (share
    of foot-frames standing), ``support`` (frames with at least one foot standing) and ``double``
    (both).  A walk stands on a foot nearly all the time; a motion whose feet slide or float
    scores low, so a clean-up cannot buy a low skating ratio by lifting the feet.  ``joints``:
    ``(T, 22, 3)``, HumanML3D frame (y up, floor at 0)."""
    j = _np(joints, "joints")
    check_array("joints", j, (None, NUM_JOINTS, 3))
    if j.shape[0] < 2:
        raise ValueError(f"joints must have at least 2 frames, got {j.shape[0]}")
    toe = j[:, list(SKATING_FEET)]
    speed = np.linalg.norm(np.gradient(toe[..., [0, 2]], axis=0), axis=-1) * fps
    stand = (toe[..., 1] < height_threshold) & (speed < speed_threshold)
    return dict(per_foot=float(stand.mean()), support=float(stand.any(1).mean()), double=float(stand.all(1).mean()))


def stride_amplitude(joints) -> float:
    """How far the feet swing about the pelvis: the standard deviation over time of the toes'
    (joints 10 / 11) horizontal offsets from the pelvis (joint 0), mean over both toes and both
    axes, metres.  A walk whose toes stand while the body passes over them swings them by about the
    half stride; a body that glides with its legs held under it scores near 0, and its feet then
    slide at the root's speed.  ``joints``: ``(T, 22, 3)``, HumanML3D frame (y up)."""
    j = _np(joints, "joints")
    check_array("joints", j, (None, NUM_JOINTS, 3))
    offsets = j[:, list(SKATING_FEET)][..., [0, 2]] - j[:, None, 0, [0, 2]]
    return float(offsets.std(axis=0).mean())


@dataclass
class KeyframeErrors:
    """Keyframe errors (metres); ``traj_err`` / ``loc_err`` map threshold (m) -> share in [0, 1]."""

    traj_err: dict[float, float]
    loc_err: dict[float, float]
    avg_err: float
    distances: np.ndarray = field(repr=False)  # (B, K) metres


def keyframe_errors(pred_xz, target_xz, frames, thresholds: Sequence[float] = (0.2, 0.5)) -> KeyframeErrors:
    """Keyframe reaching errors of root ground trajectories.

    ``pred_xz``: ``(T, 2)`` or ``(B, T, 2)`` root ground positions (hml x, z, metres; any planar
    frame works as long as the targets use the same); ``target_xz``: ``(K, 2)`` or ``(B, K, 2)``;
    ``frames``: ``(K,)`` or ``(B, K)`` integer frame indices into the trajectories.  A keyframe
    is "farther than" a threshold when its distance is strictly greater.
    """
    pred = _np(pred_xz, "pred_xz")
    tgt = _np(target_xz, "target_xz")
    if pred.ndim == 2:
        pred = pred[None]
    check_array("pred_xz", pred, (None, None, 2))
    B, T = pred.shape[:2]
    if tgt.ndim == 2:
        tgt = np.broadcast_to(tgt, (B,) + tgt.shape)
    check_array("target_xz", tgt, (B, None, 2))
    K = tgt.shape[1]
    if K == 0:
        raise ValueError("target_xz must contain at least one keyframe")
    fr = np.asarray(frames.detach().cpu().numpy() if hasattr(frames, "detach") else frames)
    if fr.dtype.kind not in "iu":
        if fr.dtype.kind == "f" and np.all(np.isfinite(fr)) and np.all(fr == np.round(fr)):
            fr = fr.astype(np.int64)
        else:
            raise ValueError(f"frames must be integer frame indices, got dtype {fr.dtype}")
    if fr.ndim == 1:
        fr = np.broadcast_to(fr, (B, fr.shape[0]))
    if fr.shape != (B, K):
        raise ValueError(f"frames must have shape ({K},) or ({B}, {K}), got {fr.shape}")
    if fr.min() < 0 or fr.max() >= T:
        raise ValueError(f"frames must lie in [0, {T - 1}], got {fr.min()}..{fr.max()}")
    at = np.take_along_axis(pred, fr[..., None].astype(np.int64), axis=1)  # (B, K, 2)
    d = np.linalg.norm(at - tgt, axis=-1)
    traj = {float(th): float((d > th).any(axis=1).mean()) for th in thresholds}
    loc = {float(th): float((d > th).mean()) for th in thresholds}
    return KeyframeErrors(traj_err=traj, loc_err=loc, avg_err=float(d.mean()), distances=d)


def trajectory_diversity(samples_xz) -> float:
    """RMS distance (metres) of ``(N, T, 2)`` repeated samples to their mean trajectory (N >= 2)."""
    s = _np(samples_xz, "samples_xz")
    check_array("samples_xz", s, (None, None, 2))
    if s.shape[0] < 2:
        raise ValueError(f"samples_xz needs at least 2 samples, got {s.shape[0]}")
    mean = s.mean(axis=0, keepdims=True)
    return float(np.sqrt(((s - mean) ** 2).sum(-1).mean()))


def obstacle_penetration(root_xy, sdf: "DistanceMap", radius: float = 0.0) -> float:
    """Share of frames whose root disc (``radius`` metres) overlaps an obstacle.

    ``root_xy``: ``(T, 2)`` root ground positions in the **map frame** (ROS x, y, metres);
    ``sdf``: the map (:class:`~gmd_ros.maps.DistanceMap`, its signed distance in metres, negative
    inside obstacles).  A frame penetrates when ``sdf(root) < radius``.
    """
    xy = _np(root_xy, "root_xy")
    check_array("root_xy", xy, (None, 2))
    if xy.shape[0] == 0:
        raise ValueError("root_xy must have at least 1 frame, got 0")
    if not np.isfinite(radius) or radius < 0:
        raise ValueError(f"radius must be finite and >= 0, got {radius}")
    d = _np(sdf.query(xy), "sdf output").reshape(-1)
    if not np.all(np.isfinite(d)):
        raise ValueError("sdf returned NaN or inf")
    return float((d < radius).mean())


def heading_error(yaw, goal_yaw):
    """Absolute wrapped difference ``|wrap(yaw - goal_yaw)|`` in radians, in [0, pi].

    Pass the yaw at the goal frame (e.g. ``yaw[-1]``); both in the same frame (map or local).
    Arrays broadcast; returns a float for scalars.
    """
    y = _np(np.asarray(yaw, dtype=np.float64) if not hasattr(yaw, "detach") else yaw, "yaw")
    g = _np(np.asarray(goal_yaw, dtype=np.float64) if not hasattr(goal_yaw, "detach") else goal_yaw, "goal_yaw")
    for name, a in (("yaw", y), ("goal_yaw", g)):
        if np.isnan(a).any():
            raise ValueError(f"{name} contains NaN")
        if np.isinf(a).any():
            raise ValueError(f"{name} contains inf")
    e = np.abs(_frames.wrap_angle(y - g))
    return float(e) if np.ndim(e) == 0 else e


def mean_jerk(joints, fps: int = FPS) -> float:
    """Mean magnitude of the third time derivative of joint positions, m/s^3.

    ``joints``: ``(T, 22, 3)`` (any frame: the value is rotation invariant), T >= 4.  Third finite
    differences x fps^3, Euclidean norm per joint, averaged over joints and frames.
    """
    j = _np(joints, "joints")
    check_array("joints", j, (None, NUM_JOINTS, 3))
    if j.shape[0] < 4:
        raise ValueError(f"joints must have at least 4 frames for jerk, got {j.shape[0]}")
    jerk = np.diff(j, n=3, axis=0) * float(fps) ** 3
    return float(np.linalg.norm(jerk, axis=-1).mean())


def jitter(joints, sigma: float = 2.0) -> float:
    """High-frequency shake of a motion, in **centimetres**: the RMS distance of the joints from
    their Gaussian-smoothed copy (``sigma`` frames, 2 by default = 0.1 s at 20 fps; the ends use
    "nearest" padding).  ``joints``: ``(T, 22, 3)`` metres (any frame), T >= 2.  Procedural walks
    score about 3, real captured walks 2.4-3.3, a person standing still well under 1."""
    from scipy.ndimage import gaussian_filter1d

    j = _np(joints, "joints")
    check_array("joints", j, (None, NUM_JOINTS, 3))
    if j.shape[0] < 2:
        raise ValueError(f"joints must have at least 2 frames for jitter, got {j.shape[0]}")
    if not np.isfinite(sigma) or sigma <= 0:
        raise ValueError(f"sigma must be finite and > 0, got {sigma}")
    smooth = gaussian_filter1d(j, sigma, axis=0, mode="nearest")
    return float(np.sqrt(((j - smooth) ** 2).sum(-1).mean()) * 100.0)
