"""The two stages of Algorithm 1 on a :class:`~gmd_ros.planning.problem.PlanProblem`.

Stage 1 (lines 1-11): the trajectory model samples the root with guidance toward the goal (Eq. 2;
dense, Eq. 7, for keyframe requests) and keyframe imputation on the sample (Eq. 3), the p2p route while t >= tau (Sec. 5.2);
the path is then smoothed, walked at its route's pace and snapped to the keyframes.  Stage 2 (lines 12-25): the
motion model imputes that trajectory into its x0 prediction (Eq. 6) with masked guidance (Eq. 9-10).  Without
stage 1 (the single-stage ablation) the motion model imputes the keyframes and the p2p route into
its x0 prediction itself.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable, Optional, Union

import numpy as np
import torch

from ..models.trajectory_condition import trajectory_condition
from ..diffusion.sampling import Denoiser, Imputation, Imputer, ModelSpace, SampleImputer, X0Imputer, guided_sample
from ..motion.cleanup import continue_tail, smooth_path, snap_to_keyframes
from ..maps import DistanceMap
from ..route import retime
from .facing import FacingImputer, FacingSettings
from .footsteps import leading_foot, toe_stances
from .problem import PlanProblem
from .settings import PlannerSettings, Stage1Settings, Stage2Settings

__all__ = ["Trajectory", "TrajectoryStage", "MotionStage"]

Callback = Optional[Callable[[int, int], None]]

# Stage 1's path: Gaussian smoothing (sigma in frames, the keyframes kept), and the frames over which
# the keyframe snap's correction fades.
PATH_SMOOTHING = 1.5
SNAP_SIGMA = 6.0
# A path whose end is free (PlanProblem.free_end): its last FREE_END_TAIL frames continue the curve
# through the FREE_END_FIT frames before them (motion.cleanup.continue_tail).
FREE_END_TAIL, FREE_END_FIT = 3, 8
FACING = FacingSettings()  # stage 2's facing imputation (gmd_ros.planning.facing)


@dataclass
class Trajectory:
    """Stage 1's output: ground path ``xz`` (B, T, 2) canonical metres (smoothed, snapped),
    ``heading`` r (B, T), and ``keyframe_error`` (B,) what the sampler reached before the snap
    (None without keyframes)."""

    xz: torch.Tensor
    heading: torch.Tensor
    keyframe_error: Optional[torch.Tensor]


def _travel_heading(path: torch.Tensor) -> torch.Tensor:
    """(B,) the model's heading value r of the direction from a path's first to its last point."""
    from ..motion.representation import yaw_to_heading

    d = path[:, -1] - path[:, 0]
    # canonical (x, z) -> local ROS yaw: x_ros = z, y_ros = x
    return yaw_to_heading(torch.atan2(d[:, 0], d[:, 1]))


class _Stage:
    def __init__(self, model, stage: Union[Stage1Settings, Stage2Settings], settings: PlannerSettings, device, use_projection=True):
        self.model = model.to(device).eval()
        self.space = ModelSpace(self.model, use_projection=use_projection)
        self.stage, self.settings, self.device = stage, settings, device
        self._chains: dict = {}

    def route_led(self, problem: PlanProblem) -> bool:
        """Whether the problem's route leads its path: a goal without keyframes of its own, its route
        (on the map, else the straight line) imputed as the p2p reference (Sec. 5.2)."""
        return problem.route_led and self.settings.ablation.p2p_imputation

    def shares_path(self, problem: PlanProblem) -> bool:
        """Whether this stage samples one path for all the problem's candidates (stage 1 only)."""
        return False

    def takes_shortcuts(self, problem: PlanProblem) -> bool:
        """Whether this stage takes a shortcut for speed on the problem when it is
        :attr:`~PlanProblem.quick`: guidance only at high noise, or one path for all candidates."""
        return bool(self.stage.cfg_min_t) or self.shares_path(problem)

    def line_tau(self, problem: PlanProblem) -> Optional[int]:
        """The original t down to which this stage imputes the problem's p2p line (the route, or the
        line through its keyframes; Sec. 5.2), or None when it imputes none."""
        if not (self.settings.ablation.p2p_imputation and problem.kf_frames):
            return None
        return 0 if problem.follow_route else self.settings.imputation.tau

    def chain(self, problem: PlanProblem):
        """The respaced chain this stage samples the problem with (its settings' ``timesteps``)."""
        kept = tuple(self.stage.timesteps(self.model.schedule.T, self.route_led(problem), self.line_tau(problem)))
        if kept not in self._chains:
            self._chains[kept] = self.model.schedule.respace(kept)
        return self._chains[kept]

    def steps(self, problem: PlanProblem) -> int:
        """The respaced steps this stage samples the problem with."""
        return len(self.chain(problem))

    def _sample(self, problem: PlanProblem, goal, imputer, callback: Callback, traj_cond=None) -> torch.Tensor:
        text = problem.request.text
        emb = self.model.encode_text([text]).to(self.device).expand(problem.num_candidates, -1) if text else None
        shape = (problem.num_candidates, self.space.C, problem.num_frames)
        x_T = torch.randn(shape, generator=problem.generator).to(self.device)
        guidance = self.stage.guidance_for(bool(problem.request.keyframes))
        chain = self.chain(problem)
        cfg_min_t = self.stage.cfg_min_t if problem.quick else 0
        denoiser = Denoiser(self.space, emb, self.stage.cfg, traj_cond, cfg_min_t)
        return guided_sample(denoiser, x_T, chain, goal=goal,
                             guidance=guidance, imputer=imputer, callback=callback,
                             generator=problem.generator, averaging=self.stage.averaging)

    def keyframe_imputer(self, problem: PlanProblem, sdf: Optional[DistanceMap], kind=SampleImputer) -> Imputer:
        """Keyframes (and the start) for t >= min_t, the p2p route for t >= tau (Sec. 5.2), imputed
        into the sample (``SampleImputer``, Eq. 3) or into x0 (``X0Imputer``, Eq. 5/6)."""
        imp = self.settings.imputation
        B, T = problem.num_candidates, problem.num_frames
        kxz = torch.zeros(B, T, 2)
        kmask = torch.zeros(B, T, dtype=torch.bool)
        for f, p in zip(problem.kf_frames, problem.kf_xz):
            kxz[:, f] = p
            kmask[:, f] = True
        hmask = torch.zeros(B, T, dtype=torch.bool)
        if imp.start:
            kmask[:, 0] = True
            hmask[:, 0] = True
        heading = torch.zeros(B, T)
        line, tau = None, self.line_tau(problem)
        if tau is not None:
            ref = problem.reference()[None].expand(B, T, 2)
            if problem.route is not None:
                # the first and last frames follow the reference like keyframes: the walk speeds up
                # and slows down with it (or keeps its pace into the next piece) instead of jumping
                r = problem.ramp_frames
                for sl in (slice(0, r), slice(T - r, T)):
                    kxz[:, sl], kmask[:, sl] = ref[:, sl], True
                goal_r = problem.goal_heading(_travel_heading(ref[:, T - r - 1:]))
                if goal_r is not None:
                    heading[:, T - r:], hmask[:, T - r:] = goal_r[:, None], True
            line = Imputation(ref, torch.ones(B, T, dtype=torch.bool), heading, hmask)
        return kind(self.space, Imputation(kxz, kmask, heading, hmask), line, imp.tau if tau is None else tau, imp.min_t)


