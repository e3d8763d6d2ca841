"""Retarget a planned 22-joint motion onto a humanoid robot URDF (per-frame differential IK, mink).

``retarget(joints, robot)`` takes the planner's ``(T, 22, 3)`` joints (map frame, z up, metres,
floor at z = 0) and a robot config (:mod:`gmd_ros.robots.config`) and returns a
:class:`JointTrajectory`: the robot's joint names, positions and velocities per frame and the
floating-base path.

Method (one QP per IK step, mink + daqp, warm-started from the previous frame):

- **Targets.**  The human motion is scaled (see ``config``): heights by ``scale.legs``, ground
  positions by ``path_scale`` about the first pelvis position, the upper body about the pelvis by
  ``scale.torso``, the arms about the shoulders by ``scale.arms``.  Each keypoint is a position
  task on a robot point.  The pelvis is held upright facing ``yaw`` (the planner's root yaw, or
  the smoothed hip + shoulder lines); the chest's frame comes from the shoulder line and the
  pelvis->neck direction (the model's short spine bones point anywhere).
- **Feet.**  Each foot is a full pose task on the foot link: the robot's toe sole point on the
  plan's toe (its height measured from the toe's stance height), yaw held at the body's mean yaw
  over each stance and interpolated between stances (the plan's own foot directions are noisy),
  and kept within the yaw the hips can twist the foot against the pelvis (:func:`foot_yaw_reach`):
  where the body turns further on a standing foot, the foot pivots about its toe with the body;
  pitch from the plan's ankle->toe pitch against its stance median (the heel-off roll; never
  toe-up while standing).  The foot is raised where its heel sole point would go below the floor,
  and the feet are moved apart sideways where they would cross or touch (:func:`separate_feet`).
  A toe that stands still in the plan (< 1 cm per frame, < 5 cm high) is a stance: its target
  does not move and its weights are ``STANCE_WEIGHT`` times the config's, so the robot foot stays
  put; a swinging foot's are ``SWING_WEIGHT`` times (it leads the leg, not the body).
- **Limits.**  Joint position limits (``mink.ConfigurationLimit``), velocity limits
  (``mink.VelocityLimit``, ``velocity_scale`` times the URDF's), the floor under the sole
  points (:class:`FloorLimit`), for a standing foot, its toe held within 4 mm of where the
  stance began (:class:`StanceLimit`) and the pelvis within ``MAX_PELVIS_TILT`` of upright
  (:class:`TiltLimit`) and the feet apart sideways (:class:`FootGapLimit`; these three dropped,
  the gap first, only for a step whose QP they make infeasible, counted in
  ``JointTrajectory.relaxed_steps``) are hard constraints of every QP; ``steps_per_frame`` IK
  steps of ``1 / (fps * steps)`` seconds each keep the per-frame motion within the velocity
  limits.  A small posture task (towards the zero pose) and damping keep the redundant joints calm.
- **Start.**  The first frame is solved from the zero pose (knees within ``ik_limits``) standing
  at the plan's first pelvis position, facing ``yaw[0]``, without velocity limits.
- **Implausible input.**  Where the plan jumps (a joint faster than ``JUMP_SPEED``, counted in
  ``JointTrajectory.input_jumps``), the foot targets glide over the jump at ``MAX_FOOT_SPEED``,
  the velocity limits keep the robot's joints at a possible speed and the pelvis stays upright.
- **Tasks.**  The keypoints with an orientation target (pelvis, chest) are ``mink.FrameTask``s;
  the position-only keypoints are one :class:`SitePositions` task.
"""
from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Union

import mink
import mujoco
import numpy as np
from scipy.ndimage import gaussian_filter1d, maximum_filter1d
from scipy.spatial.transform import Rotation

from gmd_ros.motion.skeleton import JOINT_NAMES, NUM_JOINTS, check_array
from gmd_ros.robots.config import RobotConfig, load_robot_config
from gmd_ros.robots.model import ContactGeometry, RobotModel, contact_geometry, floor_candidates
from gmd_ros.types import FPS

J = {n: i for i, n in enumerate(JOINT_NAMES)}
UPPER_BODY = ["spine1", "spine2", "spine3", "neck", "head", "left_collar", "right_collar",
              "left_shoulder", "right_shoulder"]
ARMS = {"left_elbow": "left_shoulder", "left_wrist": "left_shoulder",
        "right_elbow": "right_shoulder", "right_wrist": "right_shoulder"}
FEET = {"left": ("left_ankle", "left_foot"), "right": ("right_ankle", "right_foot")}
STANCE_HEIGHT = 0.05  # m: a toe below this ...
STANCE_STEP = 0.01  # m per frame: ... that moves less than this stands on the floor
PITCH_SMOOTHING = 1.5  # frames (Gaussian sigma) on the plan's foot pitch
MAX_FOOT_PITCH = 0.6  # rad: the foot's roll against flat, at most
STANCE_HEEL_LIFT = 0.03  # m: a standing foot's heel rises at most this far
FOOT_GAP = 0.02  # m: the feet's collision geometries stay this far apart sideways (no crossed legs)
SEPARATION_SMOOTHING = 3  # frames over which a sideways correction of the feet is spread
SWING_WEIGHT = 0.2  # ... and this many times the config's while it swings (a swing foot the legs cannot
# reach would otherwise pull the pelvis after it and back at landing: jitter, ZMP far outside the feet)
STANCE_WEIGHT = 10.0  # the foot tasks' weights are this many times higher while the foot stands
MAX_FOOT_SPEED = 10.0  # m/s: a foot target moves at most this fast (a planner jump is glided over)
JUMP_SPEED = 13.0  # m/s: a planned joint faster than this between two frames is a jump in the input (the
# fastest joint of the 20 bench plans, jitter of the model's output included, moves 12.6 m/s)
FOOT_YAW_MARGIN = 0.15  # rad: a foot's yaw target stays this far inside the range its hip can twist it
MAX_PELVIS_TILT = 0.3  # rad: the pelvis's z axis stays this close to the vertical
INIT_STEPS = 60  # IK steps for the first frame (no velocity limit: the robot starts there)
LM_DAMPING = 1.0  # mink task damping (Levenberg-Marquardt)
SOLVER_DAMPING = 1e-3  # QP damping of the joint velocities


