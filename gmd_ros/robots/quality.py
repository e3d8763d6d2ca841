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
                "lowest_sole_m", "relaxed_steps")


def plan_figures(traj: JointTrajectory) -> dict:
    """The figures published with each plan (:data:`PLAN_FIGURES` of :func:`evaluate`)."""
    e = evaluate(traj)
    return {k: e[k] for k in PLAN_FIGURES}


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
        "seconds": float(traj.seconds),
        "cpu_seconds": float(traj.cpu_seconds),
        "relaxed_steps": int(traj.relaxed_steps),
    }
