"""Planner settings grouped by concern (``config/planner.yaml`` documents every key).

``PlannerSettings(stage1, stage2, ablation, imputation, goals, selection, limits, post, models)``;
each stage is ``StageSettings(steps, cfg, guidance)`` and its ``guidance`` is the
:class:`~gmd_ros.diffusion.sampling.GuidanceSettings` that the sampler takes as it is.

A setting has a dotted name, ``group.key`` (``stage1.guidance.scale``): :func:`load_settings`
reads the grouped YAML, :meth:`PlannerSettings.updated` takes changes by dotted name or as nested
dicts, :func:`flatten` lists every leaf by its dotted name (the node's ROS parameters).
"""
from __future__ import annotations

import dataclasses
import os
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional

from ..diffusion.sampling import GuidanceSettings, X0Averaging
from .facing import FacingSettings
from ..diffusion.schedule import set_below, space_timesteps, thin_above
from ..models.loading import ModelSettings, share_file

__all__ = ["StageSettings", "AblationSettings", "ImputationSettings", "GoalSettings", "SelectionSettings",
           "LimitSettings", "PostSettings", "PlannerSettings", "load_settings", "flatten", "unflatten",
           "settings_from_dict", "default_config_path", "fixed_steps"]


SPACINGS = ("even", "quad", "rquad")


@dataclass
class StageSettings:
    """One stage of Algorithm 1: respaced steps, classifier-free guidance weight, goal guidance.
    ``spacing``: how the ``steps`` lie over the T original ones: ``even``, ``quad`` (dense at low
    noise) or ``rquad`` (dense at high noise; :func:`~gmd_ros.diffusion.schedule.space_timesteps`).
    ``dense_keyframes_only``: with ``guidance.dense`` on, a request without keyframes of its own (a
    goal, which the route or the p2p line already leads to) is guided w.r.t. x0 instead, without the
    backward pass through the denoiser.  ``route_steps``: at most this many respaced steps for a
    request that its route leads (a goal without keyframes of its own; the route on the map, else
    the straight line), None = ``steps`` always: the route is imputed while t >= ``imputation.tau``,
    which the steps above tau only repeat.  ``line_steps``: any other request whose p2p line is
    imputed (the line through its keyframes) keeps at most this many of its ``steps`` at or above
    tau (:func:`~gmd_ros.diffusion.schedule.thin_above`): above tau the line replaces the sampled
    path and only the heading moves; None = all ``steps``.  ``line_below``: such a request's steps
    below tau are 0 and these original steps (those of them below tau;
    :func:`~gmd_ros.diffusion.schedule.set_below`).  The last x0 comes from the lowest of them, so
    keep them at or above ``imputation.min_t`` and this stage's ``guidance.min_t``, where the
    keyframes are imputed and guided (a step below them doubles the keyframe error); None = the steps of ``steps`` below tau.  ``x0_average``: the x0 of the
    steps below ``x0_average.below_t`` as the mean of ``x0_average.copies`` predictions
    (:class:`~gmd_ros.diffusion.sampling.X0Averaging`; 1 copy = the plain prediction).
    ``footsteps``: stage 2 gives a motion model with the contact condition the toes' stance frames
    of footsteps planned on stage 1's path (:func:`~gmd_ros.planning.footsteps.toe_stances`);
    False: none (the model picks its own gait)."""

    steps: int = 20
    spacing: str = "even"
    cfg: float = 2.5
    guidance: GuidanceSettings = field(default_factory=GuidanceSettings)
    dense_keyframes_only: bool = False
    route_steps: Optional[int] = None
    line_steps: Optional[int] = None
    line_below: Optional[tuple] = None
    x0_average: X0Averaging = field(default_factory=X0Averaging)
    footsteps: bool = True

    def __post_init__(self):
        if isinstance(self.line_below, list):  # as YAML gives it
            self.line_below = tuple(self.line_below)

    def timesteps(self, T: int, route_led: bool = False, line_tau: Optional[int] = None) -> list:
        """The original steps (ascending) of the chain for a request of a T-step model: a request its
        route leads takes ``min(steps, route_steps)`` evenly spaced; another takes ``steps`` evenly
        spaced, thinned to ``line_steps`` at or above ``line_tau`` and set to 0 and ``line_below``
        below it when its p2p line is imputed while t >= ``line_tau`` (None: no line)."""
        if route_led and self.route_steps is not None:
            return space_timesteps(T, self._spaced(min(self.steps, self.route_steps)))
        kept = space_timesteps(T, self._spaced(self.steps))
        if line_tau is not None and self.line_steps is not None:
            kept = thin_above(kept, line_tau, self.line_steps)
        if line_tau is not None and self.line_below is not None:
            kept = set_below(kept, line_tau, self.line_below)
        return kept

    def _spaced(self, n: int):
        return n if self.spacing == "even" or n < 2 else f"{self.spacing}{n}"

    def guidance_for(self, has_keyframes: bool) -> GuidanceSettings:
        """The guidance of a request with or without keyframes of its own."""
        if self.guidance.dense and self.dense_keyframes_only and not has_keyframes:
            return dataclasses.replace(self.guidance, dense=False)
        return self.guidance