class Cancelled(RuntimeError):
    """The retargeting was stopped by its ``should_cancel`` callback."""


@dataclass
class JointTrajectory:
    """A robot's joint trajectory and base path, one row per frame (``fps``)."""

    robot: str
    joint_names: list[str]
    fps: int
    positions: np.ndarray  # (T, n) rad / m
    velocities: np.ndarray  # (T, n) rad/s / m/s (central differences)
    base_position: np.ndarray  # (T, 3) map frame
    base_orientation: np.ndarray  # (T, 4) quaternion w, x, y, z (map frame)
    lower: np.ndarray  # (n,) URDF limits
    upper: np.ndarray
    velocity_limit: np.ndarray
    keypoint_names: list[str] = field(default_factory=list)
    keypoint_targets: np.ndarray = None  # (T, K, 3) scaled human keypoints
    keypoint_positions: np.ndarray = None  # (T, K, 3) where the robot put them
    stance: np.ndarray = None  # (T, 2) bool: left, right toe stands in the plan
    soles: np.ndarray = None  # (T, 2, 2, 3): [left, right] x [toe, heel] robot sole points
    foot_lowest: np.ndarray = None  # (T, 2): height of the lowest contact geometry of each foot (m)
    seconds: float = 0.0  # retargeting time (wall clock)
    cpu_seconds: float = 0.0  # retargeting time (this process's CPU time: less sensitive to load)
    relaxed_steps: int = 0  # IK steps whose QP was infeasible with the stance, tilt and gap limits and ran without them
    input_jumps: int = 0  # frames at which the plan's joints jump (:func:`input_jumps`)

    @property
    def times(self) -> np.ndarray:
        return np.arange(self.positions.shape[0]) / float(self.fps)


# ----------------------------------------------------------------------------- targets


def scale_motion(joints: np.ndarray, cfg: RobotConfig) -> np.ndarray:
    """The human joints scaled to the robot (module doc); ``(T, 22, 3)`` map frame."""
    out = joints.copy()
    origin = joints[0, J["pelvis"], :2]
    out[..., :2] = origin + cfg.path_scale * (joints[..., :2] - origin)
    out[..., 2] = cfg.scale_legs * joints[..., 2]
    pelvis, pelvis_s = joints[:, J["pelvis"]], out[:, J["pelvis"]]
    for n in UPPER_BODY:
        out[:, J[n]] = pelvis_s + cfg.scale_torso * (joints[:, J[n]] - pelvis)
    for n, s in ARMS.items():
        out[:, J[n]] = out[:, J[s]] + cfg.scale_arms * (joints[:, J[n]] - joints[:, J[s]])
    return out


def stance_mask(joints: np.ndarray) -> np.ndarray:
    """``(T, 2)`` bool: the left / right toe stands on the floor (low and still)."""
    toe = joints[:, [J["left_foot"], J["right_foot"]]]
    step = np.linalg.norm(np.gradient(toe[..., :2], axis=0), axis=-1)
    return (toe[..., 2] < STANCE_HEIGHT) & (step < STANCE_STEP)


