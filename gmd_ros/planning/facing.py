"""Stage 2's facing: the body turned along the path the way the motion model chose to face it.

Stage 2 imputes stage 1's ground path but leaves the heading to the motion model (stage 1's own
heading channel points anywhere).  On keyframe paths
the model's own heading lags the turns: its body faced 22-33 degrees off the direction of travel on
zigzags, circles and goto walks (the data's: about 5), and its legs, stepping along the body, slid.

So once the model has picked its facing *mode* (forward, sideways or backwards: the offset of its
x0 heading from the direction of travel, a multiple of 90 degrees), stage 2 imputes a heading at
every frame: ``direction of travel + mode`` where the path moves, the model's own heading where it
is slow (a start, a stop, a turn on the spot), through the requested headings (the start, a
keyframe's or the goal's yaw), and never turning faster than :data:`MAX_TURN_RATE`
(:func:`limit_turn_rate`): a person who arrives at an angle to the goal heading turns over the
last steps instead of spinning on the last frame.  The legs and the rest of the body stay the
model's own.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Optional

import numpy as np
import torch
from scipy.ndimage import gaussian_filter1d

from ..diffusion.sampling import Imputation, X0Imputer
from ..motion.representation import heading_to_yaw, yaw_to_heading
from ..types import FPS

__all__ = ["FacingSettings", "FacingImputer", "travel_direction", "walking_frames", "facing_heading",
           "limit_turn_rate", "MAX_TURN_RATE"]

MAX_TURN_RATE = 2.5  # rad/s: the fastest imputed turn (the procedural data turns on the spot at up to 2)


@dataclass
class FacingSettings:
    """How stage 2 imputes the facing (:class:`FacingImputer`): ``decide_t``: the model's facing
    mode is read off its x0 at the first step with original t at or below it (at t = 999 a sidestep
    has not turned sideways yet); ``min_speed``: m/s of the path above which it walks, for at least
    ``min_seconds`` on end (a standing body's drift is no walk); ``min_agreement``: the facing is
    imputed only where the model's own facing keeps one mode, the mean resultant length of its
    offsets from the direction of travel at least this (a body that walks half forwards, half
    backwards stays the model's)."""

    decide_t: int = 700
    min_speed: float = 0.5
    min_seconds: float = 1.0
    min_agreement: float = 0.5

    def __post_init__(self):
        if not isinstance(self.decide_t, int) or isinstance(self.decide_t, bool) or self.decide_t < 0:
            raise ValueError(f"facing.decide_t must be an integer >= 0, got {self.decide_t!r}")
        for key in ("min_speed", "min_seconds"):
            v = getattr(self, key)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"facing.{key} must be finite and >= 0, got {v!r}")
        if not (isinstance(self.min_agreement, (int, float)) and 0 <= self.min_agreement <= 1):
            raise ValueError(f"facing.min_agreement must be within 0..1, got {self.min_agreement!r}")


def travel_direction(xz: np.ndarray, sigma: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """The direction of travel of ground paths ``xz`` (B, T, 2) canonical metres: its local yaw
    (B, T), unwrapped along time, and the speed (B, T) m/s, both of the path smoothed by ``sigma``
    frames."""
    v = np.gradient(gaussian_filter1d(np.asarray(xz, np.float64), sigma, axis=1, mode="nearest"), axis=1) * FPS
    yaw = np.unwrap(np.arctan2(v[..., 0], v[..., 1]), axis=1)  # canonical (x, z) -> local yaw: x_ros = z, y_ros = x
    return yaw, np.linalg.norm(v, axis=-1)


def walking_frames(speed: np.ndarray, min_speed: float, min_frames: int) -> np.ndarray:
    """(B, T) bool: the frames of runs of at least ``min_frames`` frames on end faster than ``min_speed``."""
    fast = np.asarray(speed) > min_speed
    out = np.zeros_like(fast)
    for b in range(fast.shape[0]):
        edges = np.flatnonzero(np.diff(np.concatenate([[0], fast[b].astype(np.int8), [0]])))
        for lo, hi in zip(edges[::2], edges[1::2]):
            if hi - lo >= min_frames:
                out[b, lo:hi] = True
    return out


def limit_turn_rate(yaw: np.ndarray, pins: dict, max_step: float, passes: int = 3) -> np.ndarray:
    """(B, T) the yaw profile closest to ``yaw`` (B, T) (unwrapped, radians) that changes by at most
    ``max_step`` per frame and takes the value of ``pins`` {frame: (B,) yaw} at those frames (each on
    the branch modulo 2 pi nearest the profile there).  Where pins are farther apart than the limit
    allows, the earlier pin wins (a later one is missed, and the miss is the plan's heading error)."""
    y = np.array(yaw, dtype=np.float64)
    T = y.shape[1]
    frames_ = sorted(int(f) for f in pins)
    want = {f: np.asarray(pins[f], np.float64) for f in frames_}
    for f in frames_:  # the branch of each pin nearest the unconstrained profile
        want[f] = want[f] + 2 * math.pi * np.round((y[:, f] - want[f]) / (2 * math.pi))

    def pin():
        for f in frames_:
            y[:, f] = want[f]

    for _ in range(passes):
        pin()
        for t in range(T - 2, -1, -1):  # backward: every pin reached in time from before it
            y[:, t] = np.clip(y[:, t], y[:, t + 1] - max_step, y[:, t + 1] + max_step)
        pin()
        for t in range(1, T):  # forward: the rate limit from the first pin on
            y[:, t] = np.clip(y[:, t], y[:, t - 1] - max_step, y[:, t - 1] + max_step)
    return y


def facing_heading(model_r: np.ndarray, xz: np.ndarray, settings: FacingSettings, pins: Optional[dict] = None):
    """The heading r (B, T) to impute at every frame, the frames where it follows the path (B, T)
    and the modes (B,) in degrees (nan: none).

    Where the path ``xz`` walks (:func:`walking_frames`), its direction of travel turned by the facing
    mode of the model's heading ``model_r`` (B, T) there (the circular mean offset, rounded to a
    multiple of 90 degrees); elsewhere, and in a row whose offsets agree less than
    ``settings.min_agreement``, the model's own heading; through ``pins`` {frame: (B,) local yaw}
    and at most :data:`MAX_TURN_RATE` (:func:`limit_turn_rate`); on the branch of r (modulo pi)
    nearest the model's."""
    yaw, speed = travel_direction(xz)
    walking = walking_frames(speed, settings.min_speed, int(round(settings.min_seconds * FPS)))
    model_r = np.asarray(model_r, np.float64)
    model_yaw = np.unwrap(np.asarray(heading_to_yaw(model_r)), axis=1)
    want = model_yaw.copy()
    modes = np.full(len(yaw), np.nan)
    for b in np.flatnonzero(walking.any(axis=1)):
        m = walking[b]
        mean = np.exp(1j * (model_yaw[b, m] - yaw[b, m])).mean()
        if abs(mean) < settings.min_agreement:
            walking[b] = False
            continue
        mode = (math.pi / 2) * round(np.angle(mean) / (math.pi / 2))
        facing = yaw[b] + mode
        facing = facing + 2 * math.pi * np.round(np.median(model_yaw[b, m] - facing[m]) / (2 * math.pi))
        want[b, m] = facing[m]
        modes[b] = math.degrees(mode)
    limited = limit_turn_rate(want, pins or {}, MAX_TURN_RATE / FPS)
    r = yaw_to_heading(limited)
    r = r + math.pi * np.round(np.median(model_r - r, axis=1, keepdims=True) / math.pi)
    return r, walking, modes


class FacingImputer(X0Imputer):
    """:class:`~gmd_ros.diffusion.sampling.X0Imputer` of stage 1's path whose target gains the
    heading of :func:`facing_heading` at every frame at the first step with t <= ``settings.decide_t``,
    read off that step's x0 and imputed from that step on, through ``pins`` {frame: local yaw}
    (the start, the requested headings)."""

    def __init__(self, space, target: Imputation, settings: FacingSettings, min_t: int = 0,
                 pins: Optional[dict] = None):
        super().__init__(space, target, min_t=min_t)
        self.settings = settings
        self.pins = pins or {}
        self.facing: Optional[Imputation] = None
        self.modes: Optional[np.ndarray] = None
        self.walking: Optional[np.ndarray] = None  # (B, T) the frames whose heading follows the path
        self._t: Optional[int] = None

    def targets(self, t: int, like: torch.Tensor):
        self._t = t
        if self.facing is not None and t >= self.min_t:
            return self._model_values("facing", self.facing, like)
        return super().targets(t, like)

    def impute_x0(self, x0, targets):
        if self.facing is None and self._t is not None and self._t <= self.settings.decide_t:
            _, model_r = self.space.root(x0)
            B = model_r.shape[0]
            pins = {f: np.broadcast_to(np.asarray(v, np.float64), (B,)) for f, v in self.pins.items()}
            r, self.walking, self.modes = facing_heading(model_r.detach().cpu().double().numpy(),
                                              self.target.xz.detach().cpu().double().numpy(), self.settings, pins)
            tgt = self.target
            self.facing = replace(tgt, heading=torch.as_tensor(r, dtype=torch.float32),
                                  heading_mask=torch.ones_like(tgt.mask, dtype=torch.bool))
            targets = self._model_values("facing", self.facing, x0)
        return super().impute_x0(x0, targets)
