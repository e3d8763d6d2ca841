"""Whether a body moves like a person: turning rate, joint speed, rigid bones, spine, body vs root.

One definition of each figure, used on plans, on the training data and on the real CMU clips alike
(``bench/body_plausibility.py`` prints them side by side; every plan's costs carry them).

Joints are ``(T, 22, 3)`` in the HumanML3D frame (metres, y up), 20 fps (:data:`gmd_ros.types.FPS`).

- body yaw: the heading of the hip line (left hip minus right hip turned 90 degrees about up),
  unwrapped, as local ROS yaw (``atan2(x, z)`` of the forward direction);
- yaw rate: its frame difference times the frame rate, averaged over 3 frames; the peak is the
  largest absolute value;
- joint speed: the largest per-frame displacement of any joint times the frame rate;
- bone-length spread: the largest standard deviation over time of a bone's length (joint to parent);
- spine bend: the angle between the pelvis -> spine1 and the spine3 -> neck directions; its
  jitter is the standard deviation of its frame-to-frame change (degrees);
- body vs root: the wrapped difference of the body yaw and a given root yaw per frame.
"""
from __future__ import annotations

import numpy as np

from ..types import FPS
from .skeleton import NUM_JOINTS, PARENTS, check_array

__all__ = ["body_yaw", "yaw_rate", "joint_speed", "bone_length_spread", "spine_bend", "spine_jitter",
           "body_root_offset", "figures", "FIGURE_NAMES"]

L_HIP, R_HIP, PELVIS, SPINE1, SPINE3, NECK = 1, 2, 0, 3, 9, 12

FIGURE_NAMES = ("peak_yaw_rate", "fastest_joint", "bone_length_std", "spine_jitter_deg")


def _joints(joints) -> np.ndarray:
    j = np.asarray(joints, dtype=np.float64)
    check_array("joints", j, (None, NUM_JOINTS, 3))
    return j


def body_yaw(joints) -> np.ndarray:
    """(T,) the hip line's heading as local yaw (radians), unwrapped over time."""
    j = _joints(joints)
    across = j[:, L_HIP] - j[:, R_HIP]
    # forward = across x up = (-across_z, 0, across_x); local yaw = atan2(x, z)
    return np.unwrap(np.arctan2(-across[:, 2], across[:, 0]))


def yaw_rate(joints, fps: float = FPS) -> np.ndarray:
    """(T-1,) the body yaw's rate (rad/s), averaged over 3 frames (``nearest`` at the ends)."""
    d = np.diff(body_yaw(joints)) * fps
    if len(d) < 3:
        return d
    pad = np.concatenate([d[:1], d, d[-1:]])
    return (pad[:-2] + pad[1:-1] + pad[2:]) / 3.0


def joint_speed(joints, fps: float = FPS) -> np.ndarray:
    """(T-1,) the fastest joint's speed (m/s) between consecutive frames."""
    j = _joints(joints)
    return np.linalg.norm(np.diff(j, axis=0), axis=-1).max(-1) * fps


def bone_length_spread(joints) -> float:
    """The largest standard deviation over time of a bone's length (metres)."""
    j = _joints(joints)
    lengths = np.linalg.norm(j[:, 1:] - j[:, PARENTS[1:]], axis=-1)
    return float(lengths.std(axis=0).max())


def spine_bend(joints) -> np.ndarray:
    """(T,) the angle (radians) between the lower (pelvis -> spine1) and upper (spine3 -> neck) spine."""
    j = _joints(joints)
    lo = j[:, SPINE1] - j[:, PELVIS]
    up = j[:, NECK] - j[:, SPINE3]
    c = (lo * up).sum(-1) / np.maximum(np.linalg.norm(lo, axis=-1) * np.linalg.norm(up, axis=-1), 1e-12)
    return np.arccos(np.clip(c, -1.0, 1.0))


def spine_jitter(joints) -> float:
    """The standard deviation (degrees) of the spine bend's frame-to-frame change."""
    b = spine_bend(joints)
    return float(np.degrees(np.diff(b)).std()) if len(b) > 2 else 0.0


def body_root_offset(joints, root_yaw) -> np.ndarray:
    """(T,) |body yaw - root yaw| (radians, wrapped to [0, pi]) for a root yaw (T,) in the same frame."""
    d = body_yaw(joints) - np.asarray(root_yaw, np.float64)
    return np.abs(np.angle(np.exp(1j * d)))


def figures(joints, fps: float = FPS) -> dict:
    """The figures of :data:`FIGURE_NAMES` for one motion (a motion of fewer than 2 frames: zeros)."""
    j = _joints(joints)
    if len(j) < 2:
        return {k: 0.0 for k in FIGURE_NAMES}
    rate = yaw_rate(j, fps)
    return {"peak_yaw_rate": float(np.abs(rate).max()), "fastest_joint": float(joint_speed(j, fps).max()),
            "bone_length_std": bone_length_spread(j), "spine_jitter_deg": spine_jitter(j)}