def _frame(left: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(T, 3, 3) rotations (columns x fwd, y left, z up) from a left and an up vector."""
    z = up / np.linalg.norm(up, axis=-1, keepdims=True)
    y = left - (left * z).sum(-1, keepdims=True) * z
    y /= np.linalg.norm(y, axis=-1, keepdims=True)
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def facing_yaw(joints: np.ndarray, sigma: float = 3.0) -> np.ndarray:
    """(T,) facing yaw of the body from its hip and shoulder lines, unwrapped and smoothed over
    ``sigma`` frames (the model's hips and shoulders twist from frame to frame)."""
    left = (joints[:, J["left_hip"]] - joints[:, J["right_hip"]]
            + joints[:, J["left_shoulder"]] - joints[:, J["right_shoulder"]])
    yaw = np.unwrap(np.arctan2(-left[:, 0], left[:, 1]))
    return gaussian_filter1d(yaw, sigma, mode="nearest") if len(yaw) > 1 else yaw


def body_frames(joints: np.ndarray, yaw: np.ndarray) -> dict[str, np.ndarray]:
    """Orientation targets (T, 3, 3): ``pelvis`` upright facing ``yaw``; ``spine3`` (the chest) from
    the shoulder line and the pelvis->neck direction (long vectors: the model's short spine bones
    point anywhere)."""
    z = np.zeros_like(yaw)
    pel = _rot_zy(yaw, z)
    j = joints
    chest = _frame(j[:, J["left_shoulder"]] - j[:, J["right_shoulder"]], j[:, J["neck"]] - j[:, J["pelvis"]])
    return {"pelvis": pel, "spine3": chest}


def _rot_zy(yaw: np.ndarray, pitch: np.ndarray) -> np.ndarray:
    cy, sy, cp, sp = np.cos(yaw), np.sin(yaw), np.cos(pitch), np.sin(pitch)
    z, o = np.zeros_like(yaw), np.ones_like(yaw)
    rz = np.stack([np.stack([cy, -sy, z], -1), np.stack([sy, cy, z], -1), np.stack([z, z, o], -1)], -2)
    ry = np.stack([np.stack([cp, z, sp], -1), np.stack([z, o, z], -1), np.stack([-sp, z, cp], -1)], -2)
    return rz @ ry


def foot_yaw(yaw: np.ndarray, stance: np.ndarray, reach=None) -> np.ndarray:
    """A foot's yaw: during each stance run the circular mean of the body's ``yaw`` over the run
    (a standing foot does not turn), in between linear from one stance's value to the next.
    ``reach = (lo, hi)`` (rad): the foot's yaw stays within ``[yaw + lo, yaw + hi]``, the range the
    legs can twist the foot against the pelvis; where the body turns further during a stance the
    foot pivots with it (about its toe, which the stance holds)."""
    d = np.diff(np.concatenate([[0], stance.astype(int), [0]]))
    runs = list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1)))
    if not runs:
        return yaw.copy()
    held = yaw.copy()
    for a, b in runs:
        mean = np.arctan2(np.sin(yaw[a:b]).mean(), np.cos(yaw[a:b]).mean())
        held[a:b] = yaw[a] + np.angle(np.exp(1j * (mean - yaw[a])))  # on yaw's unwrapped branch
    t = np.arange(len(yaw))
    out = np.interp(t, t[stance], held[stance])
    return out if reach is None else np.clip(out, yaw + reach[0], yaw + reach[1])


def foot_yaw_reach(model, base: str, link: str, margin: float = FOOT_YAW_MARGIN) -> tuple[float, float]:
    """``(lo, hi)`` (rad): how far the joints between ``base`` and the foot ``link`` can yaw the foot
    against the base: the sum of the ranges of the hinges whose axis is vertical (within 25 degrees)
    in the zero pose, each narrowed by ``margin`` at both ends; unbounded where such a hinge is not
    limited."""
    data = mujoco.MjData(model)
    data.qpos[3] = 1.0
    mujoco.mj_kinematics(model, data)
    lo = hi = 0.0
    b, root = model.body(link).id, model.body(base).id
    while b not in (root, 0):
        for jid in range(model.body_jntadr[b], model.body_jntadr[b] + model.body_jntnum[b]):
            if model.jnt_type[jid] != mujoco.mjtJoint.mjJNT_HINGE:
                continue
            az = float(data.xaxis[jid, 2])
            if abs(az) < np.cos(np.radians(25.0)):
                continue
            if not model.jnt_limited[jid]:
                return -np.inf, np.inf
            r = np.sort(np.asarray(model.jnt_range[jid]) * np.sign(az))
            lo, hi = lo + r[0] + margin, hi + r[1] - margin
        b = int(model.body_parentid[b])
    return float(min(lo, 0.0)), float(max(hi, 0.0))


def foot_targets(joints: np.ndarray, scaled: np.ndarray, stance: np.ndarray, yaw: np.ndarray, cfg: RobotConfig,
                 contacts: dict, fps: float = FPS, yaw_reach: dict = None):
    """Per foot: (rotation (T, 3, 3), link origin (T, 3)) targets (module doc); ``contacts``:
    ``{side: (points (K, 3), radii (K,))}`` in the foot link frame, held above the floor.  A
    target moves at most :data:`MAX_FOOT_SPEED` (a jump in the plan is followed over a few
    frames).  ``yaw_reach``: ``{side: (lo, hi)}``, the foot's yaw range against the body's
    (:func:`foot_yaw`; default unbounded)."""
    out = {}
    for k, side in enumerate(("left", "right")):
        ankle, toe = joints[:, J[FEET[side][0]]], joints[:, J[FEET[side][1]]]
        d = toe - ankle
        pitch = np.arctan2(-d[:, 2], np.linalg.norm(d[:, :2], axis=-1))  # + = toe below ankle
        pitch = gaussian_filter1d(pitch, PITCH_SMOOTHING, mode="nearest") if len(pitch) > 1 else pitch
        ref = stance[:, k] if stance[:, k].any() else np.ones(len(stance), bool)
        pitch_rel = np.clip(pitch - np.median(pitch[ref]), -MAX_FOOT_PITCH, MAX_FOOT_PITCH)
        foot = cfg.feet[side]
        length = float(np.linalg.norm(np.subtract(foot.toe, foot.heel)[[0, 2]]))
        # stance: flat or heel-off, the heel at most STANCE_HEEL_LIFT above the floor
        pitch_rel[stance[:, k]] = np.clip(pitch_rel[stance[:, k]], 0.0, np.arcsin(min(1.0, STANCE_HEEL_LIFT / length)))
        toe_z0 = np.median(toe[ref, 2])
        rot = _rot_zy(foot_yaw(yaw, stance[:, k], (yaw_reach or {}).get(side)), pitch_rel)
        tgt_toe = np.concatenate([scaled[:, J[FEET[side][1]], :2],
                                  np.maximum(0.0, cfg.scale_legs * (toe[:, 2] - toe_z0))[:, None]], axis=-1)
        origin = tgt_toe - rot @ np.asarray(foot.toe)
        pts, rad = contacts[side]
        lowest = (rot[:, 2] @ pts.T - rad).min(axis=1)  # z of each point: the rotation's z row
        origin[:, 2] += np.maximum(0.0, -(origin[:, 2] + lowest))  # no contact point below the floor
        out[side] = (rot, rate_limited(origin, MAX_FOOT_SPEED / fps))
    return separate_feet(out, yaw, stance, contacts)


