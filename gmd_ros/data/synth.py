"""Procedural full-body locomotion in the HumanML3D frame (y up, start facing +z, metres, 20 fps).

A motion is made in three layers:

1. a *program* (list of segments: duration, forward / lateral speed in the body frame, yaw rate,
   upper-body style) that is smoothed and integrated into a root path ``(x, z, yaw)`` per frame;
2. a *footstep plan*: discrete alternating steps whose footholds are read off the future root path
   (mid-stance), with cadence and duty factor from the speed; a planted toe is exactly still;
3. the *body*: legs by analytic two-bone IK onto the feet (pelvis lowered where a leg cannot reach),
   pelvis bob / sway / twist from the gait phase, torso lean with speed and into turns, arms swinging
   against the legs (or a style: waving, arms raised, hands on hips, arms out), a steady head.

Every joint is its parent plus a rotated bone of constant length, so bone lengths are exact.
Left is +x when facing +z (``frames.py``); a positive yaw rate turns the person to their left.

CLI: ``python -m gmd_ros.data.synth --out data/synth --num 20000 --seed 0``.
"""
from __future__ import annotations

import argparse
import csv
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

FPS = 20
DT = 1.0 / FPS
PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19])

# Fallback rest offsets (child minus parent, metres, y up, facing +z, +x = left) in case
# gmd_ros.motion.skeleton is not importable; close to an average adult (about 1.7 m).
_FALLBACK_OFFSETS = np.array([
    [0.0, 0.0, 0.0],
    [0.065, -0.090, -0.010], [-0.065, -0.090, -0.010], [0.0, 0.115, -0.025],
    [0.0, -0.380, 0.0], [0.0, -0.380, 0.0], [0.0, 0.135, 0.020],
    [0.0, -0.410, -0.030], [0.0, -0.410, -0.030], [0.0, 0.055, 0.005],
    [0.0, -0.055, 0.125], [0.0, -0.055, 0.125], [0.0, 0.215, -0.030],
    [0.075, 0.115, -0.020], [-0.075, 0.115, -0.020], [0.0, 0.090, 0.050],
    [0.120, 0.045, -0.015], [-0.120, 0.045, -0.015], [0.260, 0.0, 0.0],
    [-0.260, 0.0, 0.0], [0.265, 0.0, 0.0], [-0.265, 0.0, 0.0],
])

TOE_H = 0.02  # height of a planted toe ("foot" joint 10/11) above the floor


def rest_offsets() -> np.ndarray:
    """Generator rest offsets: bone lengths of the project skeleton (``motion.skeleton``) along the
    directions of the table above (a natural pose: foot pointing down-forward, hips below the
    pelvis).  Only the lengths matter for the features; the directions shape the synthetic body."""
    lengths = np.linalg.norm(_FALLBACK_OFFSETS, axis=-1)
    try:
        from gmd_ros.motion import skeleton  # noqa: WPS433
        off = np.asarray(skeleton.rest_offsets(), dtype=np.float64)
        if off.shape == (22, 3) and np.all(np.isfinite(off)):
            lengths = np.linalg.norm(off, axis=-1)
    except Exception:  # pragma: no cover - depends on the other module being present
        pass
    d = _FALLBACK_OFFSETS / np.maximum(np.linalg.norm(_FALLBACK_OFFSETS, axis=-1, keepdims=True), 1e-12)
    return d * lengths[:, None]


def bone_lengths(joints: np.ndarray) -> np.ndarray:
    """(T, 22, 3) -> (T, 21) lengths of the bones (child j=1..21 to its parent)."""
    j = np.asarray(joints)
    return np.linalg.norm(j[:, 1:] - j[:, PARENTS[1:]], axis=-1)


# --------------------------------------------------------------------------------------- helpers
def _smooth(x: np.ndarray, sigma: float) -> np.ndarray:
    if sigma <= 0:
        return x
    from scipy.ndimage import gaussian_filter1d
    return gaussian_filter1d(x, sigma, axis=0, mode="nearest")


def _norm(v):
    return v / np.maximum(np.linalg.norm(v, axis=-1, keepdims=True), 1e-9)


def _frames_from(fwd: np.ndarray, up: np.ndarray):
    """Orthonormal body axes (left, up, fwd) from an approximate forward and up, (T,3) each."""
    up = _norm(up)
    left = _norm(np.cross(up, fwd))
    fwd = np.cross(left, up)
    return np.stack([left, up, fwd], axis=-1)  # (T,3,3): columns = left, up, fwd