class TrajectoryStage(_Stage):
    """Algorithm 1, lines 1-11, plus the path post-processes: smoothing (PATH_SMOOTHING), the route's
    pace (``route.retime``) and ``post.keyframe_snap`` (SNAP_SIGMA)."""

    def __init__(self, model, settings: PlannerSettings, device):
        super().__init__(model, settings.stage1, settings, device)

    def shares_path(self, problem: PlanProblem) -> bool:
        return self.stage.shared_route and problem.num_candidates > 1 and self.route_led(problem)

    def run(self, problem: PlanProblem, sdf: Optional[DistanceMap] = None, callback: Callback = None) -> Trajectory:
        B = problem.num_candidates
        if problem.quick and self.shares_path(problem):
            # one path for every candidate: the route leads it; stage 2 draws the candidates apart
            one = self.run(replace(problem, num_candidates=1), sdf, callback)
            return Trajectory(one.xz.expand(B, -1, -1).contiguous(), one.heading.expand(B, -1).contiguous(),
                              None if one.keyframe_error is None else one.keyframe_error.expand(B).contiguous())
        goal = problem.goal(self.settings.goals, sdf)
        z_model = self._sample(problem, goal, self.keyframe_imputer(problem, sdf), callback)
        xz, heading = self.space.root(z_model)
        xz = xz.detach()
        if problem.free_end:
            xz = continue_tail(xz, FREE_END_TAIL, FREE_END_FIT)
        xz = smooth_path(xz, PATH_SMOOTHING, keep=problem.kf_frames)
        if problem.route is not None:  # the path's shape, the route's pace
            xz = retime(xz, problem.kf_frames, problem.ramps, problem.ramp_frames, problem.coast_frames(), problem.holds)
        err = problem.keyframe_error(xz) if problem.kf_frames else None  # the sampler's own miss
        frames_, targets = [], []
        if self.settings.imputation.start:  # the plan starts exactly at the start pose
            frames_, targets = [0], [torch.zeros(1, 2)]
        if problem.kf_frames and self.settings.post.keyframe_snap:
            frames_, targets = frames_ + list(problem.kf_frames), targets + [problem.kf_xz]
        if frames_:
            xz = snap_to_keyframes(xz, frames_, torch.cat(targets), SNAP_SIGMA, pin_start=False)
        return Trajectory(xz, heading.detach(), err)


