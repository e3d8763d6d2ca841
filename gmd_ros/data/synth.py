"""Procedural full-body locomotion in the HumanML3D frame (y up, start facing +z, metres, 20 fps).

A motion is made in three layers:

1. a *program* (list of segments: duration, forward / lateral speed in the body frame, yaw rate,
   upper-body style), drawn by the action's builder in ``PROGRAM_BUILDERS`` with a random
   :class:`BodyParams`, that is smoothed and integrated into a root path ``(x, z, yaw)`` per frame;
2. a *footstep plan*: discrete alternating steps whose footholds are read off the future root path
   (mid-stance), with cadence and duty factor from the speed; a planted toe is exactly still;
3. the *body* (:func:`synthesize`: root path, gait phase, pelvis, legs, spine, arms): legs by
   analytic two-bone IK (``gmd_ros.motion.ik``) onto the feet (pelvis lowered where a leg cannot reach),
   pelvis bob / sway / twist from the gait phase, torso lean with speed and into turns, arms swinging
   against the legs (or a style: waving, arms raised, hands on hips, arms out), a steady head.

Every joint is its parent plus a rotated bone of constant length, so bone lengths are exact.
Left is +x when facing +z (``frames.py``); a positive yaw rate turns the person to their left.

CLI: ``python -m gmd_ros.data.synth --out data/synth --num 20000 --seed 0``.
"""
from __future__ import annotations

import argparse
import csv
import functools
import math
import os
import sys
import time
from dataclasses import dataclass, field

import numpy as np

from gmd_ros.motion import representation as rep
from gmd_ros.motion import skeleton
from gmd_ros.motion.gait import cadence, duty, plan_steps, yaw_dirs as _yaw_dirs
from gmd_ros.motion.ik import two_bone_ik

FPS = 20
DT = 1.0 / FPS
PARENTS = np.array([-1, 0, 0, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 9, 9, 12, 13, 14, 16, 17, 18, 19])

