"""Footsteps along a planned ground path: which frames each toe stands on the floor.

The motion model with the contact condition (:mod:`gmd_ros.models.trajectory_condition`) takes
the stance frames of both toes beside the path.  Sampled from noise without them, the model picks
a gait phase at the high-noise steps and its feet glide; given them, the phase is set before the
first step.

They come from the gait law of the procedural data (:func:`gmd_ros.motion.gait.plan_steps`:
cadence and duty factor from the ground speed, alternating feet while moving, a step when idle
only where a foot is far from its spot), run on stage 1's path with a mean body (no foothold
noise).  Its walking cadence (1.19 + 0.47 v steps/s: 1.8 at 1.3 m/s) and duty factor (0.63 at
1 m/s, 0.29 at a 3.5 m/s run) lie near the figures measured on people; the procedural data were
made with it, real motion only follows it roughly.
"""
from __future__ import annotations

import numpy as np

from ..motion.body import CONTACT_HEIGHT, CONTACT_SPEED
from ..motion.gait import plan_steps
from ..motion.representation import feature_slices, heading_to_yaw
from ..types import FPS

__all__ = ["toe_stances", "leading_foot"]

# the foothold half-width of a mean body of the procedural data: the rest skeleton's half hip
# width x the mean stance width share
_HALF_WIDTH = 0.064 * 0.85


def toe_stances(xz: np.ndarray, heading: np.ndarray, seed: int = 0, lead=None) -> np.ndarray:
    """``(T, 2)`` bool, left / right toe on the floor, for a root path ``xz`` (T, 2) canonical metres
    with the model's heading ``r`` (T,) (half angle, :func:`~gmd_ros.motion.representation.heading_to_yaw`).
    ``lead`` (0 left, 1 right; :func:`leading_foot`) is the foot that steps first, else ``seed``
    picks it."""
    xz = np.asarray(xz, np.float64)
    if xz.ndim != 2 or xz.shape[1] != 2 or len(heading) != len(xz):
        raise ValueError(f"xz must be (T, 2) with a heading per frame, got {xz.shape} and {len(heading)}")
    T = len(xz)
    if T < 2:
        return np.ones((T, 2), bool)
    psi = np.unwrap(np.asarray(heading_to_yaw(np.asarray(heading, np.float64)), np.float64))
    speed = np.linalg.norm(np.gradient(xz, axis=0), axis=-1) * FPS
    yaw_rate = np.gradient(psi) * FPS
    swings, _ = plan_steps(xz, psi, speed, yaw_rate, _HALF_WIDTH, np.random.default_rng(seed), lead=lead)
    times = np.arange(T) / FPS
    stance = np.ones((T, 2), bool)
    for k in range(2):
        for lift, land, *_ in swings[k]:
            stance[(times > lift) & (times < land), k] = False
    return stance


def leading_foot(lead_in: np.ndarray) -> int:
    """The foot (0 left, 1 right) a plan that continues a motion steps with first, from the
    features of its first frame (``lead_in``, (263,), canonical: facing +z): the one off the floor
    when the other stands (its swing goes on), else the one further behind (the next to lift).
    A toe stands by :func:`gmd_ros.motion.body.planted`'s rule."""
    f = np.asarray(lead_in, np.float64)
    sl = feature_slices()
    pos = f[sl["ric"]].reshape(-1, 3)  # joints 1..21: height, and ground offsets from the root
    toes = pos[[9, 10]]  # joints 10 (left) and 11 (right)
    speed = np.linalg.norm(f[sl["vel"]].reshape(-1, 3)[[10, 11]], axis=-1) * FPS
    low = toes[:, 1] - min(pos[:, 1].min(), f[sl["root_y"]][0]) < CONTACT_HEIGHT
    on = low & (speed < CONTACT_SPEED)
    if on[0] != on[1]:
        return 1 if on[0] else 0
    return 0 if toes[0, 2] <= toes[1, 2] else 1