def _apply(R: np.ndarray, v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    if v.ndim == 1:
        return np.einsum("tij,j->ti", R, v)
    return np.einsum("tij,tj->ti", R, v)


def _yaw_dirs(psi):
    """Forward and left ground directions (x, z) for yaw psi (facing (sin psi, cos psi))."""
    f = np.stack([np.sin(psi), np.cos(psi)], -1)
    l = np.stack([np.cos(psi), -np.sin(psi)], -1)
    return f, l


def _rot_about(v: np.ndarray, axis: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of (T,3) vectors about unit (T,3) axes by (T,) angles."""
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    return v * c + np.cross(axis, v) * s + axis * np.sum(axis * v, -1, keepdims=True) * (1 - c)


def _two_bone(root, target, a, b, pole):
    """Analytic two-bone IK: mid joint with |mid-root|=a, end = mid + b*dir (exact lengths)."""
    d_vec = target - root
    d = np.linalg.norm(d_vec, axis=-1, keepdims=True)
    d_c = np.clip(d, abs(a - b) + 1e-4, a + b - 1e-6)
    u = d_vec / np.maximum(d, 1e-9)
    p = pole - np.sum(pole * u, -1, keepdims=True) * u
    p = _norm(p)
    x = (a * a - b * b + d_c * d_c) / (2 * d_c)
    r = np.sqrt(np.maximum(a * a - x * x, 0.0))
    mid = root + x * u + r * p
    end = mid + b * _norm(target - mid)
    return mid, end


# ----------------------------------------------------------------------------------- gait model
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


@dataclass
class Segment:
    dur: float  # seconds
    fwd: float = 0.0  # m/s, body frame (+ forward)
    lat: float = 0.0  # m/s, body frame (+ left)
    yaw_rate: float = 0.0  # rad/s (+ turns left)
    style: str = "none"  # upper body: none, wave_r, wave_l, arms_up, hands_hips, arms_out


@dataclass
class Program:
    action: str
    segments: list
    desc: list = field(default_factory=list)  # caption descriptors (see captions.py)
    style: str = "none"
    jump: dict | None = None
    stand_sway: float = 0.0  # weight-shift amplitude (m) while standing
    params: dict = field(default_factory=dict)  # body-style randomisation


def _controls(prog: Program, rng) -> tuple:
    n = [max(1, int(round(s.dur * FPS))) for s in prog.segments]
    fwd = np.concatenate([np.full(k, s.fwd) for k, s in zip(n, prog.segments)])
    lat = np.concatenate([np.full(k, s.lat) for k, s in zip(n, prog.segments)])
    yr = np.concatenate([np.full(k, s.yaw_rate) for k, s in zip(n, prog.segments)])
    sig = prog.params.get("smooth", 5.0)
    return _smooth(fwd, sig), _smooth(lat, sig), _smooth(yr, sig * 0.8)


def _integrate(fwd, lat, yr):
    psi = np.concatenate([[0.0], np.cumsum(yr[:-1] * DT)])
    f, l = _yaw_dirs(psi)
    vel = f * fwd[:, None] + l * lat[:, None]
    xz = np.concatenate([[[0.0, 0.0]], np.cumsum(vel[:-1] * DT, axis=0)])
    return xz, psi, vel


def plan_steps(xz, psi, speed, yr, half_width, rng, params, jump=None):
    """Alternating footsteps on the root path.  Returns per-foot lists of swings
    (lift_time, land_time, from_xz, to_xz, from_yaw, to_yaw) in seconds, and initial footholds."""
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

    fo = params.get("toe_fwd", 0.07)

    def foothold(side, t):
        p = at(xz, t)
        a = at(psi, t)
        f, l = _yaw_dirs(np.array(a))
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
    t = 0.0
    jitter = params.get("step_jitter", 0.01)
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


def _foot_tracks(T, swings, init, params, speed):
    """Per-frame toe position (T,3), foot yaw (T,), foot pitch (T,), swing progress (T,) (-1 in stance)."""
    times = np.arange(T) * DT
    out = []
    for k in range(2):
        toe = np.zeros((T, 3))
        toe[:, 0], toe[:, 2] = init[k][0][0], init[k][0][1]
        toe[:, 1] = TOE_H
        yaw = np.full(T, init[k][1])
        pitch = np.zeros(T)
        prog = np.full(T, -1.0)
        for (t0, t1, p0, p1, y0, y1) in swings[k]:
            i0 = int(math.ceil(t0 * FPS - 1e-9))
            toe[i0:, 0], toe[i0:, 2] = p1[0], p1[1]
            yaw[i0:] = y1
            pitch[i0:] = 0.0
            m = (times > t0) & (times < t1)
            if not np.any(m):
                continue
            u = (times[m] - t0) / (t1 - t0)
            # lift first, travel, then set down: horizontal progress delayed at both ends
            a = 0.12
            w = np.clip((u - a) / (1 - 2 * a), 0, 1)
            sh = w * w * w * (w * (w * 6 - 15) + 10)
            dist = float(np.linalg.norm(p1 - p0))
            v = float(speed[min(T - 1, int(t0 * FPS))])
            clear = max(0.065, params["clear"] * (0.35 + 0.65 * min(1.0, dist / 0.6)) + 0.03 * min(v, 3.5)
                        + 0.06 * min(max(v - 1.9, 0.0), 1.5))
            hb = np.sin(np.pi * u) ** 0.6
            toe[m, 0] = p0[0] + (p1[0] - p0[0]) * sh
            toe[m, 2] = p0[1] + (p1[1] - p0[1]) * sh
            toe[m, 1] = TOE_H + clear * hb
            dy = (y1 - y0 + np.pi) % (2 * np.pi) - np.pi
            yaw[m] = y0 + dy * sh
            # toe-off pitch (heel up) decaying, a little toe-up before landing
            p_off = params["pitch_off"] * min(1.0, dist / 0.5)
            pitch[m] = p_off * np.clip(1 - u / 0.55, 0, 1) ** 2 - 0.25 * p_off * np.sin(np.pi * np.clip((u - 0.45) / 0.55, 0, 1))
            prog[m] = u
        # heel rise (rolling over the planted toe) during the last part of each stance
        prev_land = None
        for (t0, t1, p0, p1, y0, y1) in swings[k]:
            dist = float(np.linalg.norm(p1 - p0))
            p_off = params["pitch_off"] * min(1.0, dist / 0.5)
            st = (t0 - prev_land) if prev_land is not None else 0.35
            rise = max(0.1, params.get("heel_rise", 0.45) * st)
            m = (times > t0 - rise) & (times <= t0)
            if np.any(m) and p_off > 0:
                r = 1 - (t0 - times[m]) / rise
                pitch[m] = np.maximum(pitch[m], p_off * r ** 1.5)
            prev_land = t1
        out.append((toe, yaw, pitch, prog))
    return out


# -------------------------------------------------------------------------------- body assembly
def synthesize(prog: Program, rng, offsets: np.ndarray | None = None, preroll: float = 1.5):
    """Build joints (T,22,3) for a program.  Returns (joints, info dict)."""
    off = rest_offsets() if offsets is None else np.asarray(offsets, np.float64)
    P = prog.params
    L1 = 0.5 * (np.linalg.norm(off[4]) + np.linalg.norm(off[5]))
    L2 = 0.5 * (np.linalg.norm(off[7]) + np.linalg.norm(off[8]))
    La = 0.5 * (np.linalg.norm(off[18]) + np.linalg.norm(off[19]))
    Lb = 0.5 * (np.linalg.norm(off[20]) + np.linalg.norm(off[21]))
    foot_v = [np.array([0.0, off[10][1], math.hypot(off[10][0], off[10][2])]),
              np.array([0.0, off[11][1], math.hypot(off[11][0], off[11][2])])]
    hip_w = 0.5 * (abs(off[1][0]) + abs(off[2][0]))

    # ---- root path (with a pre-roll so motions can start mid-gait)
    fwd, lat, yr = _controls(prog, rng)
    moving0 = abs(fwd[0]) + abs(lat[0]) + abs(yr[0]) > 1e-3
    n_pre = int(round(preroll * FPS)) if (moving0 and prog.jump is None) else 0
    if n_pre:
        fwd = np.concatenate([np.full(n_pre, fwd[0]), fwd])
        lat = np.concatenate([np.full(n_pre, lat[0]), lat])
        yr = np.concatenate([np.full(n_pre, yr[0]), yr])
    xz, psi, vel = _integrate(fwd, lat, yr)
    T = len(xz)
    speed = np.linalg.norm(vel, axis=-1)
    times = np.arange(T) * DT

    jump = None
    if prog.jump is not None:
        jump = dict(prog.jump)
    swings, init = plan_steps(xz, psi, speed, yr, hip_w * P["stance_w"], rng, P, jump)
    tracks = _foot_tracks(T, swings, init, P, speed)

    # ---- gait phase from the lift events (left lifts at 0 mod 2pi, right at pi)
    ev_t, ev_p = [], []
    for k in range(2):
        for i, sw in enumerate(swings[k]):
            ev_t.append(sw[0])
            ev_p.append(k)
    order = np.argsort(ev_t)
    ev_t = np.array(ev_t)[order] if len(ev_t) else np.zeros(0)
    ev_k = np.array(ev_p)[order] if len(ev_p) else np.zeros(0, int)
    if len(ev_t) >= 1:
        ph = [0.0 if ev_k[0] == 0 else np.pi]
        for i in range(1, len(ev_t)):
            ph.append(ph[-1] + np.pi if ev_k[i] != ev_k[i - 1] else ph[-1] + 2 * np.pi)
        theta = np.interp(times, ev_t, ph, left=ph[0], right=ph[-1])
        # extrapolate beyond the ends at the local cadence
        c = cadence(np.maximum(speed, np.abs(yr) * 0.45))
        pre = times < ev_t[0]
        theta[pre] = ph[0] - np.pi * c[pre] * (ev_t[0] - times[pre])
        post = times > ev_t[-1]
        theta[post] = ph[-1] + np.pi * c[post] * (times[post] - ev_t[-1])
    else:
        theta = np.zeros(T)
    # activity envelope: 1 while stepping, fading out when standing
    act = np.zeros(T)
    for k in range(2):
        for sw in swings[k]:
            act[(times >= sw[0] - 0.25) & (times <= sw[1] + 0.25)] = 1.0
    act = _smooth(act, 3.0)
    s_eff = _smooth(speed, 2.0)
    d_now = duty(s_eff)
    Tp_now = 1.0 / cadence(np.maximum(s_eff, 0.3))
    th_swing_mid = np.pi * (1.0 - d_now) * 2.0 / 2.0  # mid-swing of the left foot in phase units
    run_g = np.clip((s_eff - 1.9) / 0.4, 0.0, 1.0)

    f2, l2 = _yaw_dirs(psi)
    f3 = np.stack([f2[:, 0], np.zeros(T), f2[:, 1]], -1)
    l3 = np.stack([l2[:, 0], np.zeros(T), l2[:, 1]], -1)
    up = np.tile([0.0, 1.0, 0.0], (T, 1))

    # ---- pelvis
    bob_amp = act * (P["bob"] * np.clip((s_eff / 1.2) ** 2, 0.15, 2.0) * (1 - run_g) + run_g * P["bob_run"])
    bob = bob_amp * (1 - 2 * run_g) * np.cos(2 * (theta - th_swing_mid))
    sway = act * P["sway"] * np.clip(1.3 - 0.5 * s_eff, 0.2, 1.0) * np.cos(theta - th_swing_mid - np.pi)
    if prog.stand_sway > 0:
        per = P.get("shift_period", 3.0)
        sway = sway + (1 - act) * prog.stand_sway * np.sin(2 * np.pi * times / per + P.get("shift_phase", 0.0))
    hip_h = L1 + L2 + (TOE_H - foot_v[0][1])  # straight-leg hip height above floor
    base_y = hip_h * P["knee_soft"] - off[1][1] - P["crouch_run"] * run_g - 0.02 * np.clip(s_eff, 0, 2)
    pel_y = base_y + bob
    if jump is not None:
        pel_y = pel_y + jump["pelvis_dy"](times)
    pel_xz = xz + l2 * sway[:, None]
    # lateral lean into turns (centripetal) and forward lean with speed/acceleration
    acc = np.gradient(_smooth(fwd, 2.0)) * FPS
    lean_f = np.deg2rad(P["lean"] + 3.0 * np.clip(s_eff, 0, 3.5)) * np.sign(fwd + 1e-6) * (np.abs(fwd) > 0.2) \
        + np.deg2rad(2.0) * np.clip(acc, -2, 2)
    lean_f = np.where(fwd < -0.1, -np.deg2rad(3.0), lean_f)  # slight backward lean walking backwards
    lean_side = np.clip(np.arctan2(speed * yr, 9.81), -0.35, 0.35) * 0.8
    twist = act * np.deg2rad(P["twist"]) * (0.5 + 0.5 * np.clip(s_eff, 0, 2)) * np.cos(theta - th_swing_mid)
    roll = act * np.deg2rad(P["roll"]) * np.cos(theta - th_swing_mid)
    if jump is not None:
        lean_f = lean_f + jump["lean"](times)

    def body_frame(pitch, rollang, yaw_off):
        fw = _rot_about(f3, up, yaw_off)
        lf = np.cross(up, fw)
        u = up + np.tan(pitch)[:, None] * fw + np.tan(rollang)[:, None] * lf
        return _frames_from(fw, u)

    R_pel = body_frame(0.3 * lean_f, -roll + 0.3 * lean_side, twist)
    hipL0 = _apply(R_pel, off[1])
    hipR0 = _apply(R_pel, off[2])

    # ---- feet: ankle from toe, pitch and yaw (exact foot length)
    ank_t, toe_t, foot_R = [], [], []
    for k in range(2):
        toe, fyaw, fpitch, _ = tracks[k]
        ff, fl = _yaw_dirs(fyaw)
        ff3 = np.stack([ff[:, 0], np.zeros(T), ff[:, 1]], -1)
        fl3 = np.stack([fl[:, 0], np.zeros(T), fl[:, 1]], -1)
        v = foot_v[k]  # (0, vy<0, vz>0) ankle -> toe in a flat foot
        # heel-up pitch rotates the foot about its left axis: toe goes down relative to ankle
        c, s = np.cos(fpitch), np.sin(fpitch)
        vy = v[1] * c - v[2] * s
        vz = v[1] * s + v[2] * c
        vec = vy[:, None] * up + vz[:, None] * ff3
        ank_t.append(toe - vec)
        toe_t.append(toe)
        foot_R.append((ff3, fl3, vec))

    # ---- pelvis lowering where a leg cannot reach its ankle target
    reach = (L1 + L2) * 0.998
    need = np.zeros(T)
    for k, h0 in ((0, hipL0), (1, hipR0)):
        hx = pel_xz[:, 0] + h0[:, 0] - ank_t[k][:, 0]
        hz = pel_xz[:, 1] + h0[:, 2] - ank_t[k][:, 2]
        r2 = hx * hx + hz * hz
        ymax = ank_t[k][:, 1] + np.sqrt(np.maximum(reach * reach - r2, 1e-6)) - h0[:, 1]
        stance_k = tracks[k][3] < 0.0  # only planted legs push the pelvis down
        need = np.maximum(need, np.where(stance_k, pel_y - ymax, 0.0))
    need = np.maximum(need, 0.0)
    if np.any(need > 0):
        from scipy.ndimage import maximum_filter1d
        # spread the lowering over the gait cycle (a dip at every step would exaggerate the bob)
        win = int(P.get("lower_win", 15))
        need_s = _smooth(maximum_filter1d(need, win, mode="nearest"), win / 4.0)
        pel_y = pel_y - np.maximum(need_s, need)
    pelvis = np.stack([pel_xz[:, 0], pel_y, pel_xz[:, 1]], -1)

    J = np.zeros((T, 22, 3))
    J[:, 0] = pelvis
    J[:, 1] = pelvis + hipL0
    J[:, 2] = pelvis + hipR0
    knee_pole = []
    for k, (hj, kj, aj, tj) in enumerate(((1, 4, 7, 10), (2, 5, 8, 11))):
        ff3 = foot_R[k][0]
        pole = _norm(0.6 * ff3 + 0.4 * R_pel[:, :, 2] + np.array([0.0, 0.05, 0.0]))
        knee, ank = _two_bone(J[:, hj], ank_t[k], np.linalg.norm(off[kj]), np.linalg.norm(off[aj]), pole)
        J[:, kj] = knee
        J[:, aj] = ank
        J[:, tj] = ank + foot_R[k][2] * (np.linalg.norm(off[tj]) / np.linalg.norm(foot_v[k]))

    # ---- spine, neck, head
    R_s1 = body_frame(0.55 * lean_f, 0.5 * lean_side + 0.3 * roll, 0.3 * twist)
    R_s2 = body_frame(0.8 * lean_f, 0.8 * lean_side, -0.3 * twist)
    R_s3 = body_frame(lean_f, lean_side, -0.8 * twist + P.get("torso_yaw", 0.0))
    J[:, 3] = J[:, 0] + _apply(R_pel, off[3])
    J[:, 6] = J[:, 3] + _apply(R_s1, off[6])
    J[:, 9] = J[:, 6] + _apply(R_s2, off[9])
    J[:, 12] = J[:, 9] + _apply(R_s3, off[12])
    J[:, 13] = J[:, 9] + _apply(R_s3, off[13])
    J[:, 14] = J[:, 9] + _apply(R_s3, off[14])
    look = _smooth(yr, 4.0) * 0.25  # look a little into turns
    R_nk = body_frame(0.2 * lean_f + np.deg2rad(P.get("head_pitch", 0.0)), 0.1 * lean_side, look)
    J[:, 15] = J[:, 12] + _apply(R_nk, off[15])
    R_sh = R_s3
    J[:, 16] = J[:, 13] + _apply(R_sh, off[16])
    J[:, 17] = J[:, 14] + _apply(R_sh, off[17])

    # ---- arms
    tl, tu, tf = R_s3[:, :, 0], R_s3[:, :, 1], R_s3[:, :, 2]
    th_landL = 2 * th_swing_mid
    arm_amp = np.deg2rad(P["arm_swing"]) * act * (0.35 + 0.65 * np.clip(s_eff / 1.4, 0, 1.6)) * (1 + 0.3 * run_g)
    elbow0 = np.deg2rad(P["elbow"] + 55.0 * run_g + 8.0 * np.clip(s_eff, 0, 2))
    for side, sj, ej, wj in ((1.0, 16, 18, 20), (-1.0, 17, 19, 21)):
        sgn = -1.0 if side > 0 else 1.0  # left arm backmost when the left leg is forward
        phi = sgn * arm_amp * np.cos(theta - th_landL) + np.deg2rad(4.0)
        if jump is not None:
            phi = phi + jump["arms"](times)
        abd = np.deg2rad(P["abduct"] + 6.0 * run_g) * np.ones(T)
        lat_v = side * tl
        d_hang = _norm(-tu * np.cos(abd)[..., None] + lat_v * np.sin(abd)[..., None])
        axis = -tl  # rotating about the body's right axis swings the arm forward
        upper = _rot_about(d_hang, axis, phi)
        fore = _rot_about(d_hang, axis, phi + elbow0)
        style = prog.style
        w_style = np.clip(times / 0.8, 0, 1) if style != "none" else np.zeros(T)
        u_dir, f_dir = upper, fore
        if style in ("wave_r", "wave_l") and ((style == "wave_r") == (side < 0)):
            osc = np.sin(2 * np.pi * P.get("wave_hz", 1.6) * times)
            su = _norm(lat_v * 0.75 + tu * 0.55 + tf * 0.15)
            sf = _norm(tu + lat_v * 0.45 * osc[:, None] + tf * 0.1)
            u_dir, f_dir = su, sf
        elif style == "arms_up":
            su = _norm(tu + lat_v * 0.25 + tf * 0.05)
            sf = _norm(tu + lat_v * 0.1)
            u_dir, f_dir = su, sf
        elif style == "arms_out":
            su = _norm(lat_v + tu * 0.05)
            sf = _norm(lat_v + tf * 0.05)
            u_dir, f_dir = su, sf
        elif style == "hands_hips":
            S = J[:, sj]
            tgt = J[:, 0] + _apply(R_pel, np.array([side * 0.17, 0.06, -0.01]))
            e, w = _two_bone(S, tgt, La, Lb, _norm(lat_v * 1.0 - tf * 0.6))
            su, sf = _norm(e - S), _norm(w - e)
            u_dir, f_dir = su, sf
        if style != "none" and u_dir is not upper:
            u_dir = _norm((1 - w_style[:, None]) * upper + w_style[:, None] * u_dir)
            f_dir = _norm((1 - w_style[:, None]) * fore + w_style[:, None] * f_dir)
        J[:, ej] = J[:, sj] + np.linalg.norm(off[ej]) * u_dir
        J[:, wj] = J[:, ej] + np.linalg.norm(off[wj]) * f_dir

    # ---- crop the pre-roll and move the start to the canonical pose
    J = J[n_pre:]
    info = {"speed": speed[n_pre:], "yaw": psi[n_pre:] - psi[n_pre], "swings": swings, "n_pre": n_pre}
    J = _to_start_frame(J, xz[n_pre], psi[n_pre])
    return J.astype(np.float32), info


def _to_start_frame(J, xz0, psi0):
    """Translate/rotate so the first root is at the ground origin facing +z; feet on the floor."""
    J = J.copy()
    J[..., 0] -= J[0, 0, 0]
    J[..., 2] -= J[0, 0, 2]
    # heading at frame 0 from the across-hip / across-shoulder vector (as HumanML3D does)
    across = (J[0, 2] - J[0, 1]) + (J[0, 17] - J[0, 16])  # right minus left
    fwd = np.cross(np.array([0.0, 1.0, 0.0]), across)
    ang = math.atan2(fwd[0], fwd[2])
    c, s = math.cos(-ang), math.sin(-ang)
    x, z = J[..., 0].copy(), J[..., 2].copy()
    J[..., 0] = c * x + s * z
    J[..., 2] = -s * x + c * z
    J[..., 1] -= J[..., 1].min()
    return J


def canonicalize(J):
    """Use the project's canonicalisation when available (same convention as the features)."""
    try:
        from gmd_ros.motion import representation as rep  # noqa: WPS433
        return np.asarray(rep.canonicalize_joints(J), dtype=np.float32)
    except (ImportError, AttributeError):
        return J


# ------------------------------------------------------------------------------- repertoire
SPEEDS = {  # m/s ranges
    "slow": (0.55, 0.95), "normal": (1.0, 1.5), "fast": (1.55, 2.0),
    "jog": (2.1, 2.7), "run": (2.8, 3.5), "back": (0.4, 1.0), "side": (0.3, 0.7),
}

ACTION_WEIGHTS = {
    "walk": 10, "jog": 4, "run": 4, "walk_backward": 4, "sidestep": 4, "turn_in_place": 5,
    "arc": 6, "circle": 3, "s_curve": 4, "zigzag": 3, "start": 4, "stop": 4, "stop_and_go": 4,
    "walk_turn": 9, "goto": 12, "walk_style": 6, "jump": 3, "stand": 3, "run_turn": 3,
}


def _speed_word(v):
    if v < 0.05:
        return "none"
    if v < 0.97:
        return "slow"
    if v < 1.52:
        return "normal"
    if v < 2.05:
        return "fast"
    if v < 2.75:
        return "jog"
    return "run"


def _body_params(rng):
    return {
        "clear": rng.uniform(0.06, 0.11), "pitch_off": np.deg2rad(rng.uniform(45, 60)), "heel_rise": rng.uniform(0.4, 0.55),
        "stance_w": rng.uniform(0.7, 1.0), "step_jitter": rng.uniform(0.0, 0.012),
        "bob": rng.uniform(0.006, 0.011), "bob_run": rng.uniform(0.045, 0.06),
        "sway": rng.uniform(0.012, 0.028), "knee_soft": rng.uniform(0.95, 0.97),
        "crouch_run": rng.uniform(0.02, 0.05), "lean": rng.uniform(0.0, 3.0),
        "twist": rng.uniform(3.0, 7.0), "roll": rng.uniform(2.0, 4.5),
        "arm_swing": rng.uniform(19.0, 31.0), "elbow": rng.uniform(10.0, 25.0),
        "abduct": rng.uniform(5.0, 12.0), "head_pitch": rng.uniform(-6.0, 6.0),
        "smooth": rng.uniform(4.0, 7.0), "wave_hz": rng.uniform(1.2, 2.0),
        "shift_period": rng.uniform(2.0, 4.0), "shift_phase": rng.uniform(0, 2 * np.pi),
    }


def make_program(rng, action: str | None = None) -> Program:
    """A random program (root-path segments + caption descriptors) for one motion."""
    if action is None:
        names = list(ACTION_WEIGHTS)
        w = np.array([ACTION_WEIGHTS[n] for n in names], float)
        action = names[int(rng.choice(len(names), p=w / w.sum()))]
    P = _body_params(rng)
    U = rng.uniform
    side = 1.0 if rng.random() < 0.5 else -1.0  # +1 = left
    segs, desc = [], []
    style = "none"
    jump = None
    stand_sway = 0.0

    def spd(cat):
        return U(*SPEEDS[cat])

    def wcat():
        return ["slow", "normal", "normal", "fast"][int(rng.integers(4))]

    if action == "walk":
        cat = wcat(); v = spd(cat); d = U(3, 9)
        drift = U(-0.08, 0.08)
        segs = [Segment(d, v, 0, drift)]
        desc = [("walk", {"speed": cat})]
    elif action in ("jog", "run"):
        v = spd(action); d = U(2.5, 7)
        segs = [Segment(d, v, 0, U(-0.06, 0.06))]
        desc = [(action, {"speed": action})]
    elif action == "walk_backward":
        v = spd("back"); d = U(3, 8)
        segs = [Segment(d, -v, 0, U(-0.05, 0.05))]
        desc = [("backward", {"speed": "slow" if v < 0.7 else "normal"})]
    elif action == "sidestep":
        v = spd("side"); d = U(2.5, 6)
        segs = [Segment(d, 0, side * v, 0)]
        desc = [("sidestep", {"side": side})]
    elif action == "turn_in_place":
        ang = float(rng.choice([np.pi / 2, np.pi / 2, np.pi, np.pi, 2 * np.pi, U(0.5, 2.8)]))
        rate = U(1.2, 2.2)
        d = ang / rate
        pre = U(0.3, 1.0)
        segs = [Segment(pre), Segment(d, 0, 0, side * rate), Segment(U(0.8, 2.0))]
        desc = [("turn_place", {"side": side, "angle": ang})]
    elif action in ("arc", "circle"):
        cat = wcat() if rng.random() < 0.8 else "jog"
        v = spd(cat)
        if action == "circle":
            radius = U(1.2, 3.5) if cat != "jog" else U(2.5, 4.0)
            rate = v / radius
            d = min(10.0, 2 * np.pi / rate * U(0.9, 1.1))
        else:
            rate = U(0.25, 0.9)
            d = U(3, 8)
        segs = [Segment(d, v, 0, side * rate)]
        desc = [(action, {"speed": cat, "side": side})]
    elif action == "s_curve":
        cat = wcat(); v = spd(cat); rate = U(0.4, 0.9); d = U(1.6, 3.0)
        segs = [Segment(d, v, 0, side * rate), Segment(d, v, 0, -side * rate)]
        if rng.random() < 0.4:
            segs.append(Segment(d, v, 0, side * rate))
        desc = [("s_curve", {"speed": cat, "side": side})]
    elif action == "zigzag":
        cat = wcat(); v = spd(cat); n = int(rng.integers(3, 6)); leg = U(1.0, 2.0)
        turn = U(0.8, 1.4)
        segs = []
        sgn = side
        for i in range(n):
            segs.append(Segment(leg, v, 0, 0))
            segs.append(Segment(0.5, v * 0.8, 0, sgn * turn / 0.5 * (1 if i == 0 else 2)))
            sgn = -sgn
        segs.append(Segment(leg, v, 0, 0))
        P["smooth"] = 3.0
        desc = [("zigzag", {"speed": cat})]
    elif action == "start":
        cat = wcat() if rng.random() < 0.85 else "jog"; v = spd(cat)
        segs = [Segment(U(0.8, 2.0)), Segment(U(2.5, 6.0), v, 0, U(-0.05, 0.05))]
        desc = [("stand", {}), ("walk" if cat != "jog" else "jog", {"speed": cat})]
    elif action == "stop":
        cat = wcat() if rng.random() < 0.85 else "jog"; v = spd(cat)
        segs = [Segment(U(2.0, 5.0), v, 0, U(-0.05, 0.05)), Segment(U(1.2, 2.5))]
        desc = [("walk" if cat != "jog" else "jog", {"speed": cat}), ("stop", {})]
    elif action == "stop_and_go":
        cat = wcat(); v = spd(cat)
        segs = [Segment(U(1.5, 3.0), v), Segment(U(0.8, 1.8)), Segment(U(1.5, 3.0), spd(cat))]
        desc = [("walk", {"speed": cat}), ("stop", {}), ("walk_again", {})]
    elif action == "walk_turn":
        cat = wcat() if rng.random() < 0.85 else "jog"; v = spd(cat)
        ang = U(0.5, np.pi)
        rate = U(0.8, 1.6)
        segs = [Segment(U(1.5, 3.5), v), Segment(ang / rate, v * U(0.6, 0.9), 0, side * rate),
                Segment(U(1.0, 3.0), v)]
        desc = [("walk" if cat != "jog" else "jog", {"speed": cat}), ("turn", {"side": side, "angle": ang})]
    elif action == "run_turn":
        v = spd("run" if rng.random() < 0.5 else "jog")
        cat = _speed_word(v)
        ang = U(0.6, 2.0); rate = U(0.6, 1.1)
        segs = [Segment(U(1.2, 2.5), v), Segment(ang / rate, v * 0.85, 0, side * rate), Segment(U(0.8, 2.0), v)]
        desc = [(cat, {"speed": cat}), ("turn", {"side": side, "angle": ang})]
    elif action == "goto":
        # turn toward an arbitrary direction (in place or on the way), then walk there (<= 10 m)
        cat = wcat(); v = spd(cat)
        ang = U(-np.pi, np.pi)
        side = 1.0 if ang > 0 else -1.0
        a = abs(ang)
        if rng.random() < 0.5 and a > 0.6:
            rate = U(1.3, 2.2)
            segs = [Segment(U(0.2, 0.8)), Segment(a / rate, 0, 0, side * rate)]
            dist = U(1.5, 8.5)
            segs.append(Segment(dist / v, v))
            if rng.random() < 0.4:
                segs.append(Segment(U(0.8, 1.5)))
            desc = [("turn_place", {"side": side, "angle": a}), ("walk", {"speed": cat})]
            if len(segs) == 4:
                desc.append(("stop", {}))
        else:
            rate = U(0.6, 1.4)
            dist = U(1.5, 8.0)
            segs = [Segment(U(0.3, 1.0), v * 0.8), Segment(a / rate, v * U(0.6, 0.9), 0, side * rate),
                    Segment(dist / v, v)]
            desc = [("walk", {"speed": cat}), ("turn", {"side": side, "angle": a})]
    elif action == "walk_style":
        style = ["wave_r", "wave_l", "arms_up", "hands_hips", "arms_out"][int(rng.integers(5))]
        cat = ["slow", "normal", "normal"][int(rng.integers(3))]
        v = spd(cat)
        d = U(3, 7)
        if rng.random() < 0.2:
            v, cat = 0.0, "none"
            segs = [Segment(d)]
        else:
            segs = [Segment(d, v, 0, U(-0.3, 0.3))]
        desc = [("style", {"style": style, "speed": cat})]
    elif action == "jump":
        dist = U(0.4, 1.3)
        t_c = U(0.8, 1.6)  # crouch start
        t0 = t_c + U(0.35, 0.55)  # take-off
        tf = U(0.3, 0.45)
        t1 = t0 + tf
        depth = U(0.12, 0.22)
        h = 9.81 * tf * tf / 8.0 + 0.05
        total = t1 + U(1.2, 2.5)

        def pelvis_dy(t, t_c=t_c, t0=t0, t1=t1, depth=depth, h=h):
            y = np.zeros_like(t)
            m = (t >= t_c) & (t < t0)
            u = (t[m] - t_c) / (t0 - t_c)
            y[m] = -depth * np.sin(np.pi * np.clip(u / 0.75, 0, 1) * 0.5) ** 2 * (u < 0.75) + \
                (u >= 0.75) * (-depth + depth * 1.2 * ((u - 0.75) / 0.25) ** 2)
            m = (t >= t0) & (t < t1)
            u = (t[m] - t0) / (t1 - t0)
            y[m] = 0.2 * depth + h * 4 * u * (1 - u)
            m = (t >= t1) & (t < t1 + 0.9)
            u = (t[m] - t1) / 0.9
            y[m] = -depth * 0.8 * np.sin(np.pi * u) * (1 - u) * 2.0 + 0.2 * depth * (1 - u) ** 8
            return _smooth(y, 1.0)

        def lean(t, t_c=t_c, t0=t0, t1=t1):
            y = np.zeros_like(t)
            m = (t >= t_c) & (t < t1 + 0.8)
            u = (t[m] - t_c) / (t1 + 0.8 - t_c)
            y[m] = np.deg2rad(25) * np.sin(np.pi * u)
            return y

        def arms(t, t_c=t_c, t0=t0, t1=t1):
            y = np.zeros_like(t)
            m = (t >= t_c) & (t < t0)
            u = (t[m] - t_c) / (t0 - t_c)
            y[m] = -np.deg2rad(45) * np.sin(np.pi * 0.5 * u / 0.8) * (u < 0.8) + (u >= 0.8) * np.deg2rad(-45 + 600 * (u - 0.8))
            m = (t >= t0) & (t < t1 + 0.6)
            u = (t[m] - t0) / (t1 + 0.6 - t0)
            y[m] = np.deg2rad(75) * (1 - u) ** 2
            return _smooth(y, 1.0)

        jump = {"takeoff": t0, "land": t1, "pelvis_dy": pelvis_dy, "lean": lean, "arms": arms}
        vj = dist / tf
        segs = [Segment(t0), Segment(tf, vj), Segment(total - t1)]
        P["smooth"] = 0.0
        desc = [("jump", {"dist": dist})]
    elif action == "stand":
        d = U(2.5, 7)
        segs = [Segment(d)]
        stand_sway = U(0.02, 0.05)
        desc = [("stand_shift", {})]
    else:
        raise ValueError(f"unknown action {action!r}")

    # clip total length to 2..10 s
    total = sum(s.dur for s in segs)
    if total > 10.0:
        k = 10.0 / total
        for s in segs:
            s.dur *= k
    elif total < 2.0:
        segs.append(Segment(2.0 - total + 0.1, segs[-1].fwd, segs[-1].lat, segs[-1].yaw_rate))
    return Program(action=action, segments=segs, desc=desc, style=style, jump=jump,
                   stand_sway=stand_sway, params=P)


# ---------------------------------------------------------------------------------- one motion
def motion_seed(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def generate_motion(seed: int, index: int, offsets=None, action: str | None = None):
    """Deterministic motion ``index`` of the set ``seed``: (joints (T,22,3), captions[3], meta)."""
    from gmd_ros.data import captions as cap
    rng = motion_seed(seed, index)
    prog = make_program(rng, action)
    joints, info = synthesize(prog, rng, offsets)
    joints = canonicalize(joints)
    root = joints[:, 0, [0, 2]]
    sp = np.linalg.norm(np.diff(root, axis=0), axis=-1) * FPS
    meta = {
        "action": prog.action, "style": prog.style,
        "frames": int(len(joints)),
        "duration": round(len(joints) / FPS, 3),
        "mean_speed": round(float(np.mean(sp)), 4),
        "max_speed": round(float(np.max(_smooth(sp, 2.0))), 4),
        "turn_deg": round(float(np.rad2deg(info["yaw"][-1])), 2),
        "end_x": round(float(root[-1, 0]), 3), "end_z": round(float(root[-1, 1]), 3),
        "speed_word": _speed_word(float(np.median(sp[sp > 0.2])) if np.any(sp > 0.2) else 0.0),
    }
    texts = cap.make_captions(prog.desc, rng, n=3)
    return joints, texts, meta


# ------------------------------------------------------------------------------------- writer
def _features(joints):
    from gmd_ros.motion import representation as rep
    return np.asarray(rep.joints_to_features(joints, absolute=True), dtype=np.float32)


def _work(args):
    seed, index, out, names_only = args
    from gmd_ros.data import captions as cap
    name = f"{index:06d}"
    joints, texts, meta = generate_motion(seed, index)
    np.save(os.path.join(out, "new_joints", name + ".npy"), joints)
    feats = _features(joints)
    np.save(os.path.join(out, "new_joint_vecs", name + ".npy"), feats)
    with open(os.path.join(out, "texts", name + ".txt"), "w") as fh:
        for t in texts:
            fh.write(cap.humanml3d_line(t) + "\n")
    meta["name"] = name
    return meta


def split_names(names, seed, frac=(0.85, 0.05, 0.10)):
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
    perm = rng.permutation(len(names))
    n_tr = int(round(frac[0] * len(names)))
    n_va = int(round(frac[1] * len(names)))
    idx = {"train": perm[:n_tr], "val": perm[n_tr:n_tr + n_va], "test": perm[n_tr + n_va:]}
    return {k: sorted(names[i] for i in v) for k, v in idx.items()}


def write_dataset(out: str, num: int, seed: int = 0, workers: int = 2, progress: bool = True,
                  stats_max: int = 4000) -> dict:
    """Generate ``num`` motions into the HumanML3D layout at ``out``; returns summary stats."""
    from gmd_ros.motion import representation as rep
    for d in ("new_joints", "new_joint_vecs", "texts"):
        os.makedirs(os.path.join(out, d), exist_ok=True)
    jobs = [(seed, i, out, False) for i in range(num)]
    t0 = time.time()
    metas = []
    bar = None
    if progress:
        try:
            from tqdm import tqdm
            bar = tqdm(total=num, desc="synth", unit="motion", file=sys.stderr)
        except ImportError:
            bar = None
    if workers > 1 and num > 1:
        import multiprocessing as mp
        ctx = mp.get_context("fork")
        with ctx.Pool(workers) as pool:
            for m in pool.imap(_work, jobs, chunksize=16):
                metas.append(m)
                if bar is not None:
                    bar.update(1)
    else:
        for j in jobs:
            metas.append(_work(j))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    with open(os.path.join(out, "variant.txt"), "w") as fh:
        fh.write("absolute\n")
    names = [m["name"] for m in metas]
    splits = split_names(names, seed)
    for k, v in splits.items():
        with open(os.path.join(out, f"{k}.txt"), "w") as fh:
            fh.write("\n".join(v) + "\n")
    split_of = {n: k for k, v in splits.items() for n in v}
    # mean / std over (a deterministic subset of) the training split
    train = splits["train"]
    if len(train) > stats_max:
        sel = np.random.default_rng(np.random.SeedSequence([int(seed), 11])).choice(len(train), stats_max, replace=False)
        train_sel = [train[i] for i in sorted(sel)]
    else:
        train_sel = train
    feats = [np.load(os.path.join(out, "new_joint_vecs", n + ".npy")) for n in train_sel]
    mean, std = rep.compute_mean_std(feats)
    np.save(os.path.join(out, "Mean.npy"), np.asarray(mean, np.float32))
    np.save(os.path.join(out, "Std.npy"), np.asarray(std, np.float32))
    keys = ["name", "split", "action", "style", "speed_word", "frames", "duration", "mean_speed",
            "max_speed", "turn_deg", "end_x", "end_z"]
    with open(os.path.join(out, "meta.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for m in metas:
            m["split"] = split_of[m["name"]]
            w.writerow({k: m[k] for k in keys})
    elapsed = time.time() - t0
    return {"num": num, "seconds": elapsed, "rate": num / max(elapsed, 1e-9), "splits": {k: len(v) for k, v in splits.items()}}


def main(argv=None):
    ap = argparse.ArgumentParser(description="Generate procedural locomotion in the HumanML3D layout.")
    ap.add_argument("--out", default="data/synth")
    ap.add_argument("--num", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-progress", action="store_true")
    a = ap.parse_args(argv)
    res = write_dataset(a.out, a.num, a.seed, a.workers, progress=not a.no_progress)
    print(f"wrote {res['num']} motions to {a.out} in {res['seconds']:.1f} s ({res['rate']:.1f} motions/s); "
          f"splits {res['splits']}")


if __name__ == "__main__":
    main()


# ------------------------------------------------------------------------------ gait statistics
def gait_stats(joints: np.ndarray, fps: int = FPS) -> dict:
    """Gait measures of a locomotion clip (T,22,3), HumanML3D frame: mean root speed (m/s),
    cadence (steps/s), step length (m), toe clearance (m, 95th percentile of toe height above its
    lowest), pelvis bob (m, 5-95 % range of the de-trended pelvis height), arm swing (m, 5-95 %
    range of the wrists' fore-aft offset from the pelvis)."""
    j = np.asarray(joints, dtype=np.float64)
    root = j[:, 0, [0, 2]]
    vel = np.gradient(root, axis=0) * fps
    speed = float(np.mean(np.linalg.norm(np.diff(root, axis=0), axis=-1)) * fps)
    vdir = _smooth(vel, 4.0)
    vdir = vdir / np.maximum(np.linalg.norm(vdir, axis=-1, keepdims=True), 1e-6)
    s = np.sum((j[:, 10, [0, 2]] - j[:, 11, [0, 2]]) * vdir, -1)
    s = s - _smooth(s, 15.0)
    sg = np.sign(s)
    cross = np.nonzero(sg[1:] * sg[:-1] < 0)[0]
    if len(cross) >= 2:
        cad = (len(cross) - 1) / ((cross[-1] - cross[0]) / fps)
    else:
        cad = float("nan")
    toe_h = j[:, [10, 11], 1] - j[:, [10, 11], 1].min(axis=0)
    clearance = float(np.percentile(toe_h, 95))
    py = j[:, 0, 1]
    bob = py - _smooth(py, 8.0)
    bob_r = float(np.percentile(bob, 95) - np.percentile(bob, 5))
    fwd_face = np.cross(np.array([0.0, 1.0, 0.0]), (j[:, 2] - j[:, 1]) + (j[:, 17] - j[:, 16]))[:, [0, 2]]
    fwd_face = fwd_face / np.maximum(np.linalg.norm(fwd_face, axis=-1, keepdims=True), 1e-6)
    arm = []
    for w in (20, 21):
        d = np.sum((j[:, w, [0, 2]] - j[:, 0, [0, 2]]) * fwd_face, -1)
        arm.append(np.percentile(d, 95) - np.percentile(d, 5))
    return {"speed": speed, "cadence": float(cad), "step_length": float(speed / cad) if cad == cad else float("nan"),
            "clearance": clearance, "pelvis_bob": bob_r, "arm_swing": float(np.mean(arm))}


def walk_at_speed(v: float, seed: int = 0, n: int = 5, duration: float = 4.0) -> list:
    """``n`` straight walks/runs at ground speed ``v`` (for calibration against real clips)."""
    out = []
    for i in range(n):
        rng = motion_seed(seed + 1000, i)
        prog = make_program(rng, "walk" if v < 2.0 else "run")
        prog.segments = [Segment(duration, v, 0.0, 0.0)]
        j, _ = synthesize(prog, rng)
        out.append(canonicalize(j))
    return out