# Rest-pose bone directions (child minus parent, y up, facing +z, +x = left) of the generated
# body, with the lengths of an average adult (about 1.7 m); rest_offsets() keeps the directions
# and takes the lengths from the project skeleton.
_REST_SHAPE = np.array([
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
    directions of ``_REST_SHAPE`` (a natural pose: foot pointing down-forward, hips below the
    pelvis).  Only the lengths matter for the features; the directions shape the synthetic body."""
    lengths = np.linalg.norm(np.asarray(skeleton.rest_offsets(), dtype=np.float64), axis=-1)
    d = _REST_SHAPE / np.maximum(np.linalg.norm(_REST_SHAPE, axis=-1, keepdims=True), 1e-12)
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


def _rot_about(v: np.ndarray, axis: np.ndarray, ang: np.ndarray) -> np.ndarray:
    """Rodrigues rotation of (T,3) vectors about unit (T,3) axes by (T,) angles."""
    c, s = np.cos(ang)[:, None], np.sin(ang)[:, None]
    return v * c + np.cross(axis, v) * s + axis * np.sum(axis * v, -1, keepdims=True) * (1 - c)


def _two_bone(root, target, a, b, pole):
    """Two-bone IK (the shared :func:`gmd_ros.motion.ik.two_bone_ik`) with exact lengths ``a`` and
    ``b``, the middle joint bent toward the direction ``pole``, the reach clamped 1 um short of
    ``a + b`` and the end bone aimed at the target."""
    ab = a + b
    return two_bone_ik(root, target, root + pole, a, b, max_extension=(ab - 1e-6) / ab, aim=True)


# ----------------------------------------------------------------------------------- programs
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
    params: BodyParams | None = None  # body style (make_program draws it)


def _controls(prog: Program, rng) -> tuple:
    n = [max(1, int(round(s.dur * FPS))) for s in prog.segments]
    fwd = np.concatenate([np.full(k, s.fwd) for k, s in zip(n, prog.segments)])
    lat = np.concatenate([np.full(k, s.lat) for k, s in zip(n, prog.segments)])
    yr = np.concatenate([np.full(k, s.yaw_rate) for k, s in zip(n, prog.segments)])
    sig = prog.params.smooth
    return _smooth(fwd, sig), _smooth(lat, sig), _smooth(yr, sig * 0.8)


def _integrate(fwd, lat, yr):
    psi = np.concatenate([[0.0], np.cumsum(yr[:-1] * DT)])
    f, l = _yaw_dirs(psi)
    vel = f * fwd[:, None] + l * lat[:, None]
    xz = np.concatenate([[[0.0, 0.0]], np.cumsum(vel[:-1] * DT, axis=0)])
    return xz, psi, vel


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
            clear = max(0.065, params.clear * (0.35 + 0.65 * min(1.0, dist / 0.6)) + 0.03 * min(v, 3.5)
                        + 0.06 * min(max(v - 1.9, 0.0), 1.5))
            hb = np.sin(np.pi * u) ** 0.6
            toe[m, 0] = p0[0] + (p1[0] - p0[0]) * sh
            toe[m, 2] = p0[1] + (p1[1] - p0[1]) * sh
            toe[m, 1] = TOE_H + clear * hb
            dy = (y1 - y0 + np.pi) % (2 * np.pi) - np.pi
            yaw[m] = y0 + dy * sh
            # toe-off pitch (heel up) decaying, a little toe-up before landing
            p_off = params.pitch_off * min(1.0, dist / 0.5)
            pitch[m] = p_off * np.clip(1 - u / 0.55, 0, 1) ** 2 - 0.25 * p_off * np.sin(np.pi * np.clip((u - 0.45) / 0.55, 0, 1))
            prog[m] = u
        # heel rise (rolling over the planted toe) during the last part of each stance
        prev_land = None
        for (t0, t1, p0, p1, y0, y1) in swings[k]:
            dist = float(np.linalg.norm(p1 - p0))
            p_off = params.pitch_off * min(1.0, dist / 0.5)
            st = (t0 - prev_land) if prev_land is not None else 0.35
            rise = max(0.1, params.heel_rise * st)
            m = (times > t0 - rise) & (times <= t0)
            if np.any(m) and p_off > 0:
                r = 1 - (t0 - times[m]) / rise
                pitch[m] = np.maximum(pitch[m], p_off * r ** 1.5)
            prev_land = t1
        out.append((toe, yaw, pitch, prog))
    return out


# -------------------------------------------------------------------------------- body assembly
@dataclass(frozen=True)
class _Limbs:
    """Bone lengths (m) of the generator skeleton, from its rest offsets ``off`` (22, 3)."""
    off: np.ndarray
    thigh: float
    shin: float
    upper_arm: float
    forearm: float
    foot_v: tuple  # per foot (left, right): ankle -> toe of the flat foot, (0, down < 0, forward > 0)
    hip_w: float  # half the distance between the hips

    @classmethod
    def from_offsets(cls, off: np.ndarray) -> "_Limbs":
        return cls(
            off=off,
            thigh=0.5 * (np.linalg.norm(off[4]) + np.linalg.norm(off[5])),
            shin=0.5 * (np.linalg.norm(off[7]) + np.linalg.norm(off[8])),
            upper_arm=0.5 * (np.linalg.norm(off[18]) + np.linalg.norm(off[19])),
            forearm=0.5 * (np.linalg.norm(off[20]) + np.linalg.norm(off[21])),
            foot_v=(np.array([0.0, off[10][1], math.hypot(off[10][0], off[10][2])]),
                    np.array([0.0, off[11][1], math.hypot(off[11][0], off[11][2])])),
            hip_w=0.5 * (abs(off[1][0]) + abs(off[2][0])),
        )


@dataclass
class _RootPath:
    """Per-frame controls and their integral, pre-roll included (the first ``n_pre`` frames)."""
    fwd: np.ndarray  # (T,) forward speed command, body frame (m/s)
    lat: np.ndarray  # (T,) lateral speed command (m/s)
    yr: np.ndarray  # (T,) yaw rate (rad/s)
    xz: np.ndarray  # (T, 2) ground position
    psi: np.ndarray  # (T,) yaw
    speed: np.ndarray  # (T,) ground speed (m/s)
    n_pre: int

    @property
    def times(self) -> np.ndarray:
        return np.arange(len(self.xz)) * DT


def _root_path(prog: Program, rng, preroll: float) -> _RootPath:
    """The program's smoothed controls, integrated; a motion that starts moving gets ``preroll``
    seconds of the first control before it so it can start mid-gait (a jump gets none)."""
    fwd, lat, yr = _controls(prog, rng)
    moving0 = abs(fwd[0]) + abs(lat[0]) + abs(yr[0]) > 1e-3
    n_pre = int(round(preroll * FPS)) if (moving0 and prog.jump is None) else 0
    if n_pre:
        fwd = np.concatenate([np.full(n_pre, fwd[0]), fwd])
        lat = np.concatenate([np.full(n_pre, lat[0]), lat])
        yr = np.concatenate([np.full(n_pre, yr[0]), yr])
    xz, psi, vel = _integrate(fwd, lat, yr)
    return _RootPath(fwd, lat, yr, xz, psi, np.linalg.norm(vel, axis=-1), n_pre)


@dataclass
class _Gait:
    """Gait phase and the gait-dependent amplitudes, per frame."""
    theta: np.ndarray  # phase (rad): left foot lifts at 0 mod 2 pi, right at pi
    act: np.ndarray  # activity envelope: 1 while stepping, fading out when standing
    s_eff: np.ndarray  # smoothed ground speed (m/s)
    th_swing_mid: np.ndarray  # mid-swing of the left foot in phase units
    run_g: np.ndarray  # 0 walking .. 1 running


def _gait_phase(swings, root: _RootPath) -> np.ndarray:
    """Phase from the lift events, extrapolated beyond the first / last at the local cadence."""
    times = root.times
    ev_t, ev_p = [], []
    for k in range(2):
        for sw in swings[k]:
            ev_t.append(sw[0])
            ev_p.append(k)
    if not ev_t:
        return np.zeros(len(times))
    order = np.argsort(ev_t)
    ev_t = np.array(ev_t)[order]
    ev_k = np.array(ev_p)[order]
    ph = [0.0 if ev_k[0] == 0 else np.pi]
    for i in range(1, len(ev_t)):
        ph.append(ph[-1] + np.pi if ev_k[i] != ev_k[i - 1] else ph[-1] + 2 * np.pi)
    theta = np.interp(times, ev_t, ph, left=ph[0], right=ph[-1])
    c = cadence(np.maximum(root.speed, np.abs(root.yr) * 0.45))
    pre = times < ev_t[0]
    theta[pre] = ph[0] - np.pi * c[pre] * (ev_t[0] - times[pre])
    post = times > ev_t[-1]
    theta[post] = ph[-1] + np.pi * c[post] * (times[post] - ev_t[-1])
    return theta


def _gait(swings, root: _RootPath) -> _Gait:
    times = root.times
    act = np.zeros(len(times))
    for k in range(2):
        for sw in swings[k]:
            act[(times >= sw[0] - 0.25) & (times <= sw[1] + 0.25)] = 1.0
    act = _smooth(act, 3.0)
    s_eff = _smooth(root.speed, 2.0)
    d_now = duty(s_eff)
    th_swing_mid = np.pi * (1.0 - d_now) * 2.0 / 2.0
    run_g = np.clip((s_eff - 1.9) / 0.4, 0.0, 1.0)
    return _Gait(_gait_phase(swings, root), act, s_eff, th_swing_mid, run_g)


def _body_frame(f3, pitch, rollang, yaw_off):
    """Body axes (T, 3, 3) about the heading ``f3`` (T, 3): yawed by ``yaw_off``, then pitched
    forward and rolled (rad)."""
    up = np.tile([0.0, 1.0, 0.0], (len(f3), 1))
    fw = _rot_about(f3, up, yaw_off)
    lf = np.cross(up, fw)
    u = up + np.tan(pitch)[:, None] * fw + np.tan(rollang)[:, None] * lf
    return _frames_from(fw, u)


@dataclass
class _Posture:
    """Pelvis path (before any lowering for reach) and the trunk angles (rad), per frame."""
    pel_xz: np.ndarray  # (T, 2)
    pel_y: np.ndarray  # (T,)
    lean_f: np.ndarray  # forward lean
    lean_side: np.ndarray  # lean into turns
    twist: np.ndarray
    roll: np.ndarray
    f3: np.ndarray  # (T, 3) heading direction

    def frame(self, pitch, rollang, yaw_off):
        return _body_frame(self.f3, pitch, rollang, yaw_off)


def _pelvis(prog: Program, limbs: _Limbs, root: _RootPath, gait: _Gait, jump) -> tuple:
    """``(pel_xz, pel_y)``: the root path with the side sway, at the standing hip height with the
    bob (and a jump's vertical profile)."""
    P, times = prog.params, root.times
    theta, act, s_eff, th_swing_mid, run_g = gait.theta, gait.act, gait.s_eff, gait.th_swing_mid, gait.run_g
    bob_amp = act * (P.bob * np.clip((s_eff / 1.2) ** 2, 0.15, 2.0) * (1 - run_g) + run_g * P.bob_run)
    bob = bob_amp * (1 - 2 * run_g) * np.cos(2 * (theta - th_swing_mid))
    sway = act * P.sway * np.clip(1.3 - 0.5 * s_eff, 0.2, 1.0) * np.cos(theta - th_swing_mid - np.pi)
    if prog.stand_sway > 0:
        per = P.shift_period
        sway = sway + (1 - act) * prog.stand_sway * np.sin(2 * np.pi * times / per + P.shift_phase)
    hip_h = limbs.thigh + limbs.shin + (TOE_H - limbs.foot_v[0][1])  # straight-leg hip height above floor
    base_y = hip_h * P.knee_soft - limbs.off[1][1] - P.crouch_run * run_g - 0.02 * np.clip(s_eff, 0, 2)
    pel_y = base_y + bob
    if jump is not None:
        pel_y = pel_y + jump["pelvis_dy"](times)
    _, l2 = _yaw_dirs(root.psi)
    return root.xz + l2 * sway[:, None], pel_y


def _posture(prog: Program, limbs: _Limbs, root: _RootPath, gait: _Gait, jump) -> _Posture:
    """Pelvis path plus the trunk: forward lean with speed / acceleration (slightly back when
    walking backwards), lateral lean into turns, twist and roll with the gait phase."""
    P, fwd, times = prog.params, root.fwd, root.times
    cyc = np.cos(gait.theta - gait.th_swing_mid)
    pel_xz, pel_y = _pelvis(prog, limbs, root, gait, jump)
    acc = np.gradient(_smooth(fwd, 2.0)) * FPS
    lean_f = np.deg2rad(P.lean + 3.0 * np.clip(gait.s_eff, 0, 3.5)) * np.sign(fwd + 1e-6) * (np.abs(fwd) > 0.2) \
        + np.deg2rad(2.0) * np.clip(acc, -2, 2)
    lean_f = np.where(fwd < -0.1, -np.deg2rad(3.0), lean_f)
    lean_side = np.clip(np.arctan2(root.speed * root.yr, 9.81), -0.35, 0.35) * 0.8
    twist = gait.act * np.deg2rad(P.twist) * (0.5 + 0.5 * np.clip(gait.s_eff, 0, 2)) * cyc
    roll = gait.act * np.deg2rad(P.roll) * cyc
    if jump is not None:
        lean_f = lean_f + jump["lean"](times)
    f2, _ = _yaw_dirs(root.psi)
    f3 = np.stack([f2[:, 0], np.zeros(len(f2)), f2[:, 1]], -1)
    return _Posture(pel_xz, pel_y, lean_f, lean_side, twist, roll, f3)


def _foot_targets(tracks, limbs: _Limbs) -> tuple:
    """Per foot: the ankle target (T, 3) behind its toe track, and (forward (T, 3), ankle -> toe
    (T, 3)); the foot keeps its exact length, pitched heel-up about its left axis."""
    ank_t, foot_R = [], []
    for k in range(2):
        toe, fyaw, fpitch, _ = tracks[k]
        T = len(toe)
        up = np.tile([0.0, 1.0, 0.0], (T, 1))
        ff, _ = _yaw_dirs(fyaw)
        ff3 = np.stack([ff[:, 0], np.zeros(T), ff[:, 1]], -1)
        v = limbs.foot_v[k]
        c, s = np.cos(fpitch), np.sin(fpitch)
        vy = v[1] * c - v[2] * s
        vz = v[1] * s + v[2] * c
        vec = vy[:, None] * up + vz[:, None] * ff3
        ank_t.append(toe - vec)
        foot_R.append((ff3, vec))
    return ank_t, foot_R


def _reach_lowered(pel_y, pel_xz, hips0, ank_t, tracks, limbs: _Limbs, P) -> np.ndarray:
    """``pel_y`` lowered where a planted leg cannot reach its ankle target; the lowering is spread
    over about a gait cycle (a dip at every step would exaggerate the bob)."""
    reach = (limbs.thigh + limbs.shin) * 0.998
    need = np.zeros(len(pel_y))
    for k, h0 in enumerate(hips0):
        hx = pel_xz[:, 0] + h0[:, 0] - ank_t[k][:, 0]
        hz = pel_xz[:, 1] + h0[:, 2] - ank_t[k][:, 2]
        r2 = hx * hx + hz * hz
        ymax = ank_t[k][:, 1] + np.sqrt(np.maximum(reach * reach - r2, 1e-6)) - h0[:, 1]
        stance_k = tracks[k][3] < 0.0
        need = np.maximum(need, np.where(stance_k, pel_y - ymax, 0.0))
    need = np.maximum(need, 0.0)
    if not np.any(need > 0):
        return pel_y
    from scipy.ndimage import maximum_filter1d
    win = int(P.lower_win)
    need_s = _smooth(maximum_filter1d(need, win, mode="nearest"), win / 4.0)
    return pel_y - np.maximum(need_s, need)


def _legs(J, ank_t, foot_R, R_pel, limbs: _Limbs) -> None:
    """Knees and ankles by two-bone IK from the hips onto the ankle targets (knees toward the foot
    and the pelvis forward), toes at the exact foot length."""
    off = limbs.off
    for k, (hj, kj, aj, tj) in enumerate(((1, 4, 7, 10), (2, 5, 8, 11))):
        ff3, vec = foot_R[k]
        pole = _norm(0.6 * ff3 + 0.4 * R_pel[:, :, 2] + np.array([0.0, 0.05, 0.0]))
        knee, ank = _two_bone(J[:, hj], ank_t[k], np.linalg.norm(off[kj]), np.linalg.norm(off[aj]), pole)
        J[:, kj] = knee
        J[:, aj] = ank
        J[:, tj] = ank + vec * (np.linalg.norm(off[tj]) / np.linalg.norm(limbs.foot_v[k]))


def _spine(J, R_pel, pose: _Posture, root: _RootPath, P, off) -> np.ndarray:
    """Spine, collars, neck and head (each link a share of the lean / twist); returns the upper
    chest frame the shoulders and arms hang from."""
    lean_f, lean_side, twist, roll = pose.lean_f, pose.lean_side, pose.twist, pose.roll
    R_s1 = pose.frame(0.55 * lean_f, 0.5 * lean_side + 0.3 * roll, 0.3 * twist)
    R_s2 = pose.frame(0.8 * lean_f, 0.8 * lean_side, -0.3 * twist)
    R_s3 = pose.frame(lean_f, lean_side, -0.8 * twist + P.torso_yaw)
    J[:, 3] = J[:, 0] + _apply(R_pel, off[3])
    J[:, 6] = J[:, 3] + _apply(R_s1, off[6])
    J[:, 9] = J[:, 6] + _apply(R_s2, off[9])
    J[:, 12] = J[:, 9] + _apply(R_s3, off[12])
    J[:, 13] = J[:, 9] + _apply(R_s3, off[13])
    J[:, 14] = J[:, 9] + _apply(R_s3, off[14])
    look = _smooth(root.yr, 4.0) * 0.25  # look a little into turns
    R_nk = pose.frame(0.2 * lean_f + np.deg2rad(P.head_pitch), 0.1 * lean_side, look)
    J[:, 15] = J[:, 12] + _apply(R_nk, off[15])
    J[:, 16] = J[:, 13] + _apply(R_s3, off[16])
    J[:, 17] = J[:, 14] + _apply(R_s3, off[17])
    return R_s3


def _styled_arm(style, side, J, sj, R_pel, R_s3, times, P, limbs: _Limbs):
    """Upper-arm and forearm directions of an arm held in ``style``, or ``None`` where the style
    leaves that arm swinging."""
    tl, tu, tf = R_s3[:, :, 0], R_s3[:, :, 1], R_s3[:, :, 2]
    lat_v = side * tl
    if style in ("wave_r", "wave_l") and ((style == "wave_r") == (side < 0)):
        osc = np.sin(2 * np.pi * P.wave_hz * times)
        return _norm(lat_v * 0.75 + tu * 0.55 + tf * 0.15), _norm(tu + lat_v * 0.45 * osc[:, None] + tf * 0.1)
    if style == "arms_up":
        return _norm(tu + lat_v * 0.25 + tf * 0.05), _norm(tu + lat_v * 0.1)
    if style == "arms_out":
        return _norm(lat_v + tu * 0.05), _norm(lat_v + tf * 0.05)
    if style == "hands_hips":
        S = J[:, sj]
        tgt = J[:, 0] + _apply(R_pel, np.array([side * 0.17, 0.06, -0.01]))
        e, w = _two_bone(S, tgt, limbs.upper_arm, limbs.forearm, _norm(lat_v * 1.0 - tf * 0.6))
        return _norm(e - S), _norm(w - e)
    return None


def _arms(J, prog: Program, R_pel, R_s3, gait: _Gait, times, jump, limbs: _Limbs) -> None:
    """Arms swinging against the legs (a jump's arm profile added), blended over 0.8 s into the
    program's style where it has one."""
    P, T, off = prog.params, len(times), limbs.off
    tl, tu = R_s3[:, :, 0], R_s3[:, :, 1]
    th_landL = 2 * gait.th_swing_mid
    run_g, s_eff = gait.run_g, gait.s_eff
    arm_amp = np.deg2rad(P.arm_swing) * gait.act * (0.35 + 0.65 * np.clip(s_eff / 1.4, 0, 1.6)) * (1 + 0.3 * run_g)
    elbow0 = np.deg2rad(P.elbow + 55.0 * run_g + 8.0 * np.clip(s_eff, 0, 2))
    for side, sj, ej, wj in ((1.0, 16, 18, 20), (-1.0, 17, 19, 21)):
        sgn = -1.0 if side > 0 else 1.0  # left arm backmost when the left leg is forward
        phi = sgn * arm_amp * np.cos(gait.theta - th_landL) + np.deg2rad(4.0)
        if jump is not None:
            phi = phi + jump["arms"](times)
        abd = np.deg2rad(P.abduct + 6.0 * run_g) * np.ones(T)
        d_hang = _norm(-tu * np.cos(abd)[..., None] + side * tl * np.sin(abd)[..., None])
        axis = -tl  # rotating about the body's right axis swings the arm forward
        u_dir = _rot_about(d_hang, axis, phi)
        f_dir = _rot_about(d_hang, axis, phi + elbow0)
        styled = _styled_arm(prog.style, side, J, sj, R_pel, R_s3, times, P, limbs) if prog.style != "none" else None
        if styled is not None:
            w_style = np.clip(times / 0.8, 0, 1)[:, None]
            u_dir = _norm((1 - w_style) * u_dir + w_style * styled[0])
            f_dir = _norm((1 - w_style) * f_dir + w_style * styled[1])
        J[:, ej] = J[:, sj] + np.linalg.norm(off[ej]) * u_dir
        J[:, wj] = J[:, ej] + np.linalg.norm(off[wj]) * f_dir


def synthesize(prog: Program, rng, offsets: np.ndarray | None = None, preroll: float = 1.5):
    """Build joints (T,22,3) for a program: root path, footsteps, gait phase, pelvis, legs, spine
    and arms.  Returns (joints, info dict)."""
    if prog.params is None:
        raise ValueError("the program has no body params (make_program draws them)")
    limbs = _Limbs.from_offsets(rest_offsets() if offsets is None else np.asarray(offsets, np.float64))
    P = prog.params
    root = _root_path(prog, rng, preroll)
    T, times = len(root.xz), root.times
    jump = None if prog.jump is None else dict(prog.jump)
    swings, init = plan_steps(root.xz, root.psi, root.speed, root.yr, limbs.hip_w * P.stance_w, rng,
                               P.toe_fwd, P.step_jitter, jump)
    tracks = _foot_tracks(T, swings, init, P, root.speed)
    gait = _gait(swings, root)
    pose = _posture(prog, limbs, root, gait, jump)
    R_pel = pose.frame(0.3 * pose.lean_f, -pose.roll + 0.3 * pose.lean_side, pose.twist)
    hips0 = (_apply(R_pel, limbs.off[1]), _apply(R_pel, limbs.off[2]))
    ank_t, foot_R = _foot_targets(tracks, limbs)
    pel_y = _reach_lowered(pose.pel_y, pose.pel_xz, hips0, ank_t, tracks, limbs, P)
    J = np.zeros((T, 22, 3))
    J[:, 0] = np.stack([pose.pel_xz[:, 0], pel_y, pose.pel_xz[:, 1]], -1)
    J[:, 1] = J[:, 0] + hips0[0]
    J[:, 2] = J[:, 0] + hips0[1]
    _legs(J, ank_t, foot_R, R_pel, limbs)
    R_s3 = _spine(J, R_pel, pose, root, P, limbs.off)
    _arms(J, prog, R_pel, R_s3, gait, times, jump, limbs)
    # crop the pre-roll and move the start to the canonical pose
    n_pre = root.n_pre
    J = J[n_pre:]
    info = {"speed": root.speed[n_pre:], "yaw": root.psi[n_pre:] - root.psi[n_pre], "swings": swings, "n_pre": n_pre}
    J = _to_start_frame(J, root.xz[n_pre], root.psi[n_pre])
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
    """The project's canonicalisation (the same convention as the features), float32."""
    return np.asarray(rep.canonicalize_joints(J), dtype=np.float32)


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


@dataclass
class BodyParams:
    """Body style of one motion (drawn by :func:`body_params`); angles in degrees unless named."""
    clear: float  # swing-toe clearance scale (m)
    pitch_off: float  # toe-off foot pitch (rad)
    heel_rise: float  # share of a stance spent rolling over the toe before lift-off
    stance_w: float  # foothold half-width as a share of the half hip width
    step_jitter: float  # foothold noise (m, standard deviation)
    bob: float  # walking pelvis bob amplitude (m)
    bob_run: float  # running pelvis bob amplitude (m)
    sway: float  # pelvis side sway (m)
    knee_soft: float  # standing hip height as a share of the straight-leg height
    crouch_run: float  # pelvis drop when running (m)
    lean: float  # forward trunk lean
    twist: float  # pelvis twist amplitude
    roll: float  # pelvis roll amplitude
    arm_swing: float  # arm swing amplitude
    elbow: float  # elbow bend
    abduct: float  # arm abduction
    head_pitch: float
    smooth: float  # Gaussian sigma (frames) of the program's controls (0: sharp, e.g. a jump)
    wave_hz: float  # waving frequency (Hz)
    shift_period: float  # weight-shift period while standing (s)
    shift_phase: float  # (rad)
    toe_fwd: float = 0.07  # toe ahead of the root's side offset in a foothold (m)
    lower_win: int = 15  # frames a pelvis lowering for reach is spread over
    torso_yaw: float = 0.0  # constant upper-trunk yaw (rad)


def body_params(rng) -> BodyParams:
    """A random body style (the draws in this order are part of the generated data set)."""
    return BodyParams(
        clear=rng.uniform(0.06, 0.11), pitch_off=np.deg2rad(rng.uniform(45, 60)), heel_rise=rng.uniform(0.4, 0.55),
        stance_w=rng.uniform(0.7, 1.0), step_jitter=rng.uniform(0.0, 0.012),
        bob=rng.uniform(0.006, 0.011), bob_run=rng.uniform(0.045, 0.06),
        sway=rng.uniform(0.012, 0.028), knee_soft=rng.uniform(0.95, 0.97),
        crouch_run=rng.uniform(0.02, 0.05), lean=rng.uniform(0.0, 3.0),
        twist=rng.uniform(3.0, 7.0), roll=rng.uniform(2.0, 4.5),
        arm_swing=rng.uniform(19.0, 31.0), elbow=rng.uniform(10.0, 25.0),
        abduct=rng.uniform(5.0, 12.0), head_pitch=rng.uniform(-6.0, 6.0),
        smooth=rng.uniform(4.0, 7.0), wave_hz=rng.uniform(1.2, 2.0),
        shift_period=rng.uniform(2.0, 4.0), shift_phase=rng.uniform(0, 2 * np.pi),
    )


@dataclass
class _Draw:
    """The random source of one program: the generator, the turn side (+1 = left) and the body."""
    rng: np.random.Generator
    side: float
    body: BodyParams

    def U(self, lo, hi):
        return self.rng.uniform(lo, hi)

    def speed(self, cat):
        return self.rng.uniform(*SPEEDS[cat])

    def walk_cat(self):
        return ["slow", "normal", "normal", "fast"][int(self.rng.integers(4))]

    def walk_or_jog(self, p_walk):
        return self.walk_cat() if self.rng.random() < p_walk else "jog"


def _gait_word(cat):
    return "walk" if cat != "jog" else "jog"


# Each builder draws one action's segments and caption descriptors; it returns a Program without
# body params (make_program adds them).
def _walk(d: _Draw, action):
    cat = d.walk_cat(); v = d.speed(cat); dur = d.U(3, 9)
    drift = d.U(-0.08, 0.08)
    return Program(action, [Segment(dur, v, 0, drift)], [("walk", {"speed": cat})])


def _jog_run(d: _Draw, action):
    v = d.speed(action); dur = d.U(2.5, 7)
    return Program(action, [Segment(dur, v, 0, d.U(-0.06, 0.06))], [(action, {"speed": action})])


def _walk_backward(d: _Draw, action):
    v = d.speed("back"); dur = d.U(3, 8)
    return Program(action, [Segment(dur, -v, 0, d.U(-0.05, 0.05))],
                   [("backward", {"speed": "slow" if v < 0.7 else "normal"})])


def _sidestep(d: _Draw, action):
    v = d.speed("side"); dur = d.U(2.5, 6)
    return Program(action, [Segment(dur, 0, d.side * v, 0)], [("sidestep", {"side": d.side})])


def _turn_in_place(d: _Draw, action):
    ang = float(d.rng.choice([np.pi / 2, np.pi / 2, np.pi, np.pi, 2 * np.pi, d.U(0.5, 2.8)]))
    rate = d.U(1.2, 2.2)
    pre = d.U(0.3, 1.0)
    segs = [Segment(pre), Segment(ang / rate, 0, 0, d.side * rate), Segment(d.U(0.8, 2.0))]
    return Program(action, segs, [("turn_place", {"side": d.side, "angle": ang})])


def _arc_circle(d: _Draw, action):
    cat = d.walk_or_jog(0.8)
    v = d.speed(cat)
    if action == "circle":
        radius = d.U(1.2, 3.5) if cat != "jog" else d.U(2.5, 4.0)
        rate = v / radius
        dur = min(10.0, 2 * np.pi / rate * d.U(0.9, 1.1))
    else:
        rate = d.U(0.25, 0.9)
        dur = d.U(3, 8)
    return Program(action, [Segment(dur, v, 0, d.side * rate)], [(action, {"speed": cat, "side": d.side})])


def _s_curve(d: _Draw, action):
    side = d.side
    cat = d.walk_cat(); v = d.speed(cat); rate = d.U(0.4, 0.9); dur = d.U(1.6, 3.0)
    segs = [Segment(dur, v, 0, side * rate), Segment(dur, v, 0, -side * rate)]
    if d.rng.random() < 0.4:
        segs.append(Segment(dur, v, 0, side * rate))
    return Program(action, segs, [("s_curve", {"speed": cat, "side": side})])


def _zigzag(d: _Draw, action):
    cat = d.walk_cat(); v = d.speed(cat); n = int(d.rng.integers(3, 6)); leg = d.U(1.0, 2.0)
    turn = d.U(0.8, 1.4)
    segs = []
    sgn = d.side
    for i in range(n):
        segs.append(Segment(leg, v, 0, 0))
        segs.append(Segment(0.5, v * 0.8, 0, sgn * turn / 0.5 * (1 if i == 0 else 2)))
        sgn = -sgn
    segs.append(Segment(leg, v, 0, 0))
    d.body.smooth = 3.0
    return Program(action, segs, [("zigzag", {"speed": cat})])


def _start(d: _Draw, action):
    cat = d.walk_or_jog(0.85); v = d.speed(cat)
    segs = [Segment(d.U(0.8, 2.0)), Segment(d.U(2.5, 6.0), v, 0, d.U(-0.05, 0.05))]
    return Program(action, segs, [("stand", {}), (_gait_word(cat), {"speed": cat})])


def _stop(d: _Draw, action):
    cat = d.walk_or_jog(0.85); v = d.speed(cat)
    segs = [Segment(d.U(2.0, 5.0), v, 0, d.U(-0.05, 0.05)), Segment(d.U(1.2, 2.5))]
    return Program(action, segs, [(_gait_word(cat), {"speed": cat}), ("stop", {})])


def _stop_and_go(d: _Draw, action):
    cat = d.walk_cat(); v = d.speed(cat)
    segs = [Segment(d.U(1.5, 3.0), v), Segment(d.U(0.8, 1.8)), Segment(d.U(1.5, 3.0), d.speed(cat))]
    return Program(action, segs, [("walk", {"speed": cat}), ("stop", {}), ("walk_again", {})])


def _walk_turn(d: _Draw, action):
    cat = d.walk_or_jog(0.85); v = d.speed(cat)
    ang = d.U(0.5, np.pi)
    rate = d.U(0.8, 1.6)
    segs = [Segment(d.U(1.5, 3.5), v), Segment(ang / rate, v * d.U(0.6, 0.9), 0, d.side * rate),
            Segment(d.U(1.0, 3.0), v)]
    return Program(action, segs, [(_gait_word(cat), {"speed": cat}), ("turn", {"side": d.side, "angle": ang})])


def _run_turn(d: _Draw, action):
    v = d.speed("run" if d.rng.random() < 0.5 else "jog")
    cat = _speed_word(v)
    ang = d.U(0.6, 2.0); rate = d.U(0.6, 1.1)
    segs = [Segment(d.U(1.2, 2.5), v), Segment(ang / rate, v * 0.85, 0, d.side * rate), Segment(d.U(0.8, 2.0), v)]
    return Program(action, segs, [(cat, {"speed": cat}), ("turn", {"side": d.side, "angle": ang})])


def _goto(d: _Draw, action):
    """Turn toward an arbitrary direction (in place or on the way), then walk there (<= 10 m)."""
    cat = d.walk_cat(); v = d.speed(cat)
    ang = d.U(-np.pi, np.pi)
    side = 1.0 if ang > 0 else -1.0
    a = abs(ang)
    if d.rng.random() < 0.5 and a > 0.6:
        rate = d.U(1.3, 2.2)
        segs = [Segment(d.U(0.2, 0.8)), Segment(a / rate, 0, 0, side * rate)]
        dist = d.U(1.5, 8.5)
        segs.append(Segment(dist / v, v))
        if d.rng.random() < 0.4:
            segs.append(Segment(d.U(0.8, 1.5)))
        desc = [("turn_place", {"side": side, "angle": a}), ("walk", {"speed": cat})]
        if len(segs) == 4:
            desc.append(("stop", {}))
        return Program(action, segs, desc)
    rate = d.U(0.6, 1.4)
    dist = d.U(1.5, 8.0)
    segs = [Segment(d.U(0.3, 1.0), v * 0.8), Segment(a / rate, v * d.U(0.6, 0.9), 0, side * rate),
            Segment(dist / v, v)]
    return Program(action, segs, [("walk", {"speed": cat}), ("turn", {"side": side, "angle": a})])


def _walk_style(d: _Draw, action):
    style = ["wave_r", "wave_l", "arms_up", "hands_hips", "arms_out"][int(d.rng.integers(5))]
    cat = ["slow", "normal", "normal"][int(d.rng.integers(3))]
    v = d.speed(cat)
    dur = d.U(3, 7)
    if d.rng.random() < 0.2:
        cat = "none"
        segs = [Segment(dur)]
    else:
        segs = [Segment(dur, v, 0, d.U(-0.3, 0.3))]
    return Program(action, segs, [("style", {"style": style, "speed": cat})], style=style)


def _jump_pelvis_dy(t, t_c, t0, t1, depth, h):
    """Pelvis height change of a standing jump: crouch, flight parabola, landing dip (m)."""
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


def _jump_lean(t, t_c, t1):
    """Extra forward lean (rad) from the crouch to after the landing."""
    y = np.zeros_like(t)
    m = (t >= t_c) & (t < t1 + 0.8)
    u = (t[m] - t_c) / (t1 + 0.8 - t_c)
    y[m] = np.deg2rad(25) * np.sin(np.pi * u)
    return y


def _jump_arms(t, t_c, t0, t1):
    """Arm swing (rad): back in the crouch, thrown forward at take-off, settling after."""
    y = np.zeros_like(t)
    m = (t >= t_c) & (t < t0)
    u = (t[m] - t_c) / (t0 - t_c)
    y[m] = -np.deg2rad(45) * np.sin(np.pi * 0.5 * u / 0.8) * (u < 0.8) + (u >= 0.8) * np.deg2rad(-45 + 600 * (u - 0.8))
    m = (t >= t0) & (t < t1 + 0.6)
    u = (t[m] - t0) / (t1 + 0.6 - t0)
    y[m] = np.deg2rad(75) * (1 - u) ** 2
    return _smooth(y, 1.0)


def _jump(d: _Draw, action):
    dist = d.U(0.4, 1.3)
    t_c = d.U(0.8, 1.6)  # crouch start
    t0 = t_c + d.U(0.35, 0.55)  # take-off
    tf = d.U(0.3, 0.45)
    t1 = t0 + tf
    depth = d.U(0.12, 0.22)
    h = 9.81 * tf * tf / 8.0 + 0.05
    total = t1 + d.U(1.2, 2.5)
    jump = {"takeoff": t0, "land": t1,
            "pelvis_dy": functools.partial(_jump_pelvis_dy, t_c=t_c, t0=t0, t1=t1, depth=depth, h=h),
            "lean": functools.partial(_jump_lean, t_c=t_c, t1=t1),
            "arms": functools.partial(_jump_arms, t_c=t_c, t0=t0, t1=t1)}
    segs = [Segment(t0), Segment(tf, dist / tf), Segment(total - t1)]
    d.body.smooth = 0.0
    return Program(action, segs, [("jump", {"dist": dist})], jump=jump)


def _stand(d: _Draw, action):
    segs = [Segment(d.U(2.5, 7))]
    return Program(action, segs, [("stand_shift", {})], stand_sway=d.U(0.02, 0.05))


PROGRAM_BUILDERS = {
    "walk": _walk, "jog": _jog_run, "run": _jog_run, "walk_backward": _walk_backward, "sidestep": _sidestep,
    "turn_in_place": _turn_in_place, "arc": _arc_circle, "circle": _arc_circle, "s_curve": _s_curve,
    "zigzag": _zigzag, "start": _start, "stop": _stop, "stop_and_go": _stop_and_go, "walk_turn": _walk_turn,
    "goto": _goto, "walk_style": _walk_style, "jump": _jump, "stand": _stand, "run_turn": _run_turn,
}


def _fit_length(segs) -> None:
    """Scale the segments to at most 10 s in all, or extend the last one to just over 2 s."""
    total = sum(s.dur for s in segs)
    if total > 10.0:
        k = 10.0 / total
        for s in segs:
            s.dur *= k
    elif total < 2.0:
        segs.append(Segment(2.0 - total + 0.1, segs[-1].fwd, segs[-1].lat, segs[-1].yaw_rate))


def make_program(rng, action: str | None = None) -> Program:
    """A random program (root-path segments + caption descriptors) for one motion."""
    if action is None:
        names = list(ACTION_WEIGHTS)
        w = np.array([ACTION_WEIGHTS[n] for n in names], float)
        action = names[int(rng.choice(len(names), p=w / w.sum()))]
    if action not in PROGRAM_BUILDERS:
        raise ValueError(f"unknown action {action!r}")
    body = body_params(rng)
    side = 1.0 if rng.random() < 0.5 else -1.0  # +1 = left
    prog = PROGRAM_BUILDERS[action](_Draw(rng, side, body), action)
    _fit_length(prog.segments)
    prog.params = body
    return prog


# ---------------------------------------------------------------------------------- one motion
def motion_seed(seed: int, index: int) -> np.random.Generator:
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


def generate_motion(seed: int, index: int, offsets=None, action: str | None = None, phrasing: str = "v1"):
    """Deterministic motion ``index`` of the set ``seed``: (joints (T,22,3), captions[3], meta).
    ``phrasing``: the caption templates (``captions.make_captions``); the joints do not depend on it."""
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
    texts = cap.make_captions(prog.desc, rng, n=3, phrasing=phrasing)
    return joints, texts, meta


# each joint's mirror image (left <-> right) in the HumanML3D 22-joint order
MIRROR_JOINTS = np.array([0, 2, 1, 3, 5, 4, 6, 8, 7, 9, 11, 10, 12, 14, 13, 15, 17, 16, 19, 18, 21, 20])


def mirror_joints(joints) -> np.ndarray:
    """The motion reflected in the plane x = 0 (the sagittal plane of the canonical start, facing
    +z) with the left and right joints swapped: a left sidestep becomes a right one, a left turn a
    right turn, a left-hand wave a right-hand one (as HumanML3D's mirrored copies)."""
    j = np.array(joints, copy=True)[:, MIRROR_JOINTS]
    j[..., 0] = -j[..., 0]
    return j


def mirror_meta(meta: dict) -> dict:
    """The metadata of the mirrored motion (turn and lateral end negated; the style's hand swapped)."""
    m = dict(meta)
    m["turn_deg"] = -m["turn_deg"]
    m["end_x"] = -m["end_x"]
    m["style"] = {"wave_l": "wave_r", "wave_r": "wave_l"}.get(m["style"], m["style"])
    return m


# ------------------------------------------------------------------------------------- writer
def _features(joints):
    return np.asarray(rep.joints_to_features(joints, absolute=True), dtype=np.float32)


def _write_one(out, name, joints, texts):
    from gmd_ros.data import captions as cap
    np.save(os.path.join(out, "new_joints", name + ".npy"), joints)
    np.save(os.path.join(out, "new_joint_vecs", name + ".npy"), _features(joints))
    with open(os.path.join(out, "texts", name + ".txt"), "w") as fh:
        for t in texts:
            fh.write(cap.humanml3d_line(t) + "\n")


def _work(args):
    """Write motion ``index`` (and with ``mirror`` its mirror image ``M<name>``); their metadata."""
    seed, index, out, mirror, phrasing = args
    from gmd_ros.data import captions as cap
    name = f"{index:06d}"
    joints, texts, meta = generate_motion(seed, index, phrasing=phrasing)
    _write_one(out, name, joints, texts)
    meta["name"] = name
    metas = [meta]
    if mirror:
        _write_one(out, "M" + name, mirror_joints(joints), [cap.mirror_caption(t) for t in texts])
        metas.append(dict(mirror_meta(meta), name="M" + name))
    return metas


def split_names(names, seed, frac=(0.85, 0.05, 0.10)):
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 7]))
    perm = rng.permutation(len(names))
    n_tr = int(round(frac[0] * len(names)))
    n_va = int(round(frac[1] * len(names)))
    idx = {"train": perm[:n_tr], "val": perm[n_tr:n_tr + n_va], "test": perm[n_tr + n_va:]}
    return {k: sorted(names[i] for i in v) for k, v in idx.items()}