def rate_limited(path: np.ndarray, step: float) -> np.ndarray:
    """``path (T, 3)`` followed with at most ``step`` (m) per frame: each point moves from the last
    one towards its own target by that much at most (unchanged where the path is slower)."""
    out = path.copy()
    for t in range(1, len(path)):
        d = path[t] - out[t - 1]
        n = float(np.linalg.norm(d))
        if n > step:
            out[t] = out[t - 1] + d * (step / n)
    return out


def input_jumps(joints: np.ndarray, fps: float) -> int:
    """Frames at which some planned joint moves faster than :data:`JUMP_SPEED` since the last
    frame (a jump in the plan that no body follows)."""
    if len(joints) < 2:
        return 0
    return int((np.linalg.norm(np.diff(joints, axis=0), axis=-1).max(axis=1) * fps > JUMP_SPEED).sum())


def separate_feet(feet: dict, yaw: np.ndarray, stance: np.ndarray, contacts: dict, gap: float = FOOT_GAP) -> dict:
    """The foot targets moved apart sideways where they would cross or touch: along the body's
    left axis (``yaw``), the left foot's contact points stay at least ``gap`` left of the right
    foot's.  A standing foot keeps the offset it landed with (its target does not move during the
    stance); the shortfall goes to the swinging foot, or half to each where both are free to move
    (both swinging, or the first frame)."""
    T = len(yaw)
    left = np.stack([-np.sin(yaw), np.cos(yaw), np.zeros_like(yaw)], axis=-1)  # (T, 3)

    def lateral(side, reduce):
        rot, origin = feet[side]
        pts = contacts[side][0]
        return (origin * left).sum(-1) + reduce(np.einsum("ti,tij->tj", left, rot) @ pts.T, axis=1)

    short = np.maximum(0.0, lateral("right", np.max) + gap - lateral("left", np.min))
    if not short.any():
        return feet
    if T > 1:  # spread each correction over a few frames before and after it is needed
        spread = maximum_filter1d(short, size=2 * SEPARATION_SMOOTHING + 1, mode="nearest")
        short = np.maximum(short, gaussian_filter1d(spread, SEPARATION_SMOOTHING / 2, mode="nearest"))
    shift = np.zeros((2, T, 3))  # left, right foot: offsets of their targets
    for t in range(T):
        held = [t > 0 and stance[t, k] and stance[t - 1, k] for k in range(2)]
        for k in range(2):
            if held[k]:
                shift[k, t] = shift[k, t - 1]
        if all(held):
            continue
        if held[0]:  # the right foot makes up what the standing left foot's offset leaves
            shift[1, t] = -max(0.0, short[t] - shift[0, t] @ left[t]) * left[t]
        elif held[1]:
            shift[0, t] = max(0.0, short[t] + shift[1, t] @ left[t]) * left[t]
        else:
            shift[0, t], shift[1, t] = 0.5 * short[t] * left[t], -0.5 * short[t] * left[t]
    return {side: (feet[side][0], feet[side][1] + shift[k]) for k, side in enumerate(("left", "right"))}


# ----------------------------------------------------------------------------- IK


class SitePositions(mink.Task):
    """Position targets of several sites as one task: error ``site - target`` (world frame, 3 rows
    per site), Jacobian from ``mj_jacSite``, ``cost`` per row.  The same least squares as one
    position-only ``FrameTask`` per site with isotropic costs, without the orientation coupling of
    the SE(3) error, in one Jacobian pass."""

    def __init__(self, model, sites, costs, lm_damping: float = 0.0):
        cost = np.concatenate([np.broadcast_to(np.asarray(c, float), (3,)) for c in costs]) if len(sites) else np.zeros(0)
        super().__init__(cost=cost, gain=1.0, lm_damping=lm_damping)
        self.model, self.ids = model, np.array([model.site(n).id for n in sites], int)
        self.targets = np.zeros((len(sites), 3))
        self._jac = np.zeros((3, model.nv))

    def compute_error(self, configuration) -> np.ndarray:
        return (configuration.data.site_xpos[self.ids] - self.targets).reshape(-1)

    def compute_jacobian(self, configuration) -> np.ndarray:
        out = np.empty((3 * len(self.ids), self.model.nv))
        for k, sid in enumerate(self.ids):
            mujoco.mj_jacSite(self.model, configuration.data, self._jac, None, int(sid))
            out[3 * k:3 * k + 3] = self._jac
        return out


