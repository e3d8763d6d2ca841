"""Analytic two-bone inverse kinematics (hip-knee-ankle, shoulder-elbow-wrist) on joint positions.

Used by the foot clean-up (``gmd_ros.motion.cleanup``) and the procedural motion generator
(``gmd_ros.data.synth``).  numpy only, metres, any frame (the caller's).
"""
from __future__ import annotations

import numpy as np


def unit(v: np.ndarray, eps: float = 1e-12) -> np.ndarray:
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), eps)


def two_bone_ik(hip, target, knee_ref, l1, l2, forward=None, max_extension: float = 0.9995,
                bias: float = 0.01, aim: bool = False, front: bool = False):
    """Analytic two-bone IK: ``(knee, ankle)`` for hips ``(N, 3)`` reaching for ``target (N, 3)``.

    Bone lengths ``l1`` (hip-knee) and ``l2`` (knee-ankle), scalars or ``(N,)``, are kept exactly.
    The knee lies in the plane through hip, target and ``knee_ref`` on ``knee_ref``'s side; a
    ``bias`` (metres) toward ``forward (N, 3)`` keeps a straight reference leg from flipping; with
    ``front=True`` a reference knee behind the leg (against ``forward``) is mirrored to its front, so
    the knee never bends backwards and does not jump across the leg when the reference does.  The
    hip-ankle distance is clamped to ``[|l1 - l2|, max_extension * (l1 + l2)]``.  An unreachable
    target: the ankle stops on the hip->target line, or with ``aim=True`` the shin points from the
    knee at the target (the same ankle wherever the target is reachable)."""
    hip, target, knee_ref = (np.asarray(a, np.float64) for a in (hip, target, knee_ref))
    l1 = np.broadcast_to(np.asarray(l1, np.float64), hip.shape[:-1])
    l2 = np.broadcast_to(np.asarray(l2, np.float64), hip.shape[:-1])
    d = target - hip
    dist = np.linalg.norm(d, axis=-1)
    u = unit(d)
    u = np.where(dist[..., None] > 1e-9, u, np.array([0.0, -1.0, 0.0]))
    lo = np.abs(l1 - l2) + 1e-6
    hi = np.maximum(max_extension * (l1 + l2), lo)
    dc = np.clip(dist, lo, hi)
    ankle = hip + u * dc[..., None]
    pole = knee_ref - hip
    if forward is not None:
        f = np.asarray(forward, np.float64)
        f_perp = unit(f - (f * u).sum(-1, keepdims=True) * u)
        if front:
            c = (pole * f_perp).sum(-1, keepdims=True)
            pole = pole + (np.abs(c) - c) * f_perp
        pole = pole + bias * f_perp
    perp = pole - (pole * u).sum(-1, keepdims=True) * u
    # degenerate plane (reference knee on the hip-target line and no forward): any perpendicular
    alt = np.cross(u, np.array([1.0, 0.0, 0.0]))
    alt = np.where(np.linalg.norm(alt, axis=-1, keepdims=True) > 1e-6, alt, np.cross(u, np.array([0.0, 0.0, 1.0])))
    n = np.where(np.linalg.norm(perp, axis=-1, keepdims=True) > 1e-9, perp, alt)
    n = unit(n)
    a = (l1 ** 2 + dc ** 2 - l2 ** 2) / (2 * dc)
    hgt = np.sqrt(np.maximum(l1 ** 2 - a ** 2, 0.0))
    knee = hip + u * a[..., None] + n * hgt[..., None]
    if aim:
        ankle = knee + l2[..., None] * unit(target - knee)
    return knee, ankle
