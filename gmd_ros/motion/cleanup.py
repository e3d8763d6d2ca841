"""Optional foot clean-up of generated motion: grounding and foot locking with two-bone leg IK.

A small, briefly trained motion model lets the feet slide while they are on the ground (foot
skating) and sink below the floor.  This module is a *post-process* on joint positions: it does not
change the model or its features, and a planner that uses it (``PlannerSettings.post.foot_cleanup``)
keeps the raw features and records the skating ratio before and after (``foot_skating_raw`` /
``foot_skating`` in ``MotionResult.costs``), so the clean-up is visible, not hidden.

Frame and units: joints ``(T, 22, 3)`` in the **HumanML3D frame** (metres, y up, floor at y = 0),
20 fps.  Legs: hip 1/2 -> knee 4/5 -> ankle 7/8 -> toe base ("foot") 10/11, left/right.

- :func:`ground` shifts the motion vertically so that the lowest foot point (joints 7, 8, 10, 11)
  sits at y = 0.  ``mode="clip"`` (default) uses one offset for the whole clip (the shape of the
  motion is untouched and no joint ends below the floor).  ``mode="robust"`` puts the floor at the
  median (``quantile=0.5``) of the per-frame lowest foot point: in walking or running a foot is on
  the floor in most frames, so that is where the body stands, and one jittery outlier frame does not
  lift the whole clip into the air; :func:`clean_motion` uses it and lifts the feet still under the
  floor by IK (floor constraint of :func:`lock_feet`).  ``mode="smooth"`` uses a per-frame floor:
  a running minimum of the lowest foot point over ``window`` frames (one gait cycle: a foot touches
  the floor somewhere in it), Gaussian-smoothed; it also removes a slow drift of the root height,
  at the cost of leaving a foot up to a few mm under the floor where the smoothing rounds a dip.
- :func:`detect_contacts` gives per-foot contact flags ``(T, 2)`` (left, right): from the model's
  contact labels (feature dims 259-262: left ankle, left toe, right ankle, right toe) when given,
  else from the toe height and horizontal speed, both with hysteresis (a foot enters contact when
  it is lower than ``h_on`` and slower than ``v_on``, and leaves it only when it rises above
  ``h_off`` or moves faster than ``v_off``).  Labels are also gated by height (``label_max_height``)
  so a label cannot drag a lifted foot down.  Short gaps are filled, short contacts dropped.
- :func:`lock_feet` pins, for each contact interval, the toe and ankle at their positions at the
  interval's middle (``anchor="middle"``) or start, with the toe projected onto the floor (y = 0)
  and the ankle kept at the anchor's toe->ankle direction and the clip's mean foot length.  Each
  leg is then re-solved with analytic two-bone IK from the (unchanged) hip, keeping the clip's own
  mean thigh / shin lengths; the knee stays in the plane of the original knee (hip, target ankle,
  original knee), with a slight bias to the body's forward direction so a straight leg cannot flip
  backwards.  Unreachable targets are handled by clamping the leg extension to
  ``max_extension * (thigh + shin)``: the target first slides from the pin back toward the frame's
  own ankle just far enough to be reachable (the foot stays near the floor; it slides a little in
  those frames), then the IK clamps whatever is left along the hip->target line.
  The pin is blended in and out over ``blend`` frames (smoothstep weights, bone lengths blended
  from the frame's own to the clip means too; the ramps move a foot horizontally but never lower
  it), so there are no pops.  Frames out of contact and
  out of the blend ramps are left exactly as they are.
- :func:`plant_feet` (the default of :func:`clean_motion`) decides, for every frame of each foot,
  **stance or swing** (:func:`plan_stances`), instead of pinning only the frames a heuristic calls
  contacts: a toe that is low but moving is either planted (a stance grows from the slowest low
  frame while the toe stays low, near the pin and within the leg's reach; a heel-off roll about the
  toe, up to ``max_pitch``, extends the reach) or, between two stances, carried from one pin to the
  next on a minimum-jerk ease and lifted on a swing arc of at least ``clearance`` (0.10 m; the
  procedural data's fast-moving toes are 0.09 / 0.12 m up at p10 / median).  :func:`lock_feet` is
  ``method="lock"``: it leaves a low, fast toe where the model put it, and that is where most of its
  remaining skating comes from.  Judge either one with
  :func:`gmd_ros.motion.metrics.foot_contact_shares` beside the skating ratio: a clean-up that
  lifted every sliding foot off the floor would score zero skating with the feet in the air.
- :func:`clean_motion` = :func:`ground` (``mode="robust"``) then :func:`plant_feet` (or
  :func:`lock_feet` with ``method="lock"``).

Limitations: positions only (no rotations are re-derived; a caller that needs rotations can run
:func:`gmd_ros.motion.skeleton.rotations_from_positions` on the result); :func:`lock_feet` keeps one
foot orientation for a whole contact (no heel-off roll); the pelvis is never moved, so a pin
farther than the leg can reach slides the foot (``lock``) or ends the stance (``plant``) instead of
lowering the body; the upper body and the root trajectory are unchanged (the root path still
follows the model).  :func:`plant_feet` re-poses every frame of a leg that has a stance: the legs
become the clean-up's (stepping timed by the model's slow, low toe frames), not the model's own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from scipy.ndimage import gaussian_filter1d

from gmd_ros.motion.ik import two_bone_ik, unit as _unit
from gmd_ros.motion.skeleton import NUM_JOINTS, check_array
from gmd_ros.types import FPS

FOOT_POINTS = (7, 8, 10, 11)
KNEE_SIGMA = 2.0  # frames: the low-pass of the knee plane in plant_feet
KNEE_BIAS = 0.10  # metres toward the front added to that plane's pole
# (hip, knee, ankle, toe) per leg, left then right
LEGS = ((1, 4, 7, 10), (2, 5, 8, 11))


def _as_joints(joints) -> tuple[np.ndarray, object]:
    try:
        import torch

        if isinstance(joints, torch.Tensor):
            return joints.detach().cpu().numpy().astype(np.float64), joints
    except ImportError:  # pragma: no cover
        pass
    a = np.asarray(joints)
    return a.astype(np.float64), a


def _back(out: np.ndarray, like):
    try:
        import torch

        if isinstance(like, torch.Tensor):
            return torch.as_tensor(out, dtype=like.dtype, device=like.device)
    except ImportError:  # pragma: no cover
        pass
    dtype = like.dtype if like.dtype.kind == "f" else np.float64
    return out.astype(dtype)


def _check(j: np.ndarray) -> None:
    check_array("joints", j, (None, NUM_JOINTS, 3))
    if j.shape[0] < 1:
        raise ValueError("joints must have at least 1 frame")


# ----------------------------------------------------------------------------- grounding


def floor_offsets(joints, mode: str = "clip", window: int = 21, sigma: float = 3.0,
                  quantile: float = 0.5) -> np.ndarray:
    """Per-frame floor height ``(T,)`` (metres) that :func:`ground` subtracts; see module doc."""
    j, _ = _as_joints(joints)
    _check(j)
    low = j[:, list(FOOT_POINTS), 1].min(axis=1)
    if mode == "clip":
        return np.full(j.shape[0], low.min())
    if mode == "robust":
        return np.full(j.shape[0], np.quantile(low, quantile))
    if mode != "smooth":
        raise ValueError(f"mode must be 'clip', 'robust' or 'smooth', got {mode!r}")
    from scipy.ndimage import gaussian_filter1d, minimum_filter1d

    floor = minimum_filter1d(low, size=max(1, int(window)), mode="nearest")
    if sigma > 0:
        floor = gaussian_filter1d(floor, sigma, mode="nearest")
    return floor


def ground(joints, mode: str = "clip", window: int = 21, sigma: float = 3.0, quantile: float = 0.5):
    """Shift the motion vertically so the lowest foot point is at y = 0 (see module doc).

    ``joints``: ``(T, 22, 3)`` HumanML3D frame, numpy or torch (same kind back)."""
    j, like = _as_joints(joints)
    out = j.copy()
    out[..., 1] -= floor_offsets(j, mode, window, sigma, quantile)[:, None]
    return _back(out, like)


# ----------------------------------------------------------------------------- contacts


def _hysteresis(enter: np.ndarray, stay: np.ndarray) -> np.ndarray:
    c = np.zeros(enter.shape, bool)
    on = False
    for t in range(enter.shape[0]):
        on = bool(enter[t]) if not on else bool(stay[t])
        c[t] = on
    return c


def _intervals(c: np.ndarray) -> list[tuple[int, int]]:
    """Inclusive (start, end) runs of True."""
    d = np.diff(np.concatenate([[0], c.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def _tidy(c: np.ndarray, min_len: int, max_gap: int) -> np.ndarray:
    c = c.copy()
    runs = _intervals(c)
    for (s0, e0), (s1, _) in zip(runs[:-1], runs[1:]):
        if s1 - e0 - 1 <= max_gap:
            c[e0 + 1:s1] = True
    for s, e in _intervals(c):
        if e - s + 1 < min_len:
            c[s:e + 1] = False
    return c


def _horizontal_speed(p: np.ndarray, fps: float) -> np.ndarray:
    """(T, ...) positions -> (T, ...) horizontal (x, z) speed, central differences, m/s."""
    if p.shape[0] < 2:
        return np.zeros(p.shape[:-1])
    v = np.gradient(p[..., [0, 2]], axis=0) * fps
    return np.linalg.norm(v, axis=-1)


def detect_contacts(
    joints,
    contacts=None,
    fps: float = FPS,
    h_on: float = 0.05,
    h_off: float = 0.08,
    v_on: float = 1.0,
    v_off: float = 1.5,
    label_on: float = 0.5,
    label_off: float = 0.3,
    label_max_height: float = 0.10,
    min_len: int = 2,
    max_gap: int = 1,
    smooth: float = 1.0,
) -> np.ndarray:
    """Per-foot contact flags ``(T, 2)`` (left, right); see the module doc.

    ``contacts``: optional model contact labels, ``(T, 4)`` (feature dims 259-262: left ankle, left
    toe, right ankle, right toe; a foot's label is the larger of its two) or ``(T, 2)`` per foot.
    Heights are the toe joints' (10, 11) y above the floor (call :func:`ground` first); the toe
    paths are Gaussian-smoothed over ``smooth`` frames first (generated joints jitter)."""
    j, _ = _as_joints(joints)
    _check(j)
    T = j.shape[0]
    toe = j[:, [10, 11]]  # (T, 2, 3)
    if smooth > 0 and T > 1:
        from scipy.ndimage import gaussian_filter1d

        toe = gaussian_filter1d(toe, smooth, axis=0, mode="nearest")
    h = toe[..., 1]
    out = np.zeros((T, 2), bool)
    if contacts is not None:
        lab = np.asarray(contacts.detach().cpu().numpy() if hasattr(contacts, "detach") else contacts, np.float64)
        if lab.shape == (T, 4):
            lab = np.stack([lab[:, :2].max(1), lab[:, 2:].max(1)], -1)
        if lab.shape != (T, 2):
            raise ValueError(f"contacts must have shape ({T}, 4) or ({T}, 2), got {lab.shape}")
        if not np.isfinite(lab).all():
            raise ValueError("contacts contains non-finite values")
        for k in range(2):
            low = h[:, k] < label_max_height
            out[:, k] = _hysteresis((lab[:, k] > label_on) & low, (lab[:, k] > label_off) & low)
    else:
        v = _horizontal_speed(toe, fps)
        for k in range(2):
            out[:, k] = _hysteresis((h[:, k] < h_on) & (v[:, k] < v_on), (h[:, k] < h_off) & (v[:, k] < v_off))
    for k in range(2):
        out[:, k] = _tidy(out[:, k], min_len, max_gap)
    return out


# ----------------------------------------------------------------------------- IK


def _reach_fraction(hip, target, fallback, reach) -> np.ndarray:
    """Smallest s in [0, 1] with |target + s (fallback - target) - hip| <= reach (1 if none)."""
    p = target - hip
    d = fallback - target
    a = (d * d).sum(-1)
    b = 2 * (p * d).sum(-1)
    c = (p * p).sum(-1) - reach ** 2
    disc = b * b - 4 * a * c
    ok = (c > 0) & (a > 1e-12) & (disc >= 0)
    s = np.zeros(p.shape[:-1])
    root = (-b - np.sqrt(np.maximum(disc, 0.0))) / np.maximum(2 * a, 1e-12)
    s[ok] = np.where(root[ok] < 0, 1.0, np.clip(root[ok], 0.0, 1.0))
    s[(c > 0) & ~ok] = 1.0
    return s


def _forward(j: np.ndarray) -> np.ndarray:
    """(T, 3) horizontal body forward from the hips (rest pose: left hip on +x, facing +z)."""
    across = j[:, 2] - j[:, 1]  # right minus left
    f = np.cross(np.array([0.0, 1.0, 0.0]), across)
    f[:, 1] = 0.0
    return _unit(f)


def leg_bone_lengths(joints) -> np.ndarray:
    """``(T, 2, 3)`` per-frame thigh, shin and foot (ankle-toe) lengths of the left/right leg (m)."""
    j, _ = _as_joints(joints)
    _check(j)
    out = np.zeros((j.shape[0], 2, 3))
    for k, (hi, kn, an, to) in enumerate(LEGS):
        out[:, k, 0] = np.linalg.norm(j[:, kn] - j[:, hi], axis=-1)
        out[:, k, 1] = np.linalg.norm(j[:, an] - j[:, kn], axis=-1)
        out[:, k, 2] = np.linalg.norm(j[:, to] - j[:, an], axis=-1)
    return out


def _toe_above_floor(ankle, foot_dir, l3, floor, forward):
    """Foot directions ``(N, 3)`` tilted up (about the ankle, keeping their heading) wherever
    ``ankle + foot_dir * l3`` would put the toe under the floor."""
    l3 = np.broadcast_to(np.asarray(l3, np.float64), ankle.shape[:-1])
    foot_dir = foot_dir.copy()
    dy = (ankle[:, 1] + foot_dir[:, 1] * l3) < floor
    if dy.any():
        sy = np.clip((floor - ankle[dy, 1]) / np.maximum(l3[dy], 1e-9), -1.0, 1.0)
        hz = foot_dir[dy][:, [0, 2]]
        hn = np.linalg.norm(hz, axis=-1, keepdims=True)
        hz = np.where(hn > 1e-9, hz / np.maximum(hn, 1e-12), forward[dy][:, [0, 2]])
        c = np.sqrt(np.maximum(1 - sy ** 2, 0.0))[:, None]
        foot_dir[dy] = np.stack([hz[:, 0] * c[:, 0], sy, hz[:, 1] * c[:, 0]], -1)
    return foot_dir


def _smoothstep(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3 - 2 * x)


def _contact_flags(j: np.ndarray, contacts, detect_kwargs: dict) -> np.ndarray:
    """``(T, 2)`` contact flags: a bool ``(T, 2)`` array as it is, else :func:`detect_contacts`."""
    T = j.shape[0]
    if contacts is not None and np.asarray(contacts).dtype == bool:
        flags = np.asarray(contacts)
        if flags.shape != (T, 2):
            raise ValueError(f"bool contacts must have shape ({T}, 2), got {flags.shape}")
        return flags
    return detect_contacts(j, contacts, **detect_kwargs)


def _contact_pins(j, leg, runs, foot_len, anchor, blend, floor):
    """Pin weight ``w (T,)`` and pinned toe / ankle ``(T, 3)`` of one leg over its contact ``runs``.

    Each run pins the anchor frame's toe on the floor and the ankle at the anchor's toe->ankle
    direction (never below the toe) and ``foot_len``; the weight is 1 inside a run and ramps down
    by smoothstep over ``blend`` frames outside it; where ramps overlap the heavier pin wins."""
    _, _, an, to = leg
    T = j.shape[0]
    t_idx = np.arange(T)
    w = np.zeros(T)
    pin_toe = np.zeros((T, 3))
    pin_ank = np.zeros((T, 3))
    for s, e in runs:
        a = (s + e) // 2 if anchor == "middle" else s
        ptoe = j[a, to].copy()
        ptoe[1] = floor
        dvec = j[a, an] - j[a, to]
        dvec[1] = max(dvec[1], 0.0)
        pank = ptoe + _unit(dvec) * foot_len
        wi = np.ones(T)
        before = t_idx < s
        after = t_idx > e
        wi[before] = _smoothstep(1.0 - (s - t_idx[before]) / (blend + 1.0))
        wi[after] = _smoothstep(1.0 - (t_idx[after] - e) / (blend + 1.0))
        take = wi > w
        w[take] = wi[take]
        pin_toe[take] = ptoe
        pin_ank[take] = pank
    return w, pin_toe, pin_ank


@dataclass(frozen=True)
class _LockOptions:
    anchor: str
    blend: int
    floor: float
    max_extension: float
    floor_constraint: bool


def _lock_leg(j, out, k, flags, lengths, fwd, o: _LockOptions):
    """Re-solve leg ``k`` of ``out`` in the frames it is pinned (or, with the floor constraint,
    under the floor); every other frame is left as it is.  ``lengths``: the clip's ``(T, 2, 3)``
    leg bone lengths."""
    hi, kn, an, to = LEGS[k]
    floor, max_extension, floor_constraint = o.floor, o.max_extension, o.floor_constraint
    mean_len = lengths.mean(axis=0)  # (2, 3)
    w, pin_toe, pin_ank = _contact_pins(j, LEGS[k], _intervals(flags[:, k]), mean_len[k, 2], o.anchor, o.blend, floor)
    below = j[:, [an, to], 1].min(axis=1) < floor - 1e-9
    m = (w > 0) | (below & floor_constraint)
    if not m.any():
        return
    wm = w[m, None]
    # the frame's own foot, lifted above the floor if it is under it (floor constraint)
    own_ank, own_toe = j[m, an].copy(), j[m, to].copy()
    if floor_constraint:
        lift0 = np.maximum(floor - np.minimum(own_ank[:, 1], own_toe[:, 1]), 0.0)
        own_ank[:, 1] += lift0
        own_toe[:, 1] += lift0
    tgt_ank = (1 - wm) * own_ank + wm * pin_ank[m]
    tgt_toe = (1 - wm) * own_toe + wm * pin_toe[m]
    # bone lengths: the clip means in contact, blended in the ramps; a leg re-solved only to
    # lift it above the floor also takes the means (generated frames' own lengths jitter)
    wl = np.where(below[m] & (w[m] == 0), 1.0, w[m])
    l1, l2, l3 = ((1 - wl) * lengths[m, k, i] + wl * mean_len[k, i] for i in range(3))
    # unreachable pin: slide the target back toward the frame's own ankle only as far as
    # needed (the foot stays near the floor instead of being lifted along the hip line)
    shift = _reach_fraction(j[m, hi], tgt_ank, own_ank, max_extension * (l1 + l2))[:, None]
    tgt_ank = tgt_ank + shift * (own_ank - tgt_ank)
    tgt_toe = tgt_toe + shift * (own_toe - tgt_toe)
    # the ramps outside a contact never pull a foot down (a lowered swing foot would skate)
    ramp = w[m] < 1.0
    tgt_ank[ramp, 1] = np.maximum(tgt_ank[ramp, 1], own_ank[ramp, 1])
    tgt_toe[ramp, 1] = np.maximum(tgt_toe[ramp, 1], own_toe[ramp, 1])
    knee, ankle = two_bone_ik(j[m, hi], tgt_ank, j[m, kn], l1, l2, fwd[m], max_extension)
    foot_dir = _unit(tgt_toe - tgt_ank)
    out[m, kn] = knee
    out[m, an] = ankle
    if floor_constraint:  # a longer (mean) foot must not dip the toe under the floor: tilt it up
        foot_dir = _toe_above_floor(ankle, foot_dir, l3, floor, fwd[m])
    out[m, to] = ankle + foot_dir * l3[:, None]


def lock_feet(
    joints,
    contacts=None,
    anchor: str = "middle",
    blend: int = 3,
    floor: float = 0.0,
    max_extension: float = 0.9995,
    floor_constraint: bool = True,
    return_contacts: bool = False,
    **detect_kwargs,
):
    """Pin feet in contact and re-solve the legs with two-bone IK (see the module doc).

    ``joints``: ``(T, 22, 3)`` HumanML3D frame, grounded (floor at ``floor``); numpy or torch (same
    kind back).  ``contacts``: model contact labels ``(T, 4)`` / ``(T, 2)`` or ``None`` for the
    height/speed heuristic; a ``(T, 2)`` **bool** array is used as the contact flags directly.
    ``anchor``: ``"middle"`` or ``"start"`` of each contact interval.  ``blend``: ramp frames on
    each side.  ``floor_constraint``: also lift (IK with the clip's mean bone lengths) an ankle/toe
    that is below the floor in any frame.  Extra keyword arguments go to :func:`detect_contacts`.  With
    ``return_contacts=True`` returns ``(joints, flags (T, 2))``."""
    if anchor not in ("middle", "start"):
        raise ValueError(f"anchor must be 'middle' or 'start', got {anchor!r}")
    j, like = _as_joints(joints)
    _check(j)
    flags = _contact_flags(j, contacts, detect_kwargs)
    out = j.copy()
    lengths = leg_bone_lengths(j)
    fwd = _forward(j)
    opts = _LockOptions(anchor, blend, floor, max_extension, floor_constraint)
    for k in range(len(LEGS)):
        _lock_leg(j, out, k, flags, lengths, fwd, opts)
    res = _back(out, like)
    return (res, flags) if return_contacts else res


# ----------------------------------------------------------------------------- stance / swing


def _min_jerk(s: np.ndarray) -> np.ndarray:
    """Minimum-jerk ease 0 -> 1 (zero velocity and acceleration at both ends)."""
    s = np.clip(s, 0.0, 1.0)
    return s ** 3 * (10 - 15 * s + 6 * s * s)


def _rolled_ankle(hip, ptoe, pank, l3, reach, max_pitch):
    """Ankle of a foot pinned at its toe ``ptoe`` (heel-off roll): the flat-foot ankle ``pank`` if
    the hip reaches it, else the foot turned about the toe toward the hip just far enough (its pitch
    at most ``max_pitch`` radians above the floor).  Returns ``(ankle (3,), reachable)``."""
    if np.linalg.norm(hip - pank) <= reach:
        return pank, True
    flat = _unit(pank - ptoe)
    to_hip = _unit(hip - ptoe)
    best = None
    for a in np.linspace(0.0, 1.0, 21)[1:]:
        d = _unit((1 - a) * flat + a * to_hip)
        if d[1] > math.sin(max_pitch):
            break
        cand = ptoe + d * l3
        if np.linalg.norm(hip - cand) <= reach:
            best = cand
            break
    return (best, True) if best is not None else (pank, False)


def plan_stances(joints, fps: float = FPS, h_max: float = 0.12, drift: float = 0.35,
                 max_extension: float = 0.9995, min_swing: int = 6, floor: float = 0.0,
                 smooth: float = 1.0, max_pitch: float = math.radians(50.0), v_max: float = 1.5):
    """Stance intervals of each foot with one fixed toe pin each (see :func:`plant_feet`).

    Returns ``(flags (T, 2) bool, pins list of 2 lists of (start, end, toe (3,), ankles (e - s + 1, 3)))``:
    the pinned toe and, per stance frame, the ankle (flat on the pin, or rolled about the toe).
    A stance grows from the slowest free low toe frame (toe below ``h_max``) for as long as the
    toe stays low and slower than ``v_max`` (m/s, toe path smoothed over ``smooth`` frames), within
    ``drift`` metres of the pin, and the pinned ankle (rolled about the toe if need be) stays within reach of
    the hip (``max_extension`` of the clip's mean thigh + shin), and at least ``min_swing`` frames
    away from the foot's other stances.  6 frames (0.3 s at 20 fps) is about the shortest swing
    of a human step; a shorter one lets a foot that the body has left ``drift`` metres behind jump
    to its next pin in a few frames, which shakes the legs."""
    j, _ = _as_joints(joints)
    _check(j)
    T = j.shape[0]
    toe_all = j[:, [10, 11]]
    if smooth > 0 and T > 1:
        from scipy.ndimage import gaussian_filter1d

        toe_all = gaussian_filter1d(toe_all, smooth, axis=0, mode="nearest")
    speed = _horizontal_speed(toe_all, fps)  # (T, 2)
    mean_len = leg_bone_lengths(j).mean(axis=0)
    flags = np.zeros((T, 2), bool)
    pins: list = [[], []]
    for k, (hi, kn, an, to) in enumerate(LEGS):
        q = toe_all[:, k]
        reach = max_extension * (mean_len[k, 0] + mean_len[k, 1])
        blocked = np.zeros(T, bool)
        low = (q[:, 1] < floor + h_max) & (speed[:, k] < v_max)
        for t0 in np.argsort(speed[:, k], kind="stable"):
            if not low[t0] or blocked[t0]:
                continue
            ptoe = np.array([q[t0, 0], floor, q[t0, 2]])
            dvec = j[t0, an] - j[t0, to]
            dvec[1] = max(dvec[1], 0.0)
            pank = ptoe + _unit(dvec) * mean_len[k, 2]

            ankles: dict = {}

            def ok(t):
                if not (0 <= t < T and low[t] and not blocked[t]
                        and np.hypot(*(q[t, [0, 2]] - ptoe[[0, 2]])) <= drift):
                    return False
                ankles[t], reachable = _rolled_ankle(j[t, hi], ptoe, pank, mean_len[k, 2], reach, max_pitch)
                return reachable

            if not ok(t0):
                continue
            s = e = int(t0)
            while ok(s - 1):
                s -= 1
            while ok(e + 1):
                e += 1
            flags[s:e + 1, k] = True
            blocked[max(0, s - min_swing):e + min_swing + 1] = True
            pins[k].append((s, e, ptoe, np.stack([ankles[t] for t in range(s, e + 1)])))
        pins[k].sort(key=lambda p: p[0])
    return flags, pins


def plant_feet(joints, clearance: float = 0.10, edge_frames: int = 1, floor: float = 0.0,
               max_extension: float = 0.9995, max_pitch: float = math.radians(50.0),
               return_contacts: bool = False, **stance_kwargs):
    """Re-pose both legs as alternating stance and swing phases (two-bone IK from the hips).

    ``joints``: ``(T, 22, 3)`` HumanML3D frame, grounded (floor at ``floor``).  Every frame of each
    foot is either **stance**, with the toe fixed at one pin on the floor for the whole interval
    (:func:`plan_stances`; the ankle stays at the flat foot's pin too, and rolls about the toe, heel
    up, when the hip moves out of its reach), or **swing**: between two pins the toe moves from one to the next
    on a minimum-jerk ease (zero speed at lift-off and touch-down) and rises on an arc
    ``sqrt(sin(pi s)) * max(clearance, own toe height)`` (``s`` the swing's phase: the toe leaves the
    floor before it moves much, so the first and last swing frames do not slide low); before the first / after the last stance of a
    foot it follows its own path, shifted to meet the pin, and is kept at least ``clearance`` up
    (ramping down over ``edge_frames`` to the pin: that foot moves at its own, sliding speed, so
    a longer ramp leaves it low and sliding there).  A swinging ankle keeps the frame's own
    toe->ankle direction.  Both legs use the clip's mean bone lengths; the hips and the rest of the body are
    unchanged.  A foot with no reachable low frame keeps its own path.  With
    ``return_contacts=True`` returns ``(joints, stance flags (T, 2))``."""
    j, like = _as_joints(joints)
    _check(j)
    T = j.shape[0]
    flags, pins = plan_stances(j, floor=floor, max_extension=max_extension, max_pitch=max_pitch,
                               **stance_kwargs)
    out = j.copy()
    mean_len = leg_bone_lengths(j).mean(axis=0)
    fwd = _forward(j)
    t_idx = np.arange(T)
    for k, (hi, kn, an, to) in enumerate(LEGS):
        if not pins[k]:
            continue
        own_toe = j[:, to].copy()
        own_vec = _unit(j[:, an] - j[:, to])
        h_own = np.maximum(own_toe[:, 1] - floor, 0.0)
        toe = own_toe.copy()
        ank = j[:, an].copy()
        for s, e, ptoe, ankles in pins[k]:
            toe[s:e + 1] = ptoe
            ank[s:e + 1] = ankles
        # swings between consecutive stances
        for (s0, e0, p0, _), (s1, e1, p1, _) in zip(pins[k][:-1], pins[k][1:]):
            idx = t_idx[e0 + 1:s1]
            if idx.size == 0:
                continue
            u = (idx - e0) / float(s1 - e0)
            m = _min_jerk(u)[:, None]
            toe[idx] = p0 + m * (p1 - p0)
            toe[idx, 1] = floor + np.sqrt(np.sin(np.pi * u)) * np.maximum(clearance, h_own[idx])
        # before the first and after the last stance: own path, shifted onto the pin
        s_first, _, p_first, _ = pins[k][0]
        _, e_last, p_last, _ = pins[k][-1]
        for idx, p, ref, d in ((t_idx[:s_first], p_first, s_first, s_first - t_idx[:s_first]),
                               (t_idx[e_last + 1:], p_last, e_last, t_idx[e_last + 1:] - e_last)):
            if idx.size == 0:
                continue
            off = p - own_toe[ref]
            w = _min_jerk(1.0 - (d - 1) / max(idx.size, 1.0))[:, None]
            toe[idx] = own_toe[idx] + w * off
            lift = clearance * np.sin(0.5 * np.pi * np.clip(d / float(edge_frames + 1), 0.0, 1.0))
            toe[idx, 1] = floor + np.maximum(h_own[idx], lift)
        swing = ~flags[:, k]
        ank[swing] = toe[swing] + own_vec[swing] * mean_len[k, 2]
        ank[:, 1] = np.maximum(ank[:, 1], floor)
        # the knee bends toward the body's front, in the plane of the model's knee low-pass filtered
        # (a frame's own knee near the hip-ankle line would flip the plane and the knee with it),
        # mirrored to the front where the model's knee points behind the leg
        knee_ref = j[:, hi] + gaussian_filter1d(j[:, kn] - j[:, hi], KNEE_SIGMA, axis=0, mode="nearest")
        knee, ankle = two_bone_ik(j[:, hi], ank, knee_ref, mean_len[k, 0], mean_len[k, 1], fwd, max_extension,
                                  bias=KNEE_BIAS, front=True)
        foot_dir = _toe_above_floor(ankle, _unit(toe - ankle), mean_len[k, 2], floor, fwd)  # IK-clamped legs
        tip = ankle + foot_dir * mean_len[k, 2]
        out[:, kn] = knee
        out[:, an] = ankle
        out[:, to] = tip
    res = _back(out, like)
    return (res, flags) if return_contacts else res


def clean_motion(joints, contacts=None, ground_mode: str = "robust", quantile: float = 0.5,
                 method: str = "plant", **kwargs):
    """:func:`ground` then :func:`plant_feet` (``method="plant"``) or :func:`lock_feet`
    (``method="lock"``, which also takes model ``contacts``); ``(T, 22, 3)`` HumanML3D-frame joints in,
    same out.  Extra keyword arguments go to the foot method.

    ``ground_mode="robust"`` (default) puts the floor at the median of the per-frame lowest foot
    point rather than at the single lowest point: a jittery generated clip with one foot 18 cm
    under the floor would otherwise be lifted by 18 cm and float above the ground for the rest of
    the clip, which also hides its skating from the metric (feet above 5 cm never count).  Feet still under the floor are then lifted by the foot method (no toe below the
    floor after :func:`plant_feet`; no ankle/toe after :func:`lock_feet`'s floor constraint)."""
    if method not in ("plant", "lock"):
        raise ValueError(f"method must be 'plant' or 'lock', got {method!r}")
    g = ground(joints, mode=ground_mode, quantile=quantile)
    if method == "lock":
        return lock_feet(g, contacts, **kwargs)
    if contacts is not None:
        raise ValueError("contacts are used by method='lock' only (plant_feet plans its own stances)")
    return plant_feet(g, **kwargs)


def continue_tail(path, tail: int, fit: int):
    """A root path with its last ``tail`` frames replaced by the least-squares quadratic through
    the ``fit`` frames before them, continued (a curve keeps its curvature): ``path`` ``(..., T, D)``
    torch tensor (returned as is when ``T < tail + fit``).  For a path whose end is free (no goal
    there): a diffusion sample's last frames are its least reliable ones (the stage-1 sample's last
    three frames stray from the path before them several times as far as its other frames do)."""
    import torch
    T = path.shape[-2]
    if tail <= 0 or T < tail + fit:
        return path
    t = (torch.arange(fit + tail, dtype=torch.float64) - (fit - 1) / 2) / fit
    V = torch.stack([torch.ones_like(t), t, t * t], 1)                  # (fit + tail, 3)
    # (fit + tail, fit): the fitted quadratic's values at every frame from the fit frames' values
    hat = V @ torch.linalg.pinv(V[:fit])
    w = path[..., T - tail - fit:T - tail, :]
    out = path.clone()
    out[..., T - tail:, :] = hat[fit:].to(path.dtype) @ w
    return out


def smooth_path(path, sigma: float, keep=()):
    """Gaussian low-pass of a root path along time, with both end points (and ``keep``) kept exactly.

    ``path``: ``(..., T, D)`` numpy array or torch tensor (e.g. the stage-1 ground trajectory
    ``(B, T, 2)``); ``sigma`` in frames, ``<= 0`` returns the input unchanged.  A few-step sample of
    the trajectory model carries frame-to-frame jitter of a few centimetres (at 20 fps that reads as
    ~1 m/s of extra speed and moves the feet, i.e. foot skating); a pelvis path has no such content.
    The ends are padded by point reflection (``2 p_0 - p_k``), so a linear trend continues through
    them and the smoothed first and last frames equal the input's (start pose and goal stay put).
    ``keep``: further frame indices (e.g. keyframes) that must stay where they are: the smoothed
    path's offset there is removed by a piecewise-linear correction between the kept frames.
    """
    if sigma is None or sigma <= 0:
        return path
    import torch
    is_t = isinstance(path, torch.Tensor)
    p = path.detach().cpu().double().numpy() if is_t else np.asarray(path, np.float64)
    if p.ndim < 2:
        raise ValueError(f"smooth_path wants (..., T, D), got shape {p.shape}")
    T = p.shape[-2]
    if T < 3:
        return path
    from gmd_ros.motion.filters import temporal_lowpass  # the x0 head's filter, 4 sigmas wide here
    x = torch.from_numpy(np.ascontiguousarray(np.moveaxis(p, -2, -1)))  # (..., D, T)
    out = np.moveaxis(temporal_lowpass(x.reshape(-1, 1, T), sigma, truncate=4.0).reshape(x.shape).numpy(), -1, -2)
    anchors = sorted({int(k) % T for k in keep} | {0, T - 1})
    if len(anchors) > 2:
        a = np.asarray(anchors)
        resid = (p - out)[..., a, :]                                   # (..., K, D)
        w = np.interp(np.arange(T), a, np.arange(len(a)))             # fractional anchor index
        lo = np.clip(np.floor(w).astype(int), 0, len(a) - 2)
        f = (w - lo)[:, None]
        out = out + resid[..., lo, :] * (1 - f) + resid[..., lo + 1, :] * f
    if is_t:
        return torch.as_tensor(out, dtype=path.dtype, device=path.device)
    return out.astype(np.asarray(path).dtype, copy=False)


def snap_to_keyframes(path, frames, targets, sigma: float = 6.0, pin_start: bool = True):
    """Move a root path smoothly so that it passes exactly through its keyframes.

    ``path``: ``(B, T, D)`` or ``(T, D)`` (numpy or torch); ``frames``: keyframe indices ``(K,)``;
    ``targets``: ``(K, D)`` positions.  The residuals ``r_k = target_k - path[frame_k]`` are
    interpolated by Gaussian radial basis functions (``sigma`` frames): ``d(t) = sum_k w_k
    g(t - t_k)`` with ``G w = r`` (``G_jk = g(t_j - t_k)``), so ``d(t_k) = r_k`` and the correction
    fades out over a few ``sigma`` around each keyframe; with ``pin_start`` frame 0 is an extra
    anchor with ``r = 0`` (the start pose stays).  The sampled path's error at the keyframes is what
    it was before (report it); this makes a timed keyframe a hard constraint without a one-frame pop.
    """
    import torch
    is_t = isinstance(path, torch.Tensor)
    p = path.detach().cpu().double().numpy() if is_t else np.asarray(path, np.float64)
    fr = [int(f) for f in frames]
    if not fr:
        return path
    tg_all = np.asarray(targets.detach().cpu().numpy() if hasattr(targets, "detach") else targets, np.float64)
    last = {f: k for k, f in enumerate(fr)}  # a frame named twice: its last target wins
    fr = sorted(last)
    targets = tg_all.reshape(len(last) and -1, tg_all.shape[-1])[[last[f] for f in fr]]
    squeeze = p.ndim == 2
    P = p[None] if squeeze else p
    B, T, D = P.shape
    tg = targets.reshape(len(fr), D)
    if min(fr) < 0 or max(fr) >= T:
        raise ValueError(f"keyframe frames must lie in [0, {T - 1}], got {fr}")
    anchors = ([0] if pin_start and 0 not in fr else []) + fr
    resid = np.zeros((B, len(anchors), D))
    off = len(anchors) - len(fr)
    resid[:, off:] = tg[None] - P[:, fr]
    a = np.asarray(anchors, np.float64)
    G = np.exp(-0.5 * ((a[:, None] - a[None, :]) / sigma) ** 2)
    w = np.linalg.solve(G + 1e-9 * np.eye(len(a)), resid)                     # (B, K, D)
    basis = np.exp(-0.5 * ((np.arange(T)[:, None] - a[None, :]) / sigma) ** 2)  # (T, K)
    out = P + np.einsum("tk,bkd->btd", basis, w)
    out = out[0] if squeeze else out
    if is_t:
        return torch.as_tensor(out, dtype=path.dtype, device=path.device)
    return out.astype(np.asarray(path).dtype, copy=False)