class FloorLimit(mink.Limit):
    """Hard floor for the feet's contact geometry: for each contact point ``p`` of radius ``r`` on
    a foot link, each step keeps ``z - r + gain * dz >= 0`` (dz from the link's Jacobian at ``p``),
    so no point goes below z = 0 by more than the linearisation error, and one already below is
    pushed up.  ``contacts``: ``{link name: (points (K, 3) in the link frame, radii (K,))}``."""

    def __init__(self, model, contacts: dict, gain: float = 0.9):
        self.model, self.gain = model, gain
        self.feet = [(model.body(n).id, np.asarray(p, float), np.asarray(r, float)) for n, (p, r) in contacts.items()]
        self._jacp, self._jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def compute_qp_inequalities(self, configuration, dt: float) -> mink.Constraint:
        data = configuration.data
        rows, h = [], []
        for bid, pts, rad in self.feet:
            mujoco.mj_jacBody(self.model, data, self._jacp, self._jacr, bid)
            d = pts @ data.xmat[bid].reshape(3, 3).T  # world offsets from the link origin
            # z row of the point Jacobian: J_p + J_r x d  ->  Jp_z + d_y Jr_x - d_x Jr_y
            jz = self._jacp[2][None] + d[:, 1:2] * self._jacr[0][None] - d[:, 0:1] * self._jacr[1][None]
            rows.append(-jz)  # the QP variable is the step dq, not a velocity
            h.append(self.gain * (data.xpos[bid, 2] + d[:, 2] - rad))
        return mink.Constraint(G=np.concatenate(rows), h=np.concatenate(h))  # -J_z dq <= gain (z - r)


class TiltLimit(mink.Limit):
    """Keeps a body's z axis within ``max_tilt`` (rad) of the vertical: with ``z_b`` the body's z
    axis in the world and ``w = J_r dq`` its rotation in a step, ``d(z_b . e_z) = w_x z_b,y -
    w_y z_b,x``, and each step keeps ``z_b . e_z + gain * d(...) >= cos(max_tilt)``.  On the base
    link it holds the pelvis upright where the other targets cannot all be reached."""

    def __init__(self, model, body: str, max_tilt: float, gain: float = 0.9):
        self.model, self.body, self.gain = model, model.body(body).id, gain
        self.cos_max = float(np.cos(max_tilt))
        self._jacp, self._jacr = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def compute_qp_inequalities(self, configuration, dt: float) -> mink.Constraint:
        data = configuration.data
        mujoco.mj_jacBody(self.model, data, self._jacp, self._jacr, self.body)
        z = data.xmat[self.body].reshape(3, 3)[:, 2]
        row = self._jacr[0] * z[1] - self._jacr[1] * z[0]
        return mink.Constraint(G=-row[None], h=np.array([self.gain * (z[2] - self.cos_max)]))


class FootGapLimit(mink.Limit):
    """Keeps the feet from crossing: along the left axis of ``body`` (the pelvis; its y axis on the
    floor), the left foot's toe and heel sole points stay at least ``min_sep`` (m) left of the
    right foot's: ``s + gain * ds >= 0`` with ``s = left . (p_left - p_right) - min_sep`` (the axis
    held for the step)."""

    def __init__(self, model, pairs, min_sep: float, body: str, gain: float = 0.9):
        self.model, self.min_sep, self.gain = model, float(min_sep), gain
        self.pairs = [(model.site(a).id, model.site(b).id) for a, b in pairs]
        self.body = model.body(body).id
        self._ja, self._jb = np.zeros((3, model.nv)), np.zeros((3, model.nv))

    def compute_qp_inequalities(self, configuration, dt: float) -> mink.Constraint:
        data = configuration.data
        y = data.xmat[self.body].reshape(3, 3)[:, 1]
        self.left = np.array([y[0], y[1], 0.0]) / max(1e-9, float(np.hypot(y[0], y[1])))
        rows, h = [], []
        for a, b in self.pairs:
            mujoco.mj_jacSite(self.model, data, self._ja, None, a)
            mujoco.mj_jacSite(self.model, data, self._jb, None, b)
            sep = float(self.left @ (data.site_xpos[a] - data.site_xpos[b])) - self.min_sep
            rows.append(-(self.left @ (self._ja - self._jb)))
            h.append(self.gain * sep)
        return mink.Constraint(G=np.array(rows), h=np.array(h))


class ActiveRows(mink.Limit):
    """A limit with only its active rows (finite bounds) passed on to the QP."""

    def __init__(self, limit: mink.Limit):
        self.limit = limit

    def compute_qp_inequalities(self, configuration, dt: float) -> mink.Constraint:
        c = self.limit.compute_qp_inequalities(configuration, dt)
        keep = np.isfinite(c.h)
        return mink.Constraint(G=c.G[keep], h=c.h[keep]) if keep.any() else mink.Constraint()


def _subtree(model, body: int) -> set:
    out = {body}
    for b in range(body + 1, model.nbody):  # MuJoCo numbers a body after its parent
        if model.body_parentid[b] in out:
            out.add(b)
    return out