@dataclass
class AblationSettings:
    """Table 3's switches (dense guidance is per stage: ``stageN.guidance.dense``)."""

    two_stage: bool = True
    emphasis_projection: bool = True
    p2p_imputation: bool = True


@dataclass
class ImputationSettings:
    """Eq. 3 / Sec. 5.2: the p2p line while the original t >= ``tau``, keyframes while t >= ``min_t``;
    ``start``: frame 0 at the canonical origin facing +z; ``heading``: stage 2 also takes the
    stage-1 heading (else the motion model's own).  ``after_keyframes``: what the p2p line does
    after the last keyframe when the plan goes on (no goal): ``stand`` there (the published line),
    or ``coast``: walk on along the last leg at its pace and come to rest at the end, as far as the map
    is free (:meth:`~gmd_ros.planning.problem.PlanProblem.reference`).  ``facing``: stage 2 imputes
    the heading along the path in the facing mode the motion model picks
    (:mod:`gmd_ros.planning.facing`), where ``heading`` leaves it to the model."""

    tau: int = 100
    min_t: int = 20
    start: bool = True
    heading: bool = False
    after_keyframes: str = "coast"
    facing: FacingSettings = field(default_factory=FacingSettings)


@dataclass
class GoalSettings:
    """Weights of the goal terms (Eq. 11-13 + heading); ``safe_distance`` is c of Eq. 13 (metres
    beyond the inflated obstacles).  ``body_obstacle_weight``/``body_safe_distance``: stage 2's Eq. 13
    on every joint's horizontal position, which keeps ``body_safe_distance`` metres from the
    occupied cells themselves (not the inflated ones)."""

    keyframe_weight: float = 1.0
    obstacle_weight: float = 5.0
    heading_weight: float = 1.0
    trajectory_weight: float = 1.0
    safe_distance: float = 0.1
    body_obstacle_weight: float = 300.0
    body_safe_distance: float = 0.25


@dataclass
class SelectionSettings:
    """Best of N: a candidate farther than ``goal_tolerance`` (m) from its goal/keyframes, or with a
    root point within ``collision_margin`` of the inflated obstacles, is invalid.  A chosen plan
    whose final yaw misses the requested goal heading by more than ``heading_tolerance_deg``
    (degrees) stays valid, and its message says so (``costs["heading_error"]``, radians)."""

    goal_tolerance: float = 0.5
    collision_margin: float = 0.0
    whole_body: bool = True     # every joint out of the occupied cells too (False: the root only, as published)
    body_margin: float = 0.03   # metres a joint keeps from an occupied cell (covers the SDF's cell-size error)
    heading_tolerance_deg: float = 20.0


@dataclass
class LimitSettings:
    """What a request may ask, and how long goals are handled (``long_goals``: extend the duration,
    then segments; segments only; or reject)."""

    max_duration: float = 9.8
    min_frames: int = 8
    max_candidates: int = 32
    max_speed: float = 1.6
    max_keyframe_speed: float = 4.0
    long_goals: str = "extend"
    max_segments: int = 10


