"""GMD's two-stage guided motion diffusion (Algorithm 1) behind ``Planner.plan(request)``.

A request is validated, split when its goal is too far for one plan
(:mod:`gmd_ros.planning.long_goals`), turned into a :class:`~gmd_ros.planning.problem.PlanProblem`
and planned: the trajectory stage, the motion stage (:mod:`gmd_ros.planning.stages`), best of N
and the map-frame result (:mod:`gmd_ros.planning.best_of`).  ``N`` candidates run as one batch.
Everything the caller sees is in the map frame (``gmd_ros.frames`` does every conversion).
"""
from __future__ import annotations

import logging
import math
import time
from dataclasses import replace
from typing import Callable, Optional

import numpy as np
import torch

from . import frames
from .diffusion.sampling import Canceled
from .motion.body import continued_features, in_motion
from .maps import DistanceMap
from .models.loading import load_models
from .planning.long_goals import PlanPiece, Reach, merge_segments, split_request
from .planning.problem import PlanProblem, check_on_map
from .planning.best_of import select, to_result
from .planning.settings import PlannerSettings, load_settings
from .planning.stages import MotionStage, TrajectoryStage
from .planning.turns import TURN_BACK, route_turns, turn_seconds
from .types import FPS, MotionRequest, MotionResult, PlanningError, Pose2D, Status

__all__ = ["PlannerSettings", "Planner", "load_settings", "text_overruled_note"]

_log = logging.getLogger(__name__)

Progress = Optional[Callable[[float, str], None]]  # (fraction, stage)
ShouldCancel = Optional[Callable[[], bool]]


def text_overruled_note(request: MotionRequest) -> str:
    """The result message's note when the request's text asks the body to stay in place
    (:func:`gmd_ros.text_checks.asks_to_stand`) but its goal or a keyframe lies farther from the
    start than a standing body drifts (``text_checks.STAND_DRIFT``): the geometry wins (the plan
    goes there) and the note says so; "" otherwise."""
    from .text_checks import STAND_DRIFT, asks_to_stand
    targets = ([("the goal", request.goal)] if request.goal is not None else []) + \
        [(f"keyframe {k}", kf) for k, kf in enumerate(request.keyframes)]
    if not targets or not asks_to_stand(request.text):
        return ""
    far = max(((name, math.hypot(p.x - request.start.x, p.y - request.start.y)) for name, p in targets),
              key=lambda x: x[1])
    if far[1] <= STAND_DRIFT:
        return ""
    return (f"; the text asks to stay in place, overruled by {far[0]} {far[1]:.2f} m away "
            f"(the plan goes there)")