class MotionStage(_Stage):
    """Algorithm 1, lines 12-25 (or the single-stage ablation when ``trajectory`` is None)."""

    def __init__(self, model, settings: PlannerSettings, device):
        super().__init__(model, settings.stage2, settings, device,
                         use_projection=settings.ablation.emphasis_projection)

    def line_tau(self, problem: PlanProblem) -> Optional[int]:
        """Stage 2 imputes stage 1's trajectory, a line only in the single-stage ablation."""
        return None if self.settings.ablation.two_stage else super().line_tau(problem)

    def run(self, problem: PlanProblem, trajectory: Optional[Trajectory], sdf: Optional[DistanceMap] = None,
            callback: Callback = None) -> torch.Tensor:
        """x_0 of the motion model, (B, C, T) model space."""
        if trajectory is None:
            goal = problem.goal(self.settings.goals, sdf)
            return self._sample(problem, goal, self.keyframe_imputer(problem, sdf, X0Imputer), callback)
        goal = problem.goal(self.settings.goals, sdf, keyframes=False, trajectory=trajectory.xz, body=True)
        target = self._trajectory_target(problem, trajectory)
        cond = None
        if self.model.takes_trajectory:  # the path also goes in clean (models/trajectory_condition.py)
            stances = self._footsteps(trajectory, problem.lead_in) if self.model.takes_contacts else None
            cond = trajectory_condition(self.model, target.xz.to(self.device), target.mask.to(self.device),
                                        None if stances is None else stances.to(self.device))
        # the heading at every frame, through the start and the requested headings
        pins = dict(zip(problem.head_frames, problem.head_yaw))
        if self.settings.imputation.start:
            pins[0] = 0.0
        imputer = FacingImputer(self.space, target, FACING, pins=pins)
        return self._sample(problem, goal, imputer, callback, cond)  # the path at every step

    @staticmethod
    def _footsteps(trajectory: Trajectory, lead_in=None) -> torch.Tensor:
        """(B, T, 2) the toes' stance frames of footsteps planned on each stage-1 path; a plan that
        continues a motion (``lead_in``) steps first with the foot that motion would move next."""
        xz, heading = trajectory.xz.cpu().numpy(), trajectory.heading.cpu().numpy()
        lead = leading_foot(np.asarray(lead_in)[0]) if lead_in is not None else None
        return torch.as_tensor(np.stack([toe_stances(p, h, lead=lead) for p, h in zip(xz, heading)]))

    def _trajectory_target(self, problem: PlanProblem, trajectory: Trajectory) -> Imputation:
        """Eq. 6's ``P_z^x z*``: the stage-1 ground path at every frame and the start heading (the
        facing imputation adds the heading along the path, turning to the goal heading at its end)."""
        B, T = problem.num_candidates, problem.num_frames
        hmask = torch.zeros(B, T, dtype=torch.bool)
        hval = torch.zeros(B, T)
        if self.settings.imputation.start:
            hmask[:, 0] = True
        pose = pose_mask = None
        if problem.lead_in is not None:  # the whole body of the motion this plan continues, its first frames
            lead = torch.as_tensor(np.asarray(problem.lead_in)[:T], dtype=torch.float32)
            pose = torch.zeros(T, lead.shape[1])
            pose[:len(lead)] = lead
            pose_mask = torch.zeros(T, dtype=torch.bool)
            pose_mask[:len(lead)] = True
        return Imputation(trajectory.xz, torch.ones(B, T, dtype=torch.bool), hval, hmask, pose, pose_mask)
