"""GMD's two-stage guided motion diffusion (Algorithm 1) behind ``Planner.plan(request)``.

Stage 1 (Algorithm 1, lines 1-11): the epsilon trajectory model (4 channels: heading r, root x,
root z, root y) samples ``z`` with dense classifier guidance (Eq. 2, Eq. 7) toward the goal
function (keyframes Eq. 12, obstacles Eq. 13 from the map's SDF, final heading) and keyframe
imputation on ``z_{t-1}`` (Eq. 3); the straight point-to-point line through start and keyframes
is imputed while ``t >= tau`` (Sec. 5.2).  Stage 2 (lines 12-25): the x0 motion model in
emphasis-projected space imputes the stage-1 ground trajectory into its x0 prediction (Eq. 6) and
applies masked guidance (Eq. 9-10).  ``N`` candidates run as one batch; the best is chosen by a
hard collision check (every root point outside the inflated obstacles) and the goal cost.

Everything the caller sees is in the map frame (``gmd_ros.frames`` does every conversion).

Long goals: a human walks at most ~``max_speed`` m/s (a bare goal) and runs at most
~``max_keyframe_speed`` m/s (timed keyframes, which are the caller's schedule).  When the
straight-line distance through the keyframes/goal needs more time than ``duration`` gives at that pace, the duration is extended (up to
``max_duration``); when even that is not enough, the request is planned in segments: straight-line
waypoints at the reachable distance, each segment starting at the previous one's final pose,
results concatenated (``features`` are then per segment, each in its own canonical frame).
"""
from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, fields, replace
from typing import Callable, Optional

import numpy as np
import torch

from . import frames
from .diffusion.sampling import Canceled, GuidanceSettings, Imputation, ModelSpace, guided_sample
from .goals import BodyObstacleGoal, HeadingGoal, KeyframeGoal, ObstacleGoal, TrajectoryGoal, WeightedSum, point_to_point
from .route import ramp_profile
from .motion.cleanup import smooth_path, snap_to_keyframes
from .route import Route, pace_for_text, plan_route
from .types import FPS, MotionRequest, MotionResult, PlanningError, Pose2D, Status

__all__ = ["PlannerSettings", "Planner", "load_settings"]

RAMP_SECONDS = 0.6  # time a walk needs beyond length / pace to speed up at the start and slow down at the end

def _find_model_dir() -> str:
    """The embedded default models: ``models/`` beside a checkout, or ``<prefix>/share/gmd_ros/models``
    of an ament install (the Python package lives in ``<prefix>/lib/pythonX.Y/site-packages``)."""
    here = os.path.dirname(os.path.abspath(__file__))
    checkout = os.path.join(os.path.dirname(here), "models")
    candidates = [checkout]
    d = here
    for _ in range(6):
        d = os.path.dirname(d)
        candidates.append(os.path.join(d, "share", "gmd_ros", "models"))
    for c in candidates:
        if os.path.isfile(os.path.join(c, "motion.safetensors")):
            return c
    return checkout


DEFAULT_MODEL_DIR = _find_model_dir()