def write_dataset(out: str, num: int, seed: int = 0, workers: int = 2, progress: bool = True,
                  stats_max: int = 4000, mirror: bool = False, phrasing: str = "v1",
                  stats_from: str | None = None) -> dict:
    """Generate ``num`` motions into the HumanML3D layout at ``out``; returns summary stats.

    ``mirror``: also each motion's mirror image (``M<name>``, left/right joints swapped and the
    captions' left/right words swapped, :func:`mirror_joints`), in its original's split.
    ``phrasing``: the caption templates (``captions.make_captions``).  ``stats_from``: a model
    file whose mean/std become the set's ``Mean.npy``/``Std.npy`` (a set to fine-tune that model
    on), instead of the statistics of the training split."""
    for d in ("new_joints", "new_joint_vecs", "texts"):
        os.makedirs(os.path.join(out, d), exist_ok=True)
    jobs = [(seed, i, out, mirror, phrasing) for i in range(num)]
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
                metas.extend(m)
                if bar is not None:
                    bar.update(1)
    else:
        for j in jobs:
            metas.extend(_work(j))
            if bar is not None:
                bar.update(1)
    if bar is not None:
        bar.close()
    with open(os.path.join(out, "variant.txt"), "w") as fh:
        fh.write("absolute\n")
    names = [m["name"] for m in metas if not m["name"].startswith("M")]
    splits = split_names(names, seed)
    if mirror:
        splits = {k: sorted(v + ["M" + n for n in v]) for k, v in splits.items()}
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
    if stats_from:
        from gmd_ros.models.checkpoint import load_model
        src = load_model(stats_from)
        mean, std = src.mean.numpy(), src.std.numpy()
    else:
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