class Planner:
    """``Planner(traj_model, motion_model, settings).plan(request, sdf) -> MotionResult``."""

    def __init__(self, traj_model, motion_model, settings: Optional[PlannerSettings] = None):
        self.settings = settings or PlannerSettings()
        self.settings.validate()
        s = self.settings
        self.device = torch.device(s.models.device)
        if s.ablation.two_stage and traj_model is None:
            raise ValueError("two-stage planning needs a trajectory model")
        if motion_model is None:
            raise ValueError("a motion model is required")
        self.trajectory_stage = TrajectoryStage(traj_model, s, self.device) if traj_model is not None else None
        self.motion_stage = MotionStage(motion_model, s, self.device)
        placer = self.trajectory_stage or self.motion_stage
        self.reach = Reach(placer.model, placer.space)
        self.frame_step = math.lcm(*(_frame_step(st.model) for st in (self.trajectory_stage, self.motion_stage)
                                     if st is not None))

    @property
    def traj_model(self):
        return self.trajectory_stage.model if self.trajectory_stage is not None else None

    @property
    def motion_model(self):
        return self.motion_stage.model

    # ------------------------------------------------------------------------------------------
    @classmethod
    def from_default(cls, settings: Optional[PlannerSettings] = None, model_dir: Optional[str] = None):
        """The checkpoints of :func:`gmd_ros.models.loading.model_dir` (``model_dir``,
        ``$GMD_ROS_MODELS``, ``settings.models.dir``)."""
        return cls.from_files(None, None, settings, model_dir)

    @classmethod
    def from_files(cls, trajectory_path: Optional[str], motion_path: Optional[str],
                   settings: Optional[PlannerSettings] = None, model_dir: Optional[str] = None):
        """Load two checkpoints; ``None`` takes that model from the model folder.

        A missing, truncated, corrupt or swapped file raises PlanningError(MODEL_ERROR) naming it."""
        s = settings or PlannerSettings()
        traj, motion = load_models(s.models, trajectory_path, motion_path, folder=model_dir,
                                   with_trajectory=s.ablation.two_stage)
        return cls(traj, motion, s)

    def warmup(self, text: str = "a person walks forward", num_candidates: int = 1,
               duration: float = 2.0) -> MotionResult:
        """Load what the first request would load lazily (the text encoder of each stage) and run
        one small plan (``num_candidates``, ``duration`` s, no map, two steps per stage, any goal
        error accepted) on the same models, so that the first real request costs what later ones
        do.  Returns that plan's result; raises :class:`PlanningError` when it fails."""
        for stage in (self.trajectory_stage, self.motion_stage):
            if stage is not None:
                stage.model.encode_text([text])
        request = MotionRequest(text=text, goal=Pose2D(1.0, 0.0, 0.0), duration=duration,
                                num_candidates=num_candidates, seed=0)
        # the same models and shapes, two steps per stage: the first-call costs without a full plan
        s = self.settings
        quick = Planner(self.trajectory_stage.model if self.trajectory_stage is not None else None,
                        self.motion_stage.model,
                        s.updated({"stage1.steps": min(2, s.stage1.steps), "stage2.steps": min(2, s.stage2.steps),
                                   "selection.goal_tolerance": 1e6}))
        result = quick.plan(request)
        if not result.ok:
            raise PlanningError(result.status, f"warm-up plan failed: {result.message}")
        return result

    # ------------------------------------------------------------------------------------------
    def validate(self, request: MotionRequest, sdf: Optional[DistanceMap] = None) -> None:
        """Raise :class:`PlanningError` with the right :class:`Status` for a bad request."""
        if not isinstance(request, MotionRequest):
            raise PlanningError(Status.INVALID_REQUEST, "request must be a MotionRequest")
        request.validate(self.settings.limits)
        if sdf is not None:
            check_on_map(request, sdf)

    def plan(self, request: MotionRequest, sdf: Optional[DistanceMap] = None, progress: Progress = None,
             should_cancel: ShouldCancel = None, on_segment: Optional[Callable[[MotionResult], None]] = None
             ) -> MotionResult:
        """Plan a motion; never raises: the status says what went wrong (MODEL_ERROR for a model or
        checkpoint fault, UNKNOWN with the traceback logged for a bug in the planner itself).

        ``progress(fraction, stage)``: the share of denoising steps done and the running stage,
        "trajectory" or "motion". ``should_cancel()``: asked before every denoising step and before
        the selection; True ends the plan CANCELED.  ``on_segment(motion)``: a request planned in
        segments along its route hands over the motion of its segments so far after each but the
        last; the whole motion, if it comes, begins with exactly those frames."""
        t0 = time.perf_counter()
        try:
            self.validate(request, sdf)
            parts = [self._whole_steps(p) for p in split_request(request, self.settings.limits, self.reach, sdf)]
            lead_in = None
            if request.lead_in is not None:
                lead_in = continued_features(request.lead_in, request.start)
                # a walk taken over keeps its pace (no start ramp) and curves onto its new route,
                # unless that route turns back (beyond TURN_BACK): then it slows and turns first
                if in_motion(request.lead_in[:2]) and \
                        route_turns(parts[0].request, parts[0].route)[0] <= turn_seconds(TURN_BACK):
                    parts[0] = replace(parts[0], ramps=(False, parts[0].ramps[1]))
            if len(parts) > 1:
                result = self._plan_segments(parts, sdf, progress, should_cancel, t0, lead_in, on_segment)
            else:
                result = self._plan_one(parts[0], sdf, progress, should_cancel, t0, lead_in)
            if result.ok:
                result.message += text_overruled_note(request)
            return result
        except Canceled as e:
            return MotionResult(Status.CANCELED, e.message, text=request.text,
                                timings={"total": time.perf_counter() - t0})
        except PlanningError as e:
            return MotionResult(e.status, e.message, text=getattr(request, "text", ""),
                                timings={"total": time.perf_counter() - t0})
        except Exception as e:  # noqa: BLE001 -- a bug in this code: UNKNOWN, the traceback logged
            _log.exception("planning failed with an internal error")
            return MotionResult(Status.UNKNOWN, f"internal error: {type(e).__name__}: {e}",
                                text=getattr(request, "text", ""), timings={"total": time.perf_counter() - t0})

    def _whole_steps(self, piece: PlanPiece) -> PlanPiece:
        """The piece with its frame count rounded up to a multiple of :attr:`frame_step` (down where
        that would pass the duration limit)."""
        T, m = piece.request.num_frames, self.frame_step
        if T % m == 0:
            return piece
        up = -(-T // m) * m
        if up / FPS > self.settings.limits.max_duration + 1e-9:
            up = T // m * m
        return replace(piece, request=replace(piece.request, duration=up / FPS))

    def _plan_segments(self, pieces, sdf: Optional[DistanceMap], progress: Progress, should_cancel: ShouldCancel, t0,
                       lead_in=None, on_segment=None) -> MotionResult:
        """The pieces one after the other, each starting where the last one ends and continuing its
        whole body there (its first frame imputed from the last one's delivered last frame; the
        first piece's from ``lead_in``, the features of the motion the request continues); after
        each but the last, ``on_segment`` gets the pieces so far merged."""
        parts = []
        start = pieces[0].request.start
        for k, piece in enumerate(pieces):
            piece = replace(piece, request=replace(piece.request, start=start))
            sub_prog = None if progress is None else \
                (lambda f, stage, k=k: progress((k + f) / len(pieces), stage))
            r = self._plan_one(piece, sdf, sub_prog, should_cancel, time.perf_counter(), lead_in)
            if not r.ok:
                r.message = f"segment {k + 1}/{len(pieces)}: {r.message}"
                return r
            parts.append(r)
            start = Pose2D(float(r.root[-1, 0]), float(r.root[-1, 1]), float(r.root[-1, 2]))
            lead_in = continued_features(r.joints[-2:], start)
            if on_segment is not None and k < len(pieces) - 1:
                so_far = merge_segments(parts, pieces[0].request.text)
                so_far.timings["total"] = time.perf_counter() - t0
                on_segment(so_far)
        out = merge_segments(parts, pieces[0].request.text)
        out.timings["total"] = time.perf_counter() - t0
        return out

    @staticmethod
    def _callback(progress: Progress, should_cancel: ShouldCancel, offset: int, n_total: int, stage: str):
        """``guided_sample``'s callback: report the share of steps done and the stage ("trajectory" or
        "motion"), then cancel before a step."""
        def callback(k: int, n: int) -> None:
            if progress is not None and k > 0:
                progress(min(1.0, (offset + k) / n_total), stage)
            if should_cancel is not None and k < n and should_cancel():
                raise Canceled("planning canceled")
        return callback

    def _plan_one(self, piece: PlanPiece, sdf: Optional[DistanceMap], progress: Progress, should_cancel: ShouldCancel,
                  t0: float, lead_in=None) -> MotionResult:
        """One plan.  When every candidate collides: the same batch once more without the stages'
        shortcuts for speed (:attr:`PlanProblem.quick`: a path per candidate, classifier-free
        guidance at every step), if it took any; then one repair: a new batch of twice the
        candidates whose trajectory follows the route's reference at every denoising step (imputed
        down to t = 0 instead of tau)."""
        coast = self._coast(piece, sdf)
        problem = PlanProblem.from_request(piece.request, piece.route, piece.ramps, coast, lead_in)
        result = self._algorithm1(problem, sdf, progress, should_cancel, t0)
        if result.status == Status.NO_VALID_PLAN and sdf is not None and self._took_shortcuts(problem):
            again = PlanProblem.from_request(piece.request, piece.route, piece.ramps, coast, lead_in)
            again.careful = True
            first = result.timings.get("total", 0.0)
            result = self._algorithm1(again, sdf, progress, should_cancel, t0)
            result.timings["first_try"] = first
            if result.ok:
                result.message += " (planned again: every candidate on its own path)"
                return result
        if result.status == Status.NO_VALID_PLAN and problem.route is not None and sdf is not None \
                and self.settings.ablation.p2p_imputation and self.settings.imputation.tau > 0:
            seed = None if piece.request.seed is None else piece.request.seed + 7919
            more = min(2 * int(piece.request.num_candidates), self.settings.limits.max_candidates)
            retry = PlanProblem.from_request(replace(piece.request, seed=seed, num_candidates=more),
                                             piece.route, piece.ramps, coast, lead_in)
            retry.follow_route = True
            repaired = self._algorithm1(retry, sdf, progress, should_cancel, t0)
            repaired.timings["first_try"] = result.timings.get("first_try", 0.0) + result.timings.get("total", 0.0)
            if repaired.ok:
                repaired.message += " (repaired: the trajectory follows the route)"
            return repaired
        return result

    def _took_shortcuts(self, problem: PlanProblem) -> bool:
        """Whether Algorithm 1 on ``problem`` took a shortcut for speed that a second try leaves out."""
        return any(s is not None and s.takes_shortcuts(problem) for s in (self.trajectory_stage, self.motion_stage))

    def _coast(self, piece: PlanPiece, sdf: Optional[DistanceMap]) -> Optional[float]:
        """Metres a walk may coast on past its last keyframe: as far as the map is free beyond
        ``goals.safe_distance`` in the route's end direction; None when it stands there (a goal or no
        keyframe)."""
        req = piece.request
        if req.goal is not None or not req.keyframes or piece.route is None:
            return None
        longest = 0.5 * self.settings.limits.max_keyframe_speed * req.duration
        return piece.route.run_out(sdf, self.settings.goals.safe_distance, longest)

    def _algorithm1(self, problem: PlanProblem, sdf: Optional[DistanceMap], progress: Progress, should_cancel: ShouldCancel,
                    t0: float) -> MotionResult:
        """Algorithm 1 on one problem: trajectory stage, motion stage, best of N, the result."""
        s = self.settings
        n1 = self.trajectory_stage.steps(problem) if s.ablation.two_stage else 0
        n_total = n1 + self.motion_stage.steps(problem)
        timings: dict[str, float] = {}
        trajectory = None
        if s.ablation.two_stage:
            ta = time.perf_counter()
            cb1 = self._callback(progress, should_cancel, 0, n_total, "trajectory")
            trajectory = self.trajectory_stage.run(problem, sdf, cb1)
            timings["stage1"] = time.perf_counter() - ta
        tb = time.perf_counter()
        cb2 = self._callback(progress, should_cancel, n1, n_total, "motion")
        x = self.motion_stage.run(problem, trajectory, sdf, cb2)
        timings["stage2"] = time.perf_counter() - tb
        if should_cancel is not None and should_cancel():  # after the last step: before the selection
            raise Canceled("planning canceled")
        tc = time.perf_counter()
        best = select(problem, self.motion_stage.space, x, sdf, s,
                      trajectory.keyframe_error if trajectory is not None else None)
        timings["select"] = time.perf_counter() - tc
        return to_result(problem, best, s, timings, t0, sdf)


def _frame_step(model) -> int:
    """The frame counts ``model`` runs on unpadded: a U-Net trained on whole windows (no fixed
    ``pad_to``) has never seen padded frames, and its last frames before them blow up (a knee metres
    from the pelvis); one padded to a fixed length is trained with the padding."""
    cfg = model.net.cfg
    return 1 if cfg.pad_to is not None else int(cfg.frame_multiple)