@dataclass
class PlannerSettings:
    """Planner defaults (``config/planner.yaml`` mirrors these)."""

    # sampling
    steps_stage1: int = 20
    steps_stage2: int = 10
    cfg_scale: float = 2.5
    # Table 3 ablation switches
    two_stage: bool = True
    emphasis_projection: bool = True
    dense_guidance: bool = True
    p2p_imputation: bool = True
    tau: int = 100                 # p2p line imputed while the original t >= tau
    # guidance (Eq. 2); Sigma is the respaced posterior variance
    guidance_scale_stage1: float = 100.0
    guidance_scale_stage2: float = 100.0
    max_guidance_step: Optional[float] = 0.1  # per-step RMS clip (normalised units): keeps few-step paths smooth
    guidance_min_t: int = 20       # no guidance for t < 20 (as published)
    impute_min_t: int = 20         # no keyframe imputation for t < 20 (as published)
    impute_start: bool = True      # frame 0 at the canonical origin, facing +z
    impute_heading: bool = False   # stage 2 also takes the stage-1 heading (else the motion model's own)
    keyframe_snap: bool = True     # make timed keyframes/goal exact with a smooth correction (stage 1)
    keyframe_snap_sigma: float = 6.0  # frames; costs keep the sampled error as goal_error_sampled
    trajectory_smoothing: float = 1.5  # Gaussian sigma (frames) on the stage-1 root path (ends kept); 0 = off
    # goal weights
    keyframe_weight: float = 1.0
    obstacle_weight: float = 5.0   # as the reference code
    heading_weight: float = 1.0
    trajectory_weight: float = 1.0  # stage 2 guidance toward the stage-1 trajectory
    safe_distance: float = 0.1     # c of Eq. 13, metres beyond the inflated obstacle
    body_obstacle_weight: float = 5.0  # stage 2: Eq. 13 on every joint's horizontal position
    body_safe_distance: float = 0.1    # metres every joint keeps from an occupied cell (stage 2 guidance)
    body_radius: float = 0.25      # used when the planner builds the SDF itself (from_grid)
    # selection / validity
    goal_tolerance: float = 0.5    # a candidate further than this from its goal/keyframes is invalid
    collision_margin: float = 0.0  # hard check: inflated SDF > margin at every root point
    # limits
    max_duration: float = 9.8      # seconds (HumanML3D's 196 frames)
    min_frames: int = 8
    max_candidates: int = 32
    max_speed: float = 1.6         # m/s, goal-only requests: walking pace (farther goals take longer)
    max_keyframe_speed: float = 4.0  # m/s, requests with timed keyframes: up to a run (else retimed)
    long_goals: str = "extend"     # "extend" (then segments), "segments", or "reject"
    max_segments: int = 5
    # post-process (gmd_ros.motion.cleanup) on the chosen candidate's joints: ground the motion,
    # then "plant" (stance/swing per foot frame, two-bone leg IK) or "lock" (pin detected contacts);
    # features stay raw; costs get foot_skating_raw / foot_skating and foot_support
    foot_cleanup: bool = True
    foot_cleanup_method: str = "plant"
    # models
    device: str = "cpu"
    model_dir: str = DEFAULT_MODEL_DIR
    trajectory_model_file: str = "trajectory.safetensors"
    motion_model_file: str = "motion.safetensors"

    def validate(self) -> None:
        if self.steps_stage1 < 1 or self.steps_stage2 < 1:
            raise ValueError("steps must be >= 1")
        if self.long_goals not in ("extend", "segments", "reject"):
            raise ValueError(f"long_goals must be extend|segments|reject, got {self.long_goals!r}")
        if self.max_duration <= 0 or self.max_candidates < 1:
            raise ValueError("max_duration and max_candidates must be positive")
        if not (self.max_speed > 0 and self.max_keyframe_speed > 0):
            raise ValueError("max_speed and max_keyframe_speed must be positive (m/s)")
        if self.foot_cleanup_method not in ("plant", "lock"):
            raise ValueError(f"foot_cleanup_method must be plant|lock, got {self.foot_cleanup_method!r}")
        if not self.trajectory_smoothing >= 0:
            raise ValueError(f"trajectory_smoothing must be >= 0 frames, got {self.trajectory_smoothing}")


def load_settings(path: Optional[str] = None, **overrides) -> PlannerSettings:
    """PlannerSettings from a YAML file (top-level keys, or under ``planner:``) plus overrides."""
    data = {}
    if path:
        import yaml
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        data = data.get("planner", data)
    data.update(overrides)
    names = {f.name for f in fields(PlannerSettings)}
    unknown = set(data) - names
    if unknown:
        raise ValueError(f"unknown planner settings: {sorted(unknown)}")
    s = PlannerSettings(**data)
    s.validate()
    return s