def recaption(src: str, out: str, seed: int = 0, phrasing: str = "v3") -> int:
    """A set at ``out`` with ``src``'s motions (its motion folders linked, its splits, statistics and
    metadata copied) and new captions in ``phrasing``: three per motion from its program's
    descriptors (motion ``index`` of set ``seed``, drawn with their own generator), and the mirrored
    captions for its mirror image.  Returns the number of motions captioned."""
    import shutil
    from gmd_ros.data import captions as cap
    if os.path.abspath(src) == os.path.abspath(out):
        raise ValueError("recaption writes a new set: --out must differ from the source set")
    os.makedirs(os.path.join(out, "texts"), exist_ok=True)
    for d in ("new_joints", "new_joint_vecs"):
        link = os.path.join(out, d)
        if not os.path.lexists(link):
            os.symlink(os.path.relpath(os.path.join(src, d), out), link)
    for f in ("Mean.npy", "Std.npy", "train.txt", "val.txt", "test.txt", "meta.csv", "variant.txt"):
        shutil.copyfile(os.path.join(src, f), os.path.join(out, f))
    with open(os.path.join(src, "meta.csv"), newline="") as fh:
        names = [row["name"] for row in csv.DictReader(fh)]
    for name in names:
        if name.startswith("M"):
            continue
        index = int(name)
        desc = make_program(motion_seed(seed, index)).desc
        rng = np.random.default_rng(np.random.SeedSequence([int(seed), index, 23]))
        texts = cap.make_captions(desc, rng, n=3, phrasing=phrasing)
        variants = {name: texts}
        if "M" + name in names:
            variants["M" + name] = [cap.mirror_caption(t) for t in texts]
        for n, ts in variants.items():
            with open(os.path.join(out, "texts", n + ".txt"), "w") as fh:
                for t in ts:
                    fh.write(cap.humanml3d_line(t) + "\n")
    return len(names)


def main(argv=None):
    ap = argparse.ArgumentParser(description="Generate procedural locomotion in the HumanML3D layout.")
    ap.add_argument("--out", default="data/synth")
    ap.add_argument("--num", type=int, default=20000)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--mirror", action="store_true", help="also write each motion's mirror image (M<name>)")
    ap.add_argument("--phrasing", default="v1", choices=["v1", "v2", "v3"], help="caption templates (captions.py)")
    ap.add_argument("--stats-from", help="model file whose mean/std the set takes (to fine-tune it)")
    ap.add_argument("--recaption", metavar="SRC", help="instead: the set SRC's motions with new captions "
                    "(--phrasing) into --out (its motion folders linked)")
    a = ap.parse_args(argv)
    if a.recaption:
        t0 = time.time()
        n = recaption(a.recaption, a.out, a.seed, a.phrasing)
        print(f"captioned {n} motions of {a.recaption} into {a.out} ({a.phrasing}) in {time.time() - t0:.1f} s")
        return
    res = write_dataset(a.out, a.num, a.seed, a.workers, progress=not a.no_progress, mirror=a.mirror,
                        phrasing=a.phrasing, stats_from=a.stats_from)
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