def arm_collision_pairs(model, cfg: RobotConfig) -> list:
    """Geom pairs for ``mink.CollisionAvoidanceLimit``: each arm (from the link its shoulder
    keypoint hangs on) against the trunk and thighs (every body but the arms and the shank and
    foot below each knee keypoint), leaving out parent-child pairs and the pairs that touch in
    the zero pose (by design)."""
    kp = {k.human: k.link for k in cfg.keypoints}
    for name in ("left_shoulder", "right_shoulder", "left_knee", "right_knee"):
        if name not in kp:
            raise ValueError(f"{cfg.source}: arm_collisions needs a {name!r} keypoint")
    arms = [_subtree(model, int(model.body_parentid[model.body(kp[f"{s}_shoulder"]).id])) for s in ("left", "right")]
    shanks = set().union(*(_subtree(model, model.body(kp[f"{s}_knee"]).id) for s in ("left", "right")))
    rest = set(range(1, model.nbody)) - arms[0] - arms[1] - shanks
    data = mujoco.MjData(model)
    data.qpos[3] = 1.0
    mujoco.mj_fwdPosition(model, data)
    touching = {tuple(sorted(model.geom_bodyid[data.contact.geom[i]])) for i in range(data.ncon)}
    body, parent = model.geom_bodyid, model.body_parentid
    pairs = []
    for arm in arms:
        for a in np.flatnonzero(np.isin(body, list(arm))):
            for b in np.flatnonzero(np.isin(body, list(rest))):
                ba, bb = int(body[a]), int(body[b])
                if parent[ba] != bb and parent[bb] != ba and tuple(sorted((ba, bb))) not in touching:
                    pairs.append(([int(a)], [int(b)]))
    return pairs


class StanceLimit(mink.Limit):
    """Holds each standing foot's toe sole point within ``tol`` (m, horizontally) of where it stood
    when the stance began: ``|p + J dq - anchor| <= tol`` per ground axis.  ``anchors[k]`` is set by
    the retargeter (None while foot k swings)."""

    def __init__(self, model, sites, tol: float = 0.004):
        self.model, self.sites, self.tol = model, [model.site(n).id for n in sites], tol
        self.anchors: list = [None] * len(sites)
        self._jac = np.zeros((3, model.nv))

    def compute_qp_inequalities(self, configuration, dt: float) -> mink.Constraint:
        data = configuration.data
        rows, h = [], []
        for sid, anchor in zip(self.sites, self.anchors):
            if anchor is None:
                continue
            mujoco.mj_jacSite(self.model, data, self._jac, None, sid)
            p = data.site_xpos[sid, :2]
            for ax in range(2):
                rows += [self._jac[ax].copy(), -self._jac[ax].copy()]
                h += [anchor[ax] + self.tol - p[ax], p[ax] - anchor[ax] + self.tol]
        if not rows:
            return mink.Constraint()
        return mink.Constraint(G=np.array(rows), h=np.array(h))


def _sites(cfg: RobotConfig) -> dict:
    sites = {f"kp_{k.human}": (k.link, k.offset) for k in cfg.keypoints}
    for side, f in cfg.feet.items():
        sites[f"{side}_toe_sole"] = (f.link, f.toe)
        sites[f"{side}_heel_sole"] = (f.link, f.heel)
    return sites