@dataclass
class PostSettings:
    """Post-processing of the sampled motion (``gmd_ros.motion.cleanup``): stage-1 path smoothing
    (Gaussian sigma in frames, 0 = off), ``retime`` (with a route: the stage-1 path walked at the
    route's pace, ``gmd_ros.route.retime``) and keyframe snap; foot clean-up of the chosen joints."""

    trajectory_smoothing: float = 1.5
    retime: bool = True
    keyframe_snap: bool = True
    keyframe_snap_sigma: float = 6.0
    foot_cleanup: bool = True
    foot_cleanup_method: str = "plant"


def _stage1() -> StageSettings:
    # dense (Eq. 7) where it matters: keyframes; a goal's path is led by its route, which the chain
    # imputes above tau: 6 steps leave one free step below it; keyframes take 5 steps above tau and
    # end at the lowest guided ones, 22 and 20
    return StageSettings(steps=20, dense_keyframes_only=True, route_steps=6, line_steps=5, line_below=(20, 22))


def _stage2() -> StageSettings:
    # w.r.t. x0: stage 1's root is imputed at every step, and the whole-body obstacle goal moves the
    # limbs in x0 directly (through the denoiser it cost twice the time for no better plans)
    # 7 steps with two predictions averaged below t = 600 cost what 8 plain steps did, and the model's
    # own motion shakes and slides less
    return StageSettings(steps=7, guidance=GuidanceSettings(dense=False), x0_average=X0Averaging(copies=2))


def _check_line_below(name: str, steps) -> None:
    """``line_below`` is null or a list of distinct positive original steps."""
    if steps is None:
        return
    if (not isinstance(steps, (list, tuple))
            or not all(isinstance(t, int) and not isinstance(t, bool) and t > 0 for t in steps)
            or len(set(steps)) != len(steps)):
        raise ValueError(f"{name}.line_below must be null or a list of distinct positive integer steps, "
                         f"got {steps!r}")


@dataclass
class PlannerSettings:
    """Every planner setting, one group per concern (the module docstring lists the groups)."""

    stage1: StageSettings = field(default_factory=_stage1)
    stage2: StageSettings = field(default_factory=_stage2)
    ablation: AblationSettings = field(default_factory=AblationSettings)
    imputation: ImputationSettings = field(default_factory=ImputationSettings)
    goals: GoalSettings = field(default_factory=GoalSettings)
    selection: SelectionSettings = field(default_factory=SelectionSettings)
    limits: LimitSettings = field(default_factory=LimitSettings)
    post: PostSettings = field(default_factory=PostSettings)
    models: ModelSettings = field(default_factory=ModelSettings)

    def validate(self) -> None:
        lim, post = self.limits, self.post
        if self.stage1.steps < 1 or self.stage2.steps < 1:
            raise ValueError("stage1.steps and stage2.steps must be >= 1")
        for name, st in (("stage1", self.stage1), ("stage2", self.stage2)):
            if st.spacing not in SPACINGS:
                raise ValueError(f"{name}.spacing must be one of {', '.join(SPACINGS)}, got {st.spacing!r}")
            for key in ("route_steps", "line_steps"):
                v = getattr(st, key)
                if v is not None and v < 1:
                    raise ValueError(f"{name}.{key} must be >= 1 or null, got {v}")
            _check_line_below(name, st.line_below)
        if self.imputation.after_keyframes not in ("coast", "stand"):
            raise ValueError(f"imputation.after_keyframes must be coast|stand, got {self.imputation.after_keyframes!r}")
        if lim.long_goals not in ("extend", "segments", "reject"):
            raise ValueError(f"limits.long_goals must be extend|segments|reject, got {lim.long_goals!r}")
        if lim.max_duration <= 0 or lim.max_candidates < 1:
            raise ValueError("limits.max_duration and limits.max_candidates must be positive")
        if not (lim.max_speed > 0 and lim.max_keyframe_speed > 0):
            raise ValueError("limits.max_speed and limits.max_keyframe_speed must be positive (m/s)")
        if post.foot_cleanup_method not in ("plant", "lock"):
            raise ValueError(f"post.foot_cleanup_method must be plant|lock, got {post.foot_cleanup_method!r}")
        if not 0 <= self.selection.heading_tolerance_deg <= 180:
            raise ValueError("selection.heading_tolerance_deg must be within 0..180 degrees, "
                             f"got {self.selection.heading_tolerance_deg}")
        if not post.trajectory_smoothing >= 0:
            raise ValueError(f"post.trajectory_smoothing must be >= 0 frames, got {post.trajectory_smoothing}")

    def updated(self, changes: Mapping[str, Any]) -> "PlannerSettings":
        """A copy with ``changes`` applied: dotted names (``{"stage1.steps": 4}``) or nested dicts."""
        return settings_from_dict(_merge(dataclasses.asdict(self), unflatten(changes)))