# ----------------------------------------------------------------------------- gait
L_KNEE, R_KNEE, L_ANKLE, R_ANKLE, L_WRIST, R_WRIST = 4, 5, 7, 8, 20, 21

GAIT_NAMES = ("speed", "cadence", "stride", "pelvis_excursion", "arm_phase_deg", "ankle_rise", "min_knee_deg")


def _forward(j: np.ndarray) -> np.ndarray:
    """(T, 2) unit ground forward (hml x, z) of the hip line."""
    yaw = body_yaw(j)
    return np.stack([np.sin(yaw), np.cos(yaw)], -1)


def _fore_aft(j: np.ndarray, a: int, b: int) -> np.ndarray:
    """(T,) joint a's lead over joint b along the body's forward direction (metres)."""
    return ((j[:, a, [0, 2]] - j[:, b, [0, 2]]) * _forward(j)).sum(-1)


def _dominant(x: np.ndarray, fps: float, lo: float = 0.4, hi: float = 4.0) -> tuple[float, complex]:
    """The main frequency (Hz, within lo..hi) of ``x`` and its Fourier coefficient there (zero-padded
    to 4096 samples for a fine frequency grid)."""
    n = max(4096, len(x))
    spec = np.fft.rfft((x - x.mean()) * np.hanning(len(x)), n)
    f = np.fft.rfftfreq(n, 1.0 / fps)
    band = np.flatnonzero((f >= lo) & (f <= hi))
    k = band[int(np.argmax(np.abs(spec[band])))]
    return float(f[k]), complex(spec[k])


def _at(x: np.ndarray, freq: float, fps: float) -> complex:
    """The Fourier coefficient of ``x`` at ``freq`` (Hz), windowed as in :func:`_dominant`."""
    t = np.arange(len(x)) / fps
    return complex(((x - x.mean()) * np.hanning(len(x)) * np.exp(-2j * np.pi * freq * t)).sum())


def knee_flexion(joints) -> np.ndarray:
    """(T, 2) knee flexion (degrees, 0 = straight) of the left and right leg."""
    j = _joints(joints)
    out = []
    for hip, knee, ankle in ((L_HIP, L_KNEE, L_ANKLE), (R_HIP, R_KNEE, R_ANKLE)):
        a, b = j[:, hip] - j[:, knee], j[:, ankle] - j[:, knee]
        c = (a * b).sum(-1) / np.maximum(np.linalg.norm(a, axis=-1) * np.linalg.norm(b, axis=-1), 1e-12)
        out.append(180.0 - np.degrees(np.arccos(np.clip(c, -1.0, 1.0))))
    return np.stack(out, -1)


def ankle_rise(joints, fps: float = FPS, swing_speed: float = 1.0) -> float:
    """Median over swings (an ankle moving faster than ``swing_speed`` m/s for 3+ frames) of the
    ankle's peak height in the swing above its lowest height in the motion (metres; nan: no swing)."""
    j = _joints(joints)
    peaks = []
    for a in (L_ANKLE, R_ANKLE):
        v = np.linalg.norm(np.diff(j[:, a, [0, 2]], axis=0), axis=-1) * fps
        fast = np.concatenate([[0], (v > swing_speed).astype(np.int8), [0]])
        edges = np.flatnonzero(np.diff(fast))
        low = j[:, a, 1].min()
        for lo, hi in zip(edges[::2], edges[1::2]):
            if hi - lo >= 3:
                peaks.append(j[lo:hi + 1, a, 1].max() - low)
    return float(np.median(peaks)) if peaks else float("nan")


def gait_figures(joints, fps: float = FPS) -> dict:
    """Walk/run figures of :data:`GAIT_NAMES`: speed (m/s, median over moving frames), cadence
    (steps/min, from the main frequency of the ankles' fore-aft offset), stride (m per gait cycle),
    pelvis vertical excursion (m, 95th - 5th percentile), the arms' phase against the legs
    (degrees, 180 = opposite), :func:`ankle_rise` and the least knee flexion (degrees)."""
    j = _joints(joints)
    v = np.linalg.norm(np.diff(j[:, 0, [0, 2]], axis=0), axis=-1) * fps
    moving = v > 0.3
    speed = float(np.median(v[moving])) if moving.any() else 0.0
    f_leg, s_leg = _dominant(_fore_aft(j, L_ANKLE, R_ANKLE), fps)
    arm = _fore_aft(j, L_WRIST, R_WRIST)
    s_arm = _at(arm, f_leg, fps)
    phase = float(np.degrees(abs(np.angle(s_arm * np.conj(s_leg)))))
    y = j[:, 0, 1]
    return {"speed": speed, "cadence": 120.0 * f_leg, "stride": speed / f_leg if f_leg > 0 else 0.0,
            "pelvis_excursion": float(np.percentile(y, 95) - np.percentile(y, 5)), "arm_phase_deg": phase,
            "ankle_rise": ankle_rise(j, fps), "min_knee_deg": float(knee_flexion(j).min())}