class Planner:
    """``Planner(traj_model, motion_model, settings).plan(request, sdf) -> MotionResult``."""

    def __init__(self, traj_model, motion_model, settings: Optional[PlannerSettings] = None):
        self.settings = settings or PlannerSettings()
        self.settings.validate()
        s = self.settings
        self.device = torch.device(s.device)
        if s.two_stage and traj_model is None:
            raise ValueError("two-stage planning needs a trajectory model")
        if motion_model is None:
            raise ValueError("a motion model is required")
        self.traj_model = traj_model.to(self.device).eval() if traj_model is not None else None
        self.motion_model = motion_model.to(self.device).eval()
        self.traj_space = ModelSpace(self.traj_model) if self.traj_model is not None else None
        self.motion_space = ModelSpace(self.motion_model, use_projection=s.emphasis_projection)
        if self.traj_model is not None:
            self.chain1 = self.traj_model.schedule.respace(s.steps_stage1)
        self.chain2 = self.motion_model.schedule.respace(s.steps_stage2)

    # ------------------------------------------------------------------------------------------
    @classmethod
    def from_default(cls, settings: Optional[PlannerSettings] = None, model_dir: Optional[str] = None):
        """Load the embedded default checkpoints (``$GMD_ROS_MODELS`` or ``settings.model_dir``)."""
        from .models.checkpoint import CheckpointError, load_model

        s = settings or PlannerSettings()
        d = model_dir or os.environ.get("GMD_ROS_MODELS") or s.model_dir
        return cls.from_files(os.path.join(d, s.trajectory_model_file), os.path.join(d, s.motion_model_file), s)

    @classmethod
    def from_files(cls, trajectory_path: Optional[str], motion_path: Optional[str],
                   settings: Optional[PlannerSettings] = None):
        """Load two checkpoints; ``None`` takes that model from the default model folder.

        A missing, truncated or corrupt file raises PlanningError(MODEL_ERROR) naming the file."""
        from .models.checkpoint import CheckpointError, load_model

        s = settings or PlannerSettings()
        d = os.environ.get("GMD_ROS_MODELS") or s.model_dir
        trajectory_path = trajectory_path or os.path.join(d, s.trajectory_model_file)
        motion_path = motion_path or os.path.join(d, s.motion_model_file)
        paths = [trajectory_path] if s.two_stage else []
        for p in paths + [motion_path]:
            if not os.path.isfile(p):
                raise PlanningError(Status.MODEL_ERROR, f"model checkpoint {p} not found")
        try:
            traj = load_model(trajectory_path, device=s.device) if s.two_stage else None
            motion = load_model(motion_path, device=s.device)
        except CheckpointError as e:
            raise PlanningError(Status.MODEL_ERROR, str(e)) from e
        # Files that load but cannot plan: fail here, naming the file, not on every request.
        for path, model, kind in ((trajectory_path, traj, "trajectory"), (motion_path, motion, "motion")):
            if model is None:
                continue
            if getattr(model, "kind", kind) != kind:
                raise PlanningError(Status.MODEL_ERROR, f"{path}: is a {model.kind!r} model checkpoint, "
                                                        f"expected a {kind!r} model (files swapped?)")
            for name, t in model.state_dict().items():
                if t.is_floating_point() and not bool(torch.isfinite(t).all()):
                    raise PlanningError(Status.MODEL_ERROR, f"{path}: tensor {name!r} holds NaN/inf values "
                                                            "(corrupt checkpoint?)")
        return cls(traj, motion, s)

    # ------------------------------------------------------------------------------------------
    def validate(self, request: MotionRequest, sdf=None) -> None:
        """Raise :class:`PlanningError` with the right :class:`Status` for a bad request."""
        s = self.settings
        if not isinstance(request, MotionRequest):
            raise PlanningError(Status.INVALID_REQUEST, "request must be a MotionRequest")
        if not math.isfinite(request.duration) or request.duration <= 0:
            raise PlanningError(Status.INVALID_REQUEST, f"duration must be > 0 s, got {request.duration}")
        if request.duration > s.max_duration + 1e-9:
            raise PlanningError(Status.INVALID_REQUEST,
                                f"duration {request.duration} s exceeds the limit {s.max_duration} s")
        if request.num_frames < s.min_frames:
            raise PlanningError(Status.INVALID_REQUEST,
                                f"duration {request.duration} s gives fewer than {s.min_frames} frames")
        if not 1 <= int(request.num_candidates) <= s.max_candidates:
            raise PlanningError(Status.INVALID_REQUEST,
                                f"num_candidates must be in 1..{s.max_candidates}, got {request.num_candidates}")
        prev = 0.0
        for k, kf in enumerate(request.keyframes):
            if kf.t <= prev:
                raise PlanningError(Status.INVALID_REQUEST,
                                    f"keyframe {k} at t={kf.t} s is not after {prev} s (keyframes must be in order)")
            if kf.t > request.duration + 1e-9:
                raise PlanningError(Status.INVALID_REQUEST,
                                    f"keyframe {k} at t={kf.t} s is past the duration {request.duration} s")
            prev = kf.t
        if sdf is not None:
            self._check_point(sdf, request.start, Status.START_OUTSIDE_MAP, Status.START_OCCUPIED, "start")
            if request.goal is not None:
                self._check_point(sdf, request.goal, Status.GOAL_OUTSIDE_MAP, Status.GOAL_OCCUPIED, "goal")
            for k, kf in enumerate(request.keyframes):
                self._check_point(sdf, kf, Status.GOAL_OUTSIDE_MAP, Status.GOAL_OCCUPIED, f"keyframe {k}")

    @staticmethod
    def _check_point(sdf, p, outside: Status, occupied: Status, what: str) -> None:
        xy = np.array([p.x, p.y], np.float64)
        if hasattr(sdf, "contains") and not bool(sdf.contains(xy)):
            raise PlanningError(outside, f"{what} ({p.x:.2f}, {p.y:.2f}) is outside the map")
        with torch.no_grad():
            d = float(sdf(torch.tensor(xy, dtype=torch.float32)))
        if d <= 0.0:
            raise PlanningError(occupied, f"{what} ({p.x:.2f}, {p.y:.2f}) is occupied "
                                          f"(inflated clearance {d:.2f} m)")

    # ------------------------------------------------------------------------------------------
    def plan(self, request: MotionRequest, sdf=None, progress: Optional[Callable[[float], None]] = None,
             should_cancel: Optional[Callable[[], bool]] = None) -> MotionResult:
        """Plan a motion; never raises for planning errors (the status says what went wrong)."""
        t0 = time.perf_counter()
        try:
            self.validate(request, sdf)
            return self._plan_segments(self._handle_long_goal(request, sdf), sdf, progress, should_cancel, t0)
        except Canceled as e:
            return MotionResult(Status.CANCELED, e.message, text=request.text,
                                timings={"total": time.perf_counter() - t0})
        except PlanningError as e:
            return MotionResult(e.status, e.message, text=getattr(request, "text", ""),
                                timings={"total": time.perf_counter() - t0})
        except (RuntimeError, ValueError) as e:  # model / shape failures
            return MotionResult(Status.MODEL_ERROR, f"{type(e).__name__}: {e}", text=request.text,
                                timings={"total": time.perf_counter() - t0})

    # -- long goals ----------------------------------------------------------------------------
    def _path_length(self, request: MotionRequest) -> float:
        pts = [(request.start.x, request.start.y)] + [(k.x, k.y) for k in request.keyframes]
        if request.goal is not None:
            pts.append((request.goal.x, request.goal.y))
        return float(sum(math.dist(a, b) for a, b in zip(pts[:-1], pts[1:])))

    def _root_bounds(self):
        """``[(mean, half_width)]`` (m) per canonical ground axis (x, z) within which the model
        that places the root can put it: its x0 clamp (``clip_x0`` normalised units, +-6 as
        published) times the root std around the data mean, less 10 %; ``None`` without a clamp."""
        m = self.traj_model if self.traj_model is not None else self.motion_model
        clip = getattr(getattr(m, "config", None), "clip_x0", None)
        if not clip:
            return None
        sp = self.traj_space if self.traj_space is not None else self.motion_space
        return [(float(sp.mean[c]), 0.9 * clip * float(sp.std[c])) for c in sp.ch_xz]

    def _reach(self) -> float:
        """How far (m) from the start the root can be placed in every direction."""
        b = self._root_bounds()
        return float("inf") if b is None else min(w - 0.9 * abs(mu) for mu, w in b)

    def _in_reach(self, request: MotionRequest, pts) -> bool:
        """Whether every point (map frame) lies within :meth:`_root_bounds` on each axis of the
        start's canonical frame (the data mean lies ahead, so the model reaches farther forward
        than backwards; ``_reach`` is the radius that holds in every direction)."""
        b = self._root_bounds()
        if b is None or len(pts) == 0:
            return True
        xz = frames.map_to_canonical(np.asarray(pts, dtype=np.float64), request.start)
        return all(bool(np.all(np.abs(xz[:, i] - mu) <= w)) for i, (mu, w) in enumerate(b))

    def _global_route(self, request: MotionRequest, sdf) -> Optional[Route]:
        """The route through the start, the keyframes and the goal: on the map's SDF when there is
        one (NO_VALID_PLAN naming the point no route reaches), else the straight polyline."""
        pts = [(request.start.x, request.start.y)] + [(k.x, k.y) for k in request.keyframes]
        if request.goal is not None:
            pts.append((request.goal.x, request.goal.y))
        if len(pts) == 1:
            return None
        if sdf is not None and hasattr(sdf, "values"):
            return plan_route(sdf, pts, has_goal=request.goal is not None)
        return Route(np.asarray(pts, np.float64), tuple(range(len(pts))))

    def _handle_long_goal(self, request: MotionRequest, sdf=None) -> list:
        """Split a request into the pieces planned one after the other: ``[(request, route, ramps)]``.

        The duration comes from the route: its length at the pace the text asks for
        (:func:`gmd_ros.route.pace_for_text`) plus the time to speed up and slow down, or the
        keyframes' own schedule up to running pace.  A request whose duration is long enough is kept;
        a shorter one is extended (up to ``max_duration``); a route longer than one plan (duration
        limit or the model's reach) is cut where it is straight and open, and each piece is a plan
        that starts where the previous one ends.
        """
        s = self.settings
        route = self._global_route(request, sdf)
        if route is None:
            return [(request, None, (True, True))]
        dist = route.length
        if not math.isfinite(dist):  # e.g. start -1e308, goal +1e308
            raise PlanningError(Status.INVALID_REQUEST, "the goal/keyframes are too far from the start "
                                                        "(the distance overflows)")
        reach = self._reach()
        in_reach = self._in_reach(request, route.points[::4])
        pace = min(pace_for_text(request.text), s.max_keyframe_speed)
        if request.keyframes:  # timed keyframes are the caller's schedule, honoured up to running pace
            pace = s.max_keyframe_speed
        need = dist / pace + (0.0 if request.keyframes else RAMP_SECONDS)
        if need <= request.duration + 1e-9 and in_reach:
            return [(request, route, (True, True))]
        if s.long_goals == "reject":
            raise PlanningError(Status.INVALID_REQUEST,
                                f"the route ({dist:.1f} m) needs {need:.1f} s at {pace:.1f} m/s "
                                f"(duration {request.duration} s) or leaves the model's reach {reach:.1f} m")
        if in_reach and need <= s.max_duration and s.long_goals == "extend":
            if not request.keyframes:
                dur = float(min(s.max_duration, math.ceil(need * 2) / 2))
                return [(replace(request, duration=dur), route, (True, True))]
            scale = need / request.duration
            kfs = tuple(replace(k, t=k.t * scale) for k in request.keyframes)
            return [(replace(request, duration=float(need), keyframes=kfs), route, (True, True))]
        if request.keyframes:
            raise PlanningError(Status.INVALID_REQUEST,
                                "keyframes too far for one plan (duration limit or model reach); "
                                "send them as separate requests")
        return self._route_segments(request, route, sdf, pace, reach)

    def _route_segments(self, request: MotionRequest, route: Route, sdf, pace: float, reach: float) -> list:
        """Cut a long route into plans of at most one window each (straight, open cut points)."""
        s = self.settings
        seg_len = min(pace * (s.max_duration - RAMP_SECONDS) * 0.9, reach)
        cuts = route.cut_points(seg_len, sdf if hasattr(sdf, "query_np") else None)
        n = len(cuts) + 1
        if n > s.max_segments:
            raise PlanningError(Status.INVALID_REQUEST, f"the route to the goal is {route.length:.1f} m long and "
                                                        f"needs {n} segments (limit {s.max_segments})")
        bounds = [0.0] + cuts + [route.length]
        segs = []
        for k in range(n):
            a, b = bounds[k], bounds[k + 1]
            last = k == n - 1
            piece = route.piece(a, b)
            ramps = (k == 0, last)
            dur = (b - a) / pace + 0.5 * RAMP_SECONDS * sum(ramps)
            dur = min(s.max_duration, math.ceil(dur * FPS) / FPS)
            goal = request.goal if last else Pose2D(*map(float, route.at(b)), float(route.heading_at(b)))
            segs.append((replace(request, goal=goal, duration=float(dur), use_goal_heading=True if not last
                                 else request.use_goal_heading,
                                 seed=None if request.seed is None else request.seed + k + 1),
                         piece, ramps))
        return segs

    def _plan_segments(self, segs, sdf, progress, should_cancel, t0) -> MotionResult:
        parts = []
        start = segs[0][0].start
        for k, (seg, route, ramps) in enumerate(segs):
            seg = replace(seg, start=start)
            sub_prog = None if progress is None else (lambda f, k=k: progress((k + f) / len(segs)))
            r = self._plan_one(seg, sdf, sub_prog, should_cancel, time.perf_counter(), route, ramps)
            if not r.ok:
                r.message = f"segment {k + 1}/{len(segs)}: {r.message}"
                return r
            parts.append(r)
            start = Pose2D(float(r.root[-1, 0]), float(r.root[-1, 1]), float(r.root[-1, 2]))
        if len(parts) == 1:
            return parts[0]
        out = MotionResult(Status.OK, f"planned in {len(parts)} segments along the route", text=segs[0][0].text)
        # each segment starts on the previous one's last frame: drop that duplicate frame
        out.joints = np.concatenate([p.joints[1 if k else 0:] for k, p in enumerate(parts)])
        out.root = np.concatenate([p.root[1 if k else 0:] for k, p in enumerate(parts)])
        out.features = np.concatenate([p.features[1 if k else 0:] for k, p in enumerate(parts)])
        for p in parts:
            for key, v in p.timings.items():
                out.timings[key] = out.timings.get(key, 0.0) + v
            for key, v in p.costs.items():
                out.costs[key] = max(out.costs.get(key, -np.inf), v) if key != "min_clearance" else \
                    min(out.costs.get(key, np.inf), v)
        out.costs["goal_error"] = parts[-1].costs.get("goal_error", 0.0)
        out.timings["total"] = time.perf_counter() - t0
        return out

    # -- one plan ------------------------------------------------------------------------------
    def _targets(self, request: MotionRequest, T: int):
        """Canonical keyframe frames/targets (goal as a keyframe at the last frame), heading goals."""
        start = request.start
        kf_frames, kf_xy, head_frames, head_yaw = [], [], [], []
        for kf in request.keyframes:
            f = min(max(kf.frame(), 1), T - 1)
            kf_frames.append(f)
            kf_xy.append((kf.x, kf.y))
            if kf.yaw is not None:
                head_frames.append(f)
                head_yaw.append(float(frames.yaw_map_to_canonical(kf.yaw, start)))
        if request.goal is not None:
            if kf_frames and kf_frames[-1] == T - 1:
                kf_frames.pop(), kf_xy.pop()
            kf_frames.append(T - 1)
            kf_xy.append((request.goal.x, request.goal.y))
            if request.use_goal_heading:
                head_frames.append(T - 1)
                head_yaw.append(float(frames.yaw_map_to_canonical(request.goal.yaw, start)))
        xz = frames.map_to_canonical(np.asarray(kf_xy, np.float64).reshape(-1, 2), start)
        return kf_frames, torch.as_tensor(xz, dtype=torch.float32), head_frames, head_yaw

    def _goal_terms(self, kf_frames, kf_xz, head_frames, head_yaw, sdf, start, trajectory=None, obstacle_mask=None):
        s = self.settings
        terms = []
        if trajectory is not None and s.trajectory_weight:
            terms.append((s.trajectory_weight, TrajectoryGoal(trajectory)))
        if kf_frames and s.keyframe_weight:
            terms.append((s.keyframe_weight, KeyframeGoal(kf_frames, kf_xz)))
        if sdf is not None and s.obstacle_weight:
            terms.append((s.obstacle_weight, ObstacleGoal(sdf, start, s.safe_distance, frames_mask=obstacle_mask)))
        if head_frames and s.heading_weight:
            terms.append((s.heading_weight, HeadingGoal(head_yaw, head_frames)))
        return WeightedSum(terms) if terms else None

    @staticmethod
    def _goal_heading_r(request, head_frames, head_yaw, T) -> Optional[float]:
        """The model's heading value r for the goal yaw (canonical), or None without a goal heading."""
        from .motion.representation import yaw_to_heading

        if request.goal is None or not request.use_goal_heading or not head_frames or head_frames[-1] != T - 1:
            return None
        return float(yaw_to_heading(np.float64(head_yaw[-1])))

    def _reference(self, kf_frames, kf_xz, T: int, start, route: Optional[Route], ramps) -> torch.Tensor:
        """The point-to-point trajectory (Sec. 5.2) imputed while t >= tau, (T, 2) canonical.

        Without a route it is the straight line through the start and the keyframes. With one (the
        global route on the map, :mod:`gmd_ros.route`) each leg follows the route between its keyframe
        times; a leg that starts (ends) the whole plan speeds up (slows down) over ``RAMP_SECONDS / 2``
        so that the walk starts and ends without a jump in speed.
        """
        line = point_to_point(kf_frames, kf_xz, T)
        if route is None or len(route.anchors) != len(kf_frames) + 1:
            return line
        arc = route.arclength[list(route.anchors)]
        ramp = int(round(0.5 * RAMP_SECONDS * FPS))
        prev, n = 0, len(kf_frames)
        for k, f in enumerate(kf_frames):
            if f > prev:
                u = ramp_profile(f - prev + 1, ramps[0] and k == 0, ramps[1] and k == n - 1, ramp)
                pts = frames.map_to_canonical(route.at(arc[k] + u * (arc[k + 1] - arc[k])), start)
                if k == 0:  # the route's first point is the start up to a few cm (segments): fade it out
                    pts = pts - pts[:1] * (1.0 - u)[:, None]
                line[prev:f + 1] = torch.as_tensor(pts, dtype=line.dtype)
            prev = f
        return line

    def _imputation(self, kf_frames, kf_xz, B, T, with_p2p: bool, tau: int, min_t: int, start=None,
                    route: Optional[Route] = None, ramps=(True, True), head_goal: Optional[float] = None):
        """Keyframes (+ the start) for t >= min_t, the p2p line (routed around obstacles on a map)
        for t >= tau (Sec. 5.2)."""
        s = self.settings
        kxz = torch.zeros(B, T, 2)
        kmask = torch.zeros(B, T, dtype=torch.bool)
        for f, p in zip(kf_frames, kf_xz):
            kxz[:, f] = p
            kmask[:, f] = True
        hmask = torch.zeros(B, T, dtype=torch.bool)
        if s.impute_start:
            kmask[:, 0] = True
            hmask[:, 0] = True
        heading = torch.zeros(B, T)
        line = None
        if with_p2p and kf_frames:
            line = self._reference(kf_frames, kf_xz, T, start, route, ramps)[None].expand(B, T, 2)
            # the first and last frames follow the reference like keyframes: the walk speeds up and
            # slows down with it (or, at a segment join, keeps its pace) instead of jumping
            r = min(int(round(0.5 * RAMP_SECONDS * FPS)), T // 4)
            for sl in (slice(0, r), slice(T - r, T)):
                kxz[:, sl] = line[:, sl]
                kmask[:, sl] = True
            if ramps[1] and head_goal is not None:
                heading[:, T - r:] = head_goal
                hmask[:, T - r:] = True
        full = torch.ones(B, T, dtype=torch.bool)

        def at(t: int):
            if line is not None and t >= tau:
                return Imputation(line, full, heading, hmask)
            if t >= min_t and (kmask.any()):
                return Imputation(kxz, kmask, heading, hmask)
            return None
        return at

    def _text(self, model, text: str, B: int):
        if not text:
            return None
        return model.encode_text([text]).to(self.device).expand(B, -1)

    def _plan_one(self, request: MotionRequest, sdf, progress, should_cancel, t0,
                  route: Optional[Route] = None, ramps=(True, True)) -> MotionResult:
        s = self.settings
        T = request.num_frames
        B = int(request.num_candidates)
        start = request.start
        g = torch.Generator()
        g.manual_seed(int(request.seed) if request.seed is not None else int(torch.seed() % (2 ** 63)))
        kf_frames, kf_xz, head_frames, head_yaw = self._targets(request, T)
        timings: dict[str, float] = {}
        n1 = s.steps_stage1 if s.two_stage else 0
        n_total = n1 + s.steps_stage2

        def prog(offset):
            if progress is None:
                return None
            return lambda k, n: progress(min(1.0, (offset + k) / n_total))

        # ---- stage 1: trajectory (lines 1-11)
        z = None
        kf_err_raw = None
        if s.two_stage:
            ta = time.perf_counter()
            goal1 = self._goal_terms(kf_frames, kf_xz, head_frames, head_yaw, sdf, start)
            gs1 = GuidanceSettings(scale=s.guidance_scale_stage1, max_step=s.max_guidance_step,
                                   dense=s.dense_guidance, min_t=s.guidance_min_t,
                                   impute_min_t=0, cfg=s.cfg_scale)
            imp1 = self._imputation(kf_frames, kf_xz, B, T, s.p2p_imputation, s.tau, s.impute_min_t, start,
                                   route, ramps, self._goal_heading_r(request, head_frames, head_yaw, T))
            goal_fn1 = None if goal1 is None else (lambda h, xz: goal1(xz, h))
            text1 = self._text(self.traj_model, request.text, B)
            z_model = guided_sample(self.traj_space, self.chain1, (B, self.traj_space.C, T), text1, goal_fn1,
                                    gs1, imp1, "sample", g, should_cancel, prog(0), self.device)
            h1, z = self.traj_space.root(z_model)
            h1 = h1.detach()
            z = smooth_path(z.detach(), s.trajectory_smoothing, keep=kf_frames)
            if kf_frames:  # what the sampler itself reached, before the keyframes are made exact
                kf_err_raw = KeyframeGoal(kf_frames, kf_xz).per_keyframe(z).max(-1).values
                if s.keyframe_snap:
                    z = snap_to_keyframes(z, kf_frames, kf_xz, s.keyframe_snap_sigma)
            timings["stage1"] = time.perf_counter() - ta

        # ---- stage 2: motion (lines 12-25)
        tb = time.perf_counter()
        if z is not None:
            goal2 = self._goal_terms([], kf_xz[:0], head_frames, head_yaw, sdf, start, trajectory=z)
            full = torch.ones(B, T, dtype=torch.bool)
            hmask = torch.zeros(B, T, dtype=torch.bool)
            hval = torch.zeros(B, T)
            if s.impute_heading:  # the trajectory model's heading for every frame
                hmask[:] = True
                hval = h1 - h1[:, :1] if s.impute_start else h1
            if s.impute_start:
                hmask[:, 0] = True
            imp_z = Imputation(z, full, hval, hmask)
            imp2 = lambda t: imp_z  # noqa: E731  (Eq. 6 at every step)
        else:  # single stage: keyframes imputed straight into the motion model (ablation)
            goal2 = self._goal_terms(kf_frames, kf_xz, head_frames, head_yaw, sdf, start)
            imp2 = self._imputation(kf_frames, kf_xz, B, T, s.p2p_imputation, s.tau, s.impute_min_t, start,
                                   route, ramps, self._goal_heading_r(request, head_frames, head_yaw, T))
        gs2 = GuidanceSettings(scale=s.guidance_scale_stage2, max_step=s.max_guidance_step,
                               dense=s.dense_guidance, min_t=s.guidance_min_t, impute_min_t=0, cfg=s.cfg_scale)
        if goal2 is not None and sdf is not None and s.body_obstacle_weight:
            goal2 = WeightedSum(list(goal2.items) + [(s.body_obstacle_weight,
                                                      BodyObstacleGoal(sdf, start, s.body_safe_distance))])
        goal_fn2 = None
        if goal2 is not None:
            goal_fn2 = lambda h, xz, joints=None: goal2(xz, h, joints)  # noqa: E731
            goal_fn2.wants_joints = goal2.needs_joints
        text2 = self._text(self.motion_model, request.text, B)
        x = guided_sample(self.motion_space, self.chain2, (B, self.motion_space.C, T), text2, goal_fn2,
                          gs2, imp2, "x0", g, should_cancel, prog(n1), self.device)
        timings["stage2"] = time.perf_counter() - tb

        # ---- selection (best of N)
        tc = time.perf_counter()
        with torch.no_grad():
            feats = self.motion_space.features(x)  # (B, T, 263)
            heading, xz = self.motion_space.root(x)
            if not torch.isfinite(feats).all():
                raise PlanningError(Status.MODEL_ERROR, "the motion model produced non-finite values")
            sel_goal = self._goal_terms(kf_frames, kf_xz, head_frames, head_yaw, sdf, start)
            terms = sel_goal.terms(xz, heading) if sel_goal is not None else {}
            total = sel_goal(xz, heading) if sel_goal is not None else torch.zeros(B)
            if kf_frames:
                kf_err = KeyframeGoal(kf_frames, kf_xz).per_keyframe(xz).max(-1).values
            else:
                kf_err = torch.zeros(B)
            if kf_err_raw is None:
                kf_err_raw = kf_err
            clearance, body_clear = self._clearances(feats, xz, sdf, start)
            collides = (clearance <= s.collision_margin) | (body_clear <= 0.0)
            misses = torch.maximum(kf_err, kf_err_raw) > s.goal_tolerance  # no snap by more than that
            valid = ~(collides | misses)
            rank = total + 1e6 * (~valid).float() + 1e3 * collides.float()
            order = [int(b) for b in torch.argsort(rank)]
        timings["select"] = time.perf_counter() - tc

        # the delivered joints (after the clean-up) are checked too; the first that passes is the plan
        for best in order:
            out = self._deliver(feats[best], xz[best], heading[best], start, sdf, T, timings)
            delivered_hit = out["body_clear"] is not None and out["body_clear"] <= 0.0
            if bool(valid[best]) and not delivered_hit:
                break
        else:
            best = order[0]
            out = self._deliver(feats[best], xz[best], heading[best], start, sdf, T, timings)
        costs = {k: float(v[best]) for k, v in terms.items()}
        costs.update(total=float(total[best]), goal_error=float(kf_err[best]),
                     goal_error_sampled=float(kf_err_raw[best]),
                     min_clearance=float(clearance[best]), min_body_clearance=float(body_clear[best]),
                     valid_candidates=float(valid.sum()), colliding_candidates=float(collides.sum()),
                     foot_skating_raw=out["skate_raw"], foot_skating=out["skate"], foot_support=out["support"])
        timings["total"] = time.perf_counter() - t0
        delivered_hit = out["body_clear"] is not None and out["body_clear"] <= 0.0
        if not bool(valid[best]) or delivered_hit:
            if bool(collides[best]) or delivered_hit:
                why = "collides with an obstacle" if clearance[best] <= s.collision_margin else \
                    f"has a joint in an occupied cell ({float(min(body_clear[best], out['body_clear'] or 0)):.2f} m)"
            else:
                why = f"misses the goal by {float(max(kf_err[best], kf_err_raw[best])):.2f} m (> {s.goal_tolerance} m)"
            # a failed plan carries no trajectory: nothing a client could execute by mistake
            return MotionResult(Status.NO_VALID_PLAN, f"no valid candidate out of {B}: the best {why}",
                                timings=timings, costs=costs, text=request.text)
        msg = f"planned {T} frames, best of {B} (goal error {float(kf_err[best]):.3f} m)"
        return MotionResult(Status.OK, msg, joints=out["joints"], root=out["root"], features=out["features"],
                            timings=timings, costs=costs, text=request.text)

    @staticmethod
    def _clearances(feats, xz, sdf, start):
        """Per candidate: the root's least inflated clearance, and the least raw clearance of any
        joint's horizontal position (occupied cells are <= 0), both in metres."""
        from .motion.representation import features_to_joints

        B = xz.shape[0]
        if sdf is None:
            inf = torch.full((B,), float("inf"))
            return inf, inf
        root = sdf(frames.canonical_to_map(xz, start)).min(-1).values
        joints = features_to_joints(feats, absolute=True)  # (B, T, 22, 3) canonical, y up
        ground = joints[..., [0, 2]].reshape(B, -1, 2)
        body = (sdf(frames.canonical_to_map(ground, start)) + float(getattr(sdf, "inflation", 0.0))).min(-1).values
        return root, body

    def _deliver(self, feats, xz, heading, start, sdf, T, timings) -> dict:
        """One candidate as the user receives it: joints after the foot clean-up, in the map frame."""
        from .motion.cleanup import clean_motion
        from .motion.metrics import foot_contact_shares, foot_skating_ratio
        from .motion.representation import features_to_joints, heading_to_yaw

        s = self.settings
        f = feats.cpu().numpy().astype(np.float32)
        joints_c = features_to_joints(f, absolute=True)
        skate_raw = float(foot_skating_ratio(joints_c)) if T >= 2 else 0.0
        if s.foot_cleanup:
            tf = time.perf_counter()
            joints_c = clean_motion(joints_c, method=s.foot_cleanup_method)
            timings["cleanup"] = timings.get("cleanup", 0.0) + time.perf_counter() - tf
        joints = frames.canonical_points_to_map(np.asarray(joints_c, np.float64), start).astype(np.float32)
        xy = frames.canonical_to_map(xz.cpu().numpy().astype(np.float64), start)
        yaw = frames.yaw_canonical_to_map(np.asarray(heading_to_yaw(heading.cpu().numpy()), np.float64), start)
        body_clear = None
        if sdf is not None and hasattr(sdf, "query_np"):
            body_clear = float(sdf.query_np(joints[..., :2].reshape(-1, 2).astype(np.float64)).min() + sdf.inflation)
        return dict(joints=joints, features=f,
                    root=np.concatenate([xy, np.asarray(yaw).reshape(-1, 1)], -1).astype(np.float32),
                    skate_raw=skate_raw, skate=float(foot_skating_ratio(joints_c)) if T >= 2 else 0.0,
                    support=float(foot_contact_shares(joints_c)["support"]) if T >= 2 else 1.0,
                    body_clear=body_clear)