# ----------------------------------------------------------------------------------------------
def fixed_steps(stage1: int, stage2: int) -> dict:
    """The changes that sample every request with ``stage1`` + ``stage2`` evenly spaced respaced
    steps (``stage1.route_steps``, ``stage1.line_steps`` and ``stage1.line_below`` off, both
    stages' ``spacing`` even), e.g. the published 1000 + 1000."""
    return {"stage1.steps": int(stage1), "stage1.route_steps": None, "stage1.line_steps": None,
            "stage1.line_below": None, "stage1.spacing": "even", "stage2.steps": int(stage2),
            "stage2.spacing": "even"}


def unflatten(values: Mapping[str, Any]) -> dict:
    """``{"a.b": 1, "c": {"d": 2}}`` -> ``{"a": {"b": 1}, "c": {"d": 2}}``."""
    out: dict = {}
    for key, v in values.items():
        *groups, leaf = str(key).split(".")
        node = out
        for g in groups:
            node = node.setdefault(g, {})
        node[leaf] = _merge(node.get(leaf, {}), unflatten(v)) if isinstance(v, Mapping) else v
    return out


def _merge(base: dict, changes: dict) -> dict:
    out = dict(base)
    for k, v in changes.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def _build(cls, values: Mapping[str, Any], prefix: str):
    if not isinstance(values, Mapping):
        raise ValueError(f"planner setting {prefix.rstrip('.')!r} is a group: give a mapping, got {values!r}")
    known = {f.name: f for f in dataclasses.fields(cls)}
    unknown = sorted(set(values) - set(known))
    if unknown:
        raise ValueError(f"unknown planner setting {prefix + unknown[0]!r} "
                         f"({prefix.rstrip('.') or 'planner'} has {', '.join(known)})")
    kw = {}
    for name, v in values.items():
        sub = _group_type(known[name])
        kw[name] = _build(sub, v, f"{prefix}{name}.") if sub is not None else v
    return cls(**kw)


def _group_type(f: dataclasses.Field):
    if f.default_factory is dataclasses.MISSING:
        return None
    value = f.default_factory()
    return type(value) if dataclasses.is_dataclass(value) else None


def settings_from_dict(values: Mapping[str, Any]) -> PlannerSettings:
    """Nested (or dotted) values -> validated PlannerSettings; an unknown key is named in the error.
    A group given in part keeps the defaults of its other keys."""
    merged = _merge(dataclasses.asdict(PlannerSettings()), unflatten(values))
    s = _build(PlannerSettings, merged, "")
    s.validate()
    return s


def flatten(settings: PlannerSettings) -> dict:
    """Every leaf setting by its dotted name, ``{"stage1.steps": 20, ...}``."""
    def walk(d: dict, prefix: str):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from walk(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v
    return dict(walk(dataclasses.asdict(settings), ""))


def default_config_path() -> str:
    """``config/planner.yaml`` of a checkout, or ``share/gmd_ros/config/planner.yaml`` of an install."""
    return share_file(os.path.join("config", "planner.yaml"))


def load_settings(path: Optional[str] = None, **groups: Mapping[str, Any]) -> PlannerSettings:
    """PlannerSettings from a grouped YAML file (under ``planner:`` or at the top) plus overrides
    per group (``load_settings(path, stage1={"steps": 4})``)."""
    data: dict = {}
    if path:
        import yaml
        with open(path) as f:
            data = yaml.safe_load(f) or {}
        data = data.get("planner", data)
        if not isinstance(data, dict):
            raise ValueError(f"{path}: the planner settings must be a mapping, got {data!r}")
    return settings_from_dict(_merge(unflatten(data), unflatten(groups)))
