"""The gait law: when and where the feet step along a root path (HumanML3D frame, y up, facing
+z at yaw 0, metres, 20 fps; no ROS import).

Cadence (steps/s) and duty factor (stance time / stride time) follow the ground speed; the feet
alternate while the root moves (or turns), and when it stands a foot steps only where it is far
from its spot.  The procedural data (:mod:`gmd_ros.data.synth`) are made with this law, and the
planner (:mod:`gmd_ros.planning.footsteps`) runs it on stage 1's path.
"""
from __future__ import annotations

import math

import numpy as np

from ..types import FPS

__all__ = ["cadence", "duty", "plan_steps", "yaw_dirs"]

DT = 1.0 / FPS


def yaw_dirs(psi):
    """Forward and left ground directions (x, z) for yaw psi (facing (sin psi, cos psi))."""
    f = np.stack([np.sin(psi), np.cos(psi)], -1)
    l = np.stack([np.cos(psi), -np.sin(psi)], -1)
    return f, l


def cadence(speed):
    """Steps per second as a function of ground speed (walk / run branches, blended)."""
    s = np.asarray(speed, dtype=np.float64)
    walk = 1.19 + 0.467 * s
    run = 2.05 + 0.2 * s
    g = np.clip((s - 1.9) / 0.4, 0.0, 1.0)
    return (1 - g) * walk + g * run


def duty(speed):
    """Stance time / stride time."""
    return np.interp(speed, [0.0, 1.0, 1.8, 2.2, 3.5], [0.66, 0.63, 0.59, 0.40, 0.29])


def plan_steps(xz, psi, speed, yr, half_width: float, rng, toe_fwd: float = 0.07, step_jitter: float = 0.0,
               jump=None, lead=None):
    """Alternating footsteps on the root path ``xz`` (T, 2) with yaw ``psi``, ground ``speed`` and
    yaw rate ``yr`` per frame: footholds ``half_width`` to the side of the root and ``toe_fwd``
    ahead of it, with Gaussian noise of ``step_jitter`` metres while moving (drawn from ``rng``,
    which also picks the leading foot unless ``lead`` (0 left, 1 right) does); ``jump``:
    ``{takeoff, land}`` seconds (both feet together).
    Returns per-foot lists of swings (lift_time, land_time, from_xz, to_xz, from_yaw, to_yaw) in
    seconds, and the initial footholds."""
    T = len(xz)
    t_end = (T - 1) * DT
    times = np.arange(T) * DT

    def at(arr, t):
        t = min(max(t, 0.0), t_end)
        i = t * FPS
        i0 = int(math.floor(i))
        i1 = min(i0 + 1, T - 1)
        w = i - i0
        return arr[i0] * (1 - w) + arr[i1] * w

    fo = toe_fwd

    def foothold(side, t):
        p = at(xz, t)
        a = at(psi, t)
        f, l = yaw_dirs(np.array(a))
        return p + side * half_width * l + fo * f, float(a)

    sides = (1.0, -1.0)  # left, right
    feet = [list(foothold(s, 0.0)) for s in sides]
    init = [(f[0].copy(), f[1]) for f in feet]
    swings = [[], []]
    if jump is not None:
        t0, t1 = jump["takeoff"], jump["land"]
        for k, s in enumerate(sides):
            to, ya = foothold(s, t1 + 0.2)
            swings[k].append((t0, t1, feet[k][0].copy(), to, feet[k][1], ya))
        return swings, init

    eff = np.maximum(speed, np.abs(yr) * 0.45)  # turning in place also needs steps
    # first foot: lead with the foot on the side of lateral motion / turn, else random
    nxt = int(rng.integers(2))
    if lead is not None:
        nxt = int(lead)
    t = 0.0
    jitter = step_jitter
    while t < t_end:
        s_now = float(at(eff, t))
        c = float(cadence(s_now))
        Tp = 1.0 / c
        d = float(duty(s_now))
        Ts = (1.0 - d) * 2.0 * Tp
        stance = 2.0 * Tp - Ts
        alpha = 0.5
        t_land = t + Ts
        moving = float(np.max(eff[int(t * FPS): min(T, int((t_land + stance) * FPS) + 2)])) > 0.05
        # choose the foot: alternate while moving; when idle, the foot farthest from its spot
        errs = []
        for k in range(2):
            tgt, ya = foothold(sides[k], t_land + alpha * stance)
            e = np.linalg.norm(tgt - feet[k][0]) + 0.1 * abs((ya - feet[k][1] + np.pi) % (2 * np.pi) - np.pi)
            errs.append((e, tgt, ya))
        if not moving:
            k = int(np.argmax([e[0] for e in errs]))
            if errs[k][0] < 0.04:
                t += DT
                continue
            nxt = k
        k = nxt
        _, tgt, ya = errs[k]
        if moving and jitter > 0:
            tgt = tgt + rng.normal(0.0, jitter, 2)
        if t_land > t_end + 0.5:
            break
        swings[k].append((t, t_land, feet[k][0].copy(), tgt, feet[k][1], ya))
        feet[k] = [tgt, ya]
        nxt = 1 - k
        t += Tp
    return swings, init