class Retargeter:
    """Holds the robot model and the IK problem; :meth:`run` retargets one motion."""

    def __init__(self, robot: Union[str, RobotConfig]):
        self.cfg = robot if isinstance(robot, RobotConfig) else load_robot_config(robot)
        self.robot = RobotModel(self.cfg.urdf, self.cfg.base_link, _sites(self.cfg), collisions=self.cfg.arm_collisions)
        m = self.robot.model
        # keypoints with an orientation target: one FrameTask each; the others: one SitePositions
        self.kp_framed = [k for k in self.cfg.keypoints if k.orientation]
        self.kp_placed = [k for k in self.cfg.keypoints if not k.orientation]
        self.kp_tasks = [mink.FrameTask(f"kp_{k.human}", "site", position_cost=np.asarray(k.position),
                                        orientation_cost=k.orientation, lm_damping=LM_DAMPING)
                         for k in self.kp_framed]
        self.kp_points = SitePositions(m, [f"kp_{k.human}" for k in self.kp_placed],
                                       [k.position for k in self.kp_placed], lm_damping=LM_DAMPING)
        self.foot_tasks = {side: mink.FrameTask(f.link, "body", position_cost=self.cfg.foot_position_weight,
                                                orientation_cost=np.asarray(self.cfg.foot_orientation_weight),
                                                lm_damping=LM_DAMPING)
                           for side, f in self.cfg.feet.items()}
        self.posture = mink.PostureTask(m, cost=0.05)
        vel = {n: v * self.cfg.velocity_scale
               for n, v in zip(self.robot.joint_names, self.robot.limits.velocity) if np.isfinite(v)}
        self._narrow_ranges(m)
        self.config_limit = mink.ConfigurationLimit(m)
        self.velocity_limit = mink.VelocityLimit(m, vel)
        self.contacts, self.floor_points = {}, {}
        for side, f in self.cfg.feet.items():  # the URDF's collision geometry and the config's sole points
            g = contact_geometry(self.robot.urdf_path, f.link)
            g = ContactGeometry(np.concatenate([g.points, [f.toe, f.heel]]), np.concatenate([g.radii, [0.0, 0.0]]),
                                g.skipped)
            idx = floor_candidates(g)
            self.contacts[side], self.floor_points[side] = g, (g.points[idx], g.radii[idx])
        self.floor_limit = FloorLimit(m, {self.cfg.feet[side].link: pr for side, pr in self.floor_points.items()})
        self.stance_limit = StanceLimit(m, [f"{side}_toe_sole" for side in self.cfg.feet])
        self.tilt_limit = TiltLimit(m, self.cfg.base_link, MAX_PELVIS_TILT)
        # the sole points lie on the feet's centre lines: apart by the feet's half-widths and FOOT_GAP
        half = [float(np.max(self.floor_points["left"][0][:, 1] * -1)), float(np.max(self.floor_points["right"][0][:, 1]))]
        self.arm_limit = ActiveRows(mink.CollisionAvoidanceLimit(
            m, arm_collision_pairs(m, self.cfg), minimum_distance_from_collisions=0.005,
            collision_detection_distance=0.03)) if self.cfg.arm_collisions else None
        self.gap_limit = FootGapLimit(m, [("left_toe_sole", "right_toe_sole"), ("left_heel_sole", "right_heel_sole")],
                                      sum(half) + FOOT_GAP, self.cfg.base_link)
        self.yaw_reach = {side: foot_yaw_reach(m, self.cfg.base_link, f.link) for side, f in self.cfg.feet.items()}
        self.configuration = mink.Configuration(m)

    def _relaxable(self) -> list:
        """The limits a step may drop where its QP is infeasible, the last first."""
        return [self.stance_limit, self.tilt_limit, *([self.arm_limit] if self.arm_limit else []), self.gap_limit]

    def _narrow_ranges(self, m) -> None:
        """The config's ``ik_limits`` narrow the joint ranges the IK keeps (within the URDF's)."""
        names = self.robot.joint_names
        for joint, (lo, hi) in self.cfg.ik_limits.items():
            if joint not in names:
                raise ValueError(f"{self.cfg.source}: ik_limits names {joint!r}, not a joint of {self.cfg.urdf}")
            k = names.index(joint)
            jid = m.joint(joint).id
            a, b = self.robot.limits.lower[k], self.robot.limits.upper[k]
            lo, hi = max(a, lo) if lo is not None else a, min(b, hi) if hi is not None else b
            if not lo < hi:
                raise ValueError(f"{self.cfg.source}: ik_limits.{joint} leaves no range inside the URDF's [{a}, {b}]")
            m.jnt_range[jid] = (lo, hi)
            m.jnt_limited[jid] = 1

    def _initial_q(self, pelvis_pos: np.ndarray, pelvis_rot: np.ndarray) -> np.ndarray:
        m = self.robot.model
        q = np.zeros(m.nq)
        q[:3] = pelvis_pos
        q[3:7] = mink.SO3.from_matrix(pelvis_rot).wxyz
        limited = m.jnt_limited[1:].astype(bool)  # the IK's ranges (the URDF's, narrowed by ik_limits)
        q[7:] = np.clip(0.0, np.where(limited, m.jnt_range[1:, 0], -1.0), np.where(limited, m.jnt_range[1:, 1], 1.0))
        return q

    def _targets(self, scaled, frames, feet) -> dict:
        """Every frame's pose targets as ``(T, 7)`` wxyz_xyz arrays, by task."""
        T = len(scaled)
        out = {}
        for task, kp in zip(self.kp_tasks, self.kp_framed):
            rot = frames[kp.human] if kp.human in frames else np.broadcast_to(np.eye(3), (T, 3, 3))
            out[id(task)] = np.concatenate([_wxyz(rot), scaled[:, J[kp.human]]], axis=1)
        for side, task in self.foot_tasks.items():
            rot, pos = feet[side]
            out[id(task)] = np.concatenate([_wxyz(rot), pos], axis=1)
        return out

    def _set_targets(self, t: int, scaled, targets, stance) -> None:
        for task in self.kp_tasks:
            task.set_target(mink.SE3(wxyz_xyz=targets[id(task)][t]))
        self.kp_points.targets = scaled[t, [J[k.human] for k in self.kp_placed]]
        for k, (side, task) in enumerate(self.foot_tasks.items()):
            gain = STANCE_WEIGHT if stance[t, k] else SWING_WEIGHT
            task.cost[:3] = gain * np.asarray(self.cfg.foot_position_weight)
            task.cost[3:] = gain * np.asarray(self.cfg.foot_orientation_weight)
            task.set_target(mink.SE3(wxyz_xyz=targets[id(task)][t]))

    def _solve(self, dt: float, steps: int, limits, relaxable=()) -> int:
        """``steps`` IK steps; returns how many had to drop some of the ``relaxable`` limits: where
        the QP is infeasible with all of them, the last is dropped, then the one before, and so on."""
        tasks = [*self.kp_tasks, self.kp_points, *self.foot_tasks.values(), self.posture]
        relaxed = 0
        for _ in range(steps):
            for keep in range(len(relaxable), -1, -1):
                try:
                    v = mink.solve_ik(self.configuration, tasks, dt, solver="daqp", damping=SOLVER_DAMPING,
                                      limits=[*limits, *relaxable[:keep]])
                    break
                except mink.NoSolutionFound:
                    if keep == 0:
                        raise
            relaxed += keep < len(relaxable)
            self.configuration.integrate_inplace(v, dt)
        return relaxed

    def run(self, joints, fps: int = FPS, yaw=None, should_cancel=None, start=None) -> JointTrajectory:
        """Retarget ``joints (T, 22, 3)``; ``should_cancel()`` is asked before every frame and a
        true answer raises :class:`Cancelled`.  ``start`` (nq,): the configuration at the first
        frame, as is (a motion that continues another); else it is solved for."""
        t0, c0 = time.perf_counter(), time.process_time()
        j = _checked_joints(joints)
        yaw = facing_yaw(j) if yaw is None else np.unwrap(_checked_yaw(yaw, len(j)))
        cfg = self.cfg
        scaled = scale_motion(j, cfg)
        stance = stance_mask(j)
        frames = body_frames(scaled, yaw)
        feet = foot_targets(j, scaled, stance, yaw, cfg, self.floor_points, fps, self.yaw_reach)
        targets = self._targets(scaled, frames, feet)
        self.posture.set_target(self._initial_q(np.zeros(3), np.eye(3)))
        self.configuration.update(self._initial_q(scaled[0, J["pelvis"]], frames["pelvis"][0]))
        q = np.empty((len(j), self.robot.model.nq))
        dt = 1.0 / (fps * cfg.steps_per_frame)
        relaxed = 0
        self.stance_limit.anchors = [None] * len(FEET)
        for t in range(len(j)):
            if should_cancel is not None and should_cancel():
                raise Cancelled(f"retargeting canceled at frame {t} of {len(j)}")
            self._set_targets(t, scaled, targets, stance)
            self.stance_limit.anchors = [a if stance[t, k] else None for k, a in enumerate(self.stance_limit.anchors)]
            if t == 0 and start is not None:
                self.configuration.update(np.asarray(start, np.float64))
            elif t == 0:
                self._solve(1.0 / fps, INIT_STEPS, [self.config_limit, self.floor_limit], self._relaxable()[1:])
            else:
                relaxed += self._solve(dt, cfg.steps_per_frame, [self.config_limit, self.velocity_limit,
                                                                 self.floor_limit],
                                       self._relaxable())
            q[t] = self.configuration.q
            self._update_anchors(stance[t])
        traj = self._trajectory(q, fps, scaled, stance, time.perf_counter() - t0)
        traj.cpu_seconds, traj.relaxed_steps = time.process_time() - c0, relaxed
        traj.input_jumps = input_jumps(j, fps)
        return traj

    def _update_anchors(self, standing) -> None:
        """A foot that stands and has no anchor yet gets one where its toe is now."""
        data = self.configuration.data
        for k, sid in enumerate(self.stance_limit.sites):
            if standing[k] and self.stance_limit.anchors[k] is None:
                self.stance_limit.anchors[k] = data.site_xpos[sid, :2].copy()

    def _trajectory(self, q, fps, scaled, stance, seconds) -> JointTrajectory:
        r, cfg = self.robot, self.cfg
        sites = r.site_positions(q)
        nk = len(cfg.keypoints)
        vel = np.gradient(q[:, 7:], 1.0 / fps, axis=0) if len(q) > 1 else np.zeros_like(q[:, 7:])
        pos, rot = r.body_poses(q, [cfg.feet[side].link for side in FEET])
        lowest = np.stack([pos[:, k, 2] + (rot[:, k, 2] @ g.points.T - g.radii).min(1)
                           for k, g in enumerate(self.contacts[side] for side in FEET)], axis=1)
        return JointTrajectory(
            robot=cfg.name, joint_names=list(r.joint_names), fps=int(fps), positions=q[:, 7:].copy(),
            velocities=vel, base_position=q[:, :3].copy(), base_orientation=q[:, 3:7].copy(),
            lower=r.limits.lower, upper=r.limits.upper, velocity_limit=r.limits.velocity,
            keypoint_names=[k.human for k in cfg.keypoints],
            keypoint_targets=scaled[:, [J[k.human] for k in cfg.keypoints]], keypoint_positions=sites[:, :nk],
            stance=stance, soles=sites[:, nk:].reshape(len(q), 2, 2, 3), foot_lowest=lowest, seconds=seconds)


