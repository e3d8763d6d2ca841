"""Checks of a retargeted motion: limits, keypoint tracking, stance-foot slip, floor penetration."""
from __future__ import annotations

import numpy as np

from gmd_ros.robots.retarget import JointTrajectory

LIMIT_TOL = 1e-6  # rad: numerical tolerance of the limit checks


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, stop) of the runs of True in a 1-D bool array."""
    d = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))


def stance_slip(traj: JointTrajectory) -> float:
    """Largest horizontal drift (m) of a robot toe sole point from where its stance began, over
    every stance (a run of frames in which the plan's toe stands still on the floor)."""
    worst = 0.0
    for k in range(2):
        toe = traj.soles[:, k, 0, :2]
        for a, b in _runs(traj.stance[:, k]):
            worst = max(worst, float(np.linalg.norm(toe[a:b] - toe[a], axis=-1).max()))
    return worst


def limit_figures(q, v, lower, upper, velocity_limit) -> dict:
    """Samples of ``q (T, n)`` outside ``[lower, upper]`` and of ``v`` above ``velocity_limit``."""
    below = q < lower - LIMIT_TOL
    above = q > upper + LIMIT_TOL
    fast = np.abs(v) > velocity_limit + LIMIT_TOL
    return {"limit_violations": int(below.sum() + above.sum()), "velocity_violations": int(fast.sum()),
            "max_velocity_share": float((np.abs(v) / velocity_limit).max())}


PLAN_FIGURES = ("limit_violations", "velocity_violations", "keypoint_err_median_mm", "stance_slip_m",
                "lowest_foot_geometry_m", "knee_hyperextension_share", "heel_up_share", "start_crossing_m", "relaxed_steps",
                "input_jumps", "pelvis_tilt_max_deg")


def plan_figures(traj: JointTrajectory) -> dict:
    """The figures published with each plan (:data:`PLAN_FIGURES` of :func:`evaluate`)."""
    e = evaluate(traj)
    return {k: e[k] for k in PLAN_FIGURES}


KNEE_HYPEREXTENSION = -0.05  # rad: a knee angle below this bends the knee backwards
HEEL_UP = 0.05  # m: a heel this high above the floor ...
TOE_DOWN = 0.02  # m: ... while the toe is this low ...
STILL_SPEED = 0.1  # m/s: ... and moves slower than this stands on its toe


def knee_hyperextension_share(traj: JointTrajectory) -> float:
    """Share of the knee joints' samples below :data:`KNEE_HYPEREXTENSION` (joints named ``*knee*``)."""
    cols = [i for i, n in enumerate(traj.joint_names) if "knee" in n]
    return float((traj.positions[:, cols] < KNEE_HYPEREXTENSION).mean()) if cols else 0.0


def heel_up_share(traj: JointTrajectory) -> float:
    """Share of the still-foot frames (toe sole point below :data:`TOE_DOWN`, moving slower than
    :data:`STILL_SPEED`) in which the heel sole point is higher than :data:`HEEL_UP`."""
    toe, heel = traj.soles[:, :, 0], traj.soles[:, :, 1]
    speed = np.linalg.norm(np.gradient(toe[..., :2], axis=0), axis=-1) * traj.fps if len(toe) > 1 else np.zeros(toe.shape[:2])
    still = (toe[..., 2] < TOE_DOWN) & (speed < STILL_SPEED)
    return float((still & (heel[..., 2] > HEEL_UP)).sum() / max(1, still.sum()))


def start_crossing(traj: JointTrajectory, frames: int = 20) -> float:
    """How far (m) the feet cross over in the first ``frames`` frames: the largest amount by which
    the left foot's toe lies right of the right foot's toe, measured along the pelvis's left axis."""
    q = traj.base_orientation[:frames]
    w, x, y, z = q.T
    left = np.stack([2 * (x * y - w * z), 1 - 2 * (x * x + z * z)], -1)  # pelvis y axis, ground plane
    sep = ((traj.soles[:frames, 0, 0, :2] - traj.soles[:frames, 1, 0, :2]) * left).sum(-1)
    return float(max(0.0, -sep.min()))


def pelvis_tilt_max_deg(traj: JointTrajectory) -> float:
    """The base link's largest tilt from the vertical (degrees: the angle of its z axis)."""
    w, x, y, z = np.asarray(traj.base_orientation, float).T
    zz = 1 - 2 * (x * x + y * y)  # R[2, 2] of a unit quaternion
    return float(np.degrees(np.arccos(np.clip(zz, -1.0, 1.0))).max())


def evaluate(traj: JointTrajectory) -> dict:
    """The figures of the done-criteria for one trajectory (lengths in m, errors in mm)."""
    q, v = traj.positions, traj.velocities
    err = np.linalg.norm(traj.keypoint_positions - traj.keypoint_targets, axis=-1) * 1000.0
    return {
        "frames": int(q.shape[0]),
        **limit_figures(q, v, traj.lower, traj.upper, traj.velocity_limit),
        "keypoint_err_median_mm": float(np.median(err)),
        "keypoint_err_p90_mm": float(np.percentile(err, 90)),
        "stance_slip_m": stance_slip(traj),
        "stance_share": float(traj.stance.mean()),
        "lowest_sole_m": float(traj.soles[..., 2].min()),
        "lowest_foot_geometry_m": float(traj.foot_lowest.min()),
        "knee_hyperextension_share": knee_hyperextension_share(traj),
        "heel_up_share": heel_up_share(traj),
        "start_crossing_m": start_crossing(traj),
        "seconds": float(traj.seconds),
        "cpu_seconds": float(traj.cpu_seconds),
        "relaxed_steps": int(traj.relaxed_steps),
        "input_jumps": int(traj.input_jumps),
        "pelvis_tilt_max_deg": pelvis_tilt_max_deg(traj),
    }