def _wxyz(rot: np.ndarray) -> np.ndarray:
    """(T, 4) unit quaternions w, x, y, z (w >= 0) of rotation matrices ``(T, 3, 3)``."""
    xyzw = Rotation.from_matrix(np.asarray(rot, float)).as_quat()
    wxyz = np.concatenate([xyzw[:, 3:], xyzw[:, :3]], axis=1)
    return wxyz * np.where(wxyz[:, :1] < 0, -1.0, 1.0)


def _checked_joints(joints) -> np.ndarray:
    if hasattr(joints, "detach"):
        joints = joints.detach().cpu().numpy()
    if not isinstance(joints, np.ndarray):
        raise ValueError(f"joints must be a (T, 22, 3) array, got {type(joints).__name__}")
    check_array("joints", joints, (None, NUM_JOINTS, 3))
    if joints.shape[0] < 1:
        raise ValueError("joints must have at least 1 frame, got 0")
    return joints.astype(np.float64)


def _checked_yaw(yaw, frames: int) -> np.ndarray:
    yaw = np.asarray(yaw, dtype=np.float64)
    if yaw.shape != (frames,) or not np.all(np.isfinite(yaw)):
        raise ValueError(f"yaw must be a finite ({frames},) array (one per frame), got shape {yaw.shape}")
    return yaw


_CACHE: dict[str, Retargeter] = {}


def retarget(joints, robot: Union[str, RobotConfig] = "g1", fps: int = FPS, yaw=None) -> JointTrajectory:
    """Retarget ``joints (T, 22, 3)`` (map frame, z up) onto ``robot`` ('g1', 'h1', a YAML path or a
    :class:`RobotConfig`).  ``yaw (T,)``: the body's facing (the planner's ``result.root[:, 2]``);
    default: from the hip and shoulder lines.  Robot models of named robots are cached."""
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    if isinstance(robot, RobotConfig):
        return Retargeter(robot).run(joints, fps, yaw)
    if robot not in _CACHE:
        _CACHE[robot] = Retargeter(robot)
    return _CACHE[robot].run(joints, fps, yaw)
