"""Planner settings grouped by concern (``config/planner.yaml`` documents every key).

``PlannerSettings(stage1, stage2, ablation, imputation, goals, selection, limits, post, models)``.
Every leaf is a typed field with its :class:`Rule` (range, exclusive bound, choices; numbers
finite), declared once with :func:`setting`: :meth:`PlannerSettings.validate` checks every leaf
by its rule, and the node builds the ROS descriptors of its ``planner.*`` parameters from the
same rules (``gmd_ros.ros.params``).

A setting has a dotted name, ``group.key`` (``stage1.guidance.scale``): :func:`load_settings`
reads the grouped YAML, :meth:`PlannerSettings.updated` takes changes by dotted name or as nested
dicts, :func:`leaves` walks every leaf with its rule and :func:`flatten` lists them by name.
"""
from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from typing import Any, Iterator, Mapping, Optional

from ..diffusion.sampling import GuidanceSettings, X0Averaging
from ..diffusion.schedule import set_below, space_timesteps, thin_above
from ..models.loading import ModelSettings, share_file

__all__ = ["Rule", "SettingError", "setting", "Guidance", "Stage1Settings", "Stage2Settings", "AblationSettings",
           "ImputationSettings", "GoalSettings", "SelectionSettings", "LimitSettings", "PostSettings",
           "PlannerSettings", "leaves", "load_settings", "flatten", "unflatten", "settings_from_dict",
           "default_config_path", "fixed_steps"]


# ---- the schema: one rule per value -------------------------------------------------------------
class SettingError(ValueError):
    """A value its rule refuses; ``name`` is the setting (or parameter), the message says the rule."""

    def __init__(self, name: str, reason: str):
        self.name, self.reason = name, reason
        super().__init__(f"{name}: {reason}")


@dataclass(frozen=True)
class Rule:
    """What a value may be: its type ``kind``, ``lo``/``hi`` an inclusive range,
    ``above`` an exclusive lower bound, ``choices`` the allowed strings; a number is always finite.
    ``doc`` says what the value does; ``read_only``: a ROS parameter that only start-up reads."""

    doc: str = ""
    kind: type = object
    lo: Optional[float] = None
    hi: Optional[float] = None
    above: Optional[float] = None
    choices: tuple = ()
    read_only: bool = False

    def check(self, name: str, value) -> None:
        """Raise :class:`SettingError` naming ``name`` and the rule when ``value`` breaks it."""
        kind = self.kind
        if kind is bool or isinstance(value, bool):
            ok = isinstance(value, kind)
        elif kind is float:
            ok = isinstance(value, (int, float))
        else:
            ok = isinstance(value, kind)
        if not ok:
            raise SettingError(name, f"{value!r} is not {_KIND_NAMES.get(kind, kind.__name__)}")
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            if not math.isfinite(value):
                raise SettingError(name, f"{value!r} is not a finite number")
            if (self.lo is not None and value < self.lo) or (self.hi is not None and value > self.hi):
                lo = "-inf" if self.lo is None else f"{self.lo:g}"
                hi = "inf" if self.hi is None else f"{self.hi:g}"
                raise SettingError(name, f"{value!r} is out of range [{lo}, {hi}]")
            if self.above is not None and not value > self.above:
                raise SettingError(name, f"{value!r} must be > {self.above:g}")
        if self.choices and value not in self.choices:
            raise SettingError(name, f"{value!r} is not one of {', '.join(self.choices)}")

    def describe(self) -> str:
        """``doc`` with the choices and the exclusive bound (ROS descriptors carry the range)."""
        text = self.doc
        if self.choices:
            text += f" (one of: {', '.join(self.choices)})"
        if self.above is not None:
            text += f" (> {self.above:g})"
        return text


_KIND_NAMES = {bool: "true or false", int: "an integer", float: "a number", str: "a string", list: "a list"}


def setting(default, doc: str = "", **rule) -> Any:
    """A dataclass field with its default and its :class:`Rule` (``lo``, ``hi``, ``above``, ``choices``)."""
    return field(default=default, metadata={"rule": Rule(doc, type(default), **rule)})


def leaves(settings, prefix: str = "") -> Iterator[tuple[str, Any, Rule]]:
    """``(dotted name, value, rule)`` for every ruled leaf below ``settings`` (groups walked; fields
    without a rule, the model files, skipped)."""
    for f in dataclasses.fields(settings):
        value = getattr(settings, f.name)
        if dataclasses.is_dataclass(value):
            yield from leaves(value, f"{prefix}{f.name}.")
        elif "rule" in f.metadata:
            yield f"{prefix}{f.name}", value, f.metadata["rule"]



# ---- the groups -------------------------------------------------------------------------------------
# Stage 1's shortened chains (``Stage1Settings.step_caps``): a goal its route leads takes at most
# ROUTE_STEPS steps (the route is imputed while t >= imputation.tau, which the steps above tau
# only repeat); a request whose p2p line is imputed keeps at most LINE_STEPS steps at or above tau
# and, below it, 0 and LINE_BELOW (>= imputation.min_t and guidance.min_t, where the keyframes are
# still imputed and guided).
ROUTE_STEPS = 6
LINE_STEPS = 5
LINE_BELOW = (20, 22)
# Stage 2's x0 below t = 600 is the mean of two predictions (gmd_ros.diffusion.sampling.X0Averaging),
# except at t = 0, whose input holds almost no noise.
STAGE2_X0_AVERAGE = X0Averaging(copies=2, below_t=600, min_t=1)
# Stage 2's classifier-free guidance runs at original t >= 600 only; below it the conditional
# prediction alone (one half of the rows; sampling.Denoiser's cfg_min_t).  A batch planned again
# (PlanProblem.quick false) has it at every step.
STAGE2_CFG_MIN_T = 600
# A goal its route leads: stage 1 samples one path for all candidates (the route is imputed while
# t >= imputation.tau); stage 2 draws the candidates apart on it.  A batch planned again samples
# one path per candidate.
SHARED_ROUTE = True


@dataclass
class Guidance:
    """Classifier guidance of one stage (Eq. 2): :meth:`sampler` gives the sampler's settings
    (the step clip is ``GuidanceSettings.max_step``'s default)."""

    scale: float = setting(100.0, "classifier-guidance scale s of Eq. 2 (0 = none)", lo=0.0, hi=1e9)
    dense: bool = setting(True, "Eq. 7: the gradient through the denoiser (false: w.r.t. x0)")
    min_t: int = setting(20, "no guidance below this original timestep", lo=0, hi=100000)

    def sampler(self) -> GuidanceSettings:
        return GuidanceSettings(scale=self.scale, dense=self.dense, min_t=self.min_t)


_STEPS = dict(lo=1, hi=10000)
_CFG = dict(lo=0.0, hi=100.0)


@dataclass
class Stage1Settings:
    """Algorithm 1, lines 1-11 (the trajectory model).  Dense guidance (``guidance.dense``) only for
    a request with keyframes of its own; a goal, which its route or p2p line leads to, is guided
    w.r.t. x0.  ``step_caps``: the chains are shortened as ROUTE_STEPS, LINE_STEPS and LINE_BELOW
    say; false: ``steps`` evenly spaced for every request (the published schedule).  A goal its
    route leads samples one path for all its candidates (SHARED_ROUTE)."""

    steps: int = setting(20, "respaced denoising steps of the trajectory stage", **_STEPS)
    cfg: float = setting(2.5, "classifier-free guidance weight of the trajectory stage", **_CFG)
    guidance: Guidance = field(default_factory=Guidance)
    step_caps: bool = setting(True, "shortened chains for route-led goals and keyframes (false: steps always)")
    averaging = X0Averaging()  # the plain x0 prediction
    cfg_min_t = 0  # classifier-free guidance at every step (sampling.Denoiser)
    shared_route = SHARED_ROUTE
    route_steps = ROUTE_STEPS

    def timesteps(self, T: int, route_led: bool = False, line_tau: Optional[int] = None) -> list:
        """The original steps (ascending) of the chain for a request of a T-step model: with
        ``step_caps`` a request its route leads takes ``min(steps, ROUTE_STEPS)`` evenly spaced;
        another takes ``steps`` evenly spaced, thinned to LINE_STEPS at or above ``line_tau`` and
        set to 0 and LINE_BELOW below it when its p2p line is imputed while t >= ``line_tau``
        (None: no line)."""
        if self.step_caps and route_led:
            return space_timesteps(T, min(self.steps, self.route_steps))
        kept = space_timesteps(T, self.steps)
        if self.step_caps and line_tau is not None:
            kept = set_below(thin_above(kept, line_tau, LINE_STEPS), line_tau, LINE_BELOW)
        return kept

    def guidance_for(self, has_keyframes: bool) -> GuidanceSettings:
        """The sampler's guidance of a request with or without keyframes of its own."""
        g = self.guidance.sampler()
        return g if has_keyframes else dataclasses.replace(g, dense=False)


@dataclass
class Stage2Settings:
    """Algorithm 1, lines 12-25 (the motion model): ``steps`` spaced by ``spacing`` ("rquad", the
    quadratic spacing mirrored: dense at high noise, where the motion model decides the gait and
    the side the text names; its 4 steps keep 999, 888 and 555 where 4 even ones keep 999 and
    666), the x0 of the steps
    below t = 600 averaged over two predictions (STAGE2_X0_AVERAGE) and made without
    classifier-free guidance (STAGE2_CFG_MIN_T, the conditional prediction alone); guided w.r.t. x0 by default
    (stage 1's root is imputed at every step, and the whole-body obstacle goal moves the limbs in x0)."""

    steps: int = setting(4, "respaced denoising steps of the motion stage", **_STEPS)
    cfg: float = setting(2.5, "classifier-free guidance weight of the motion stage", **_CFG)
    spacing: str = setting("rquad", "how the motion stage's steps are spaced: rquad (dense at high noise) or even",
                           choices=("rquad", "even"))
    guidance: Guidance = field(default_factory=lambda: Guidance(dense=False))
    averaging = STAGE2_X0_AVERAGE
    cfg_min_t = STAGE2_CFG_MIN_T
    shared_route = False  # stage 1 only

    def timesteps(self, T: int, route_led: bool = False, line_tau: Optional[int] = None) -> list:
        """``steps`` original steps (ascending) of a T-step model spaced by ``spacing`` ("rquad":
        dense at high noise; "even"), for every request."""
        if self.spacing == "even" or self.steps < 2:
            return space_timesteps(T, self.steps)
        return space_timesteps(T, f"{self.spacing}{self.steps}")

    def guidance_for(self, has_keyframes: bool) -> GuidanceSettings:
        return self.guidance.sampler()


@dataclass
class AblationSettings:
    """Table 3's switches (dense guidance is per stage: ``stageN.guidance.dense``)."""

    two_stage: bool = setting(True, "false: the motion model alone (the single-stage ablation)")
    emphasis_projection: bool = setting(True, "the motion model's emphasis projection (Sec. 4)")
    p2p_imputation: bool = setting(True, "the point-to-point line through the keyframes imputed while t >= tau")


_T = dict(lo=0, hi=100000)  # original timesteps (above the model's T: never)


@dataclass
class ImputationSettings:
    """Eq. 3 / Sec. 5.2: the p2p line while the original t >= ``tau``, keyframes while t >= ``min_t``;
    ``start``: frame 0 at the canonical origin facing +z.  After the last keyframe of a plan without a
    goal the line walks on along the last leg at its pace and comes to rest at the end, as far as the
    map is free; stage 2 imputes the heading along the path in the facing mode the motion model picks
    (:mod:`gmd_ros.planning.facing`)."""

    tau: int = setting(100, "the point-to-point line is imputed while the original t >= tau", **_T)
    min_t: int = setting(20, "no keyframe imputation below this original timestep", **_T)
    start: bool = setting(True, "frame 0 at the start pose")


_WEIGHT = dict(lo=0.0, hi=1e9)
_METRES = dict(lo=0.0, hi=100.0)


@dataclass
class GoalSettings:
    """Weights of the goal terms (Eq. 11-13 + heading); ``safe_distance`` is c of Eq. 13 (metres
    beyond the inflated obstacles).  ``body_obstacle_weight``/``body_safe_distance``: stage 2's Eq. 13
    on every joint's horizontal position, which keeps ``body_safe_distance`` metres from the
    occupied cells themselves (not the inflated ones)."""

    keyframe_weight: float = setting(1.0, "weight of the keyframe goal term", **_WEIGHT)
    obstacle_weight: float = setting(5.0, "weight of the root obstacle goal term", **_WEIGHT)
    heading_weight: float = setting(1.0, "weight of the heading goal term", **_WEIGHT)
    trajectory_weight: float = setting(1.0, "weight of the trajectory goal term", **_WEIGHT)
    safe_distance: float = setting(0.1, "metres kept beyond the inflated obstacles (Eq. 13)", **_METRES)
    body_obstacle_weight: float = setting(300.0, "weight of the whole-body obstacle goal term", **_WEIGHT)
    body_safe_distance: float = setting(0.25, "metres every joint keeps from occupied cells", **_METRES)


@dataclass
class SelectionSettings:
    """Best of N: a candidate farther than ``goal_tolerance`` (m) from its goal/keyframes, or with a
    root point within ``collision_margin`` of the inflated obstacles, is invalid.  A chosen plan
    whose final yaw misses the requested goal heading by more than ``heading_tolerance_deg``
    (degrees) stays valid, and its message says so (``costs["heading_error"]``, radians)."""

    goal_tolerance: float = setting(0.5, "metres a valid candidate may miss its goal/keyframes by", lo=0.0, hi=1e6)
    collision_margin: float = setting(0.0, "metres a valid candidate's root clears the inflated obstacles by",
                                      **_METRES)
    whole_body: bool = setting(True, "every joint out of the occupied cells too (false: the root only)")
    body_margin: float = setting(0.03, "metres a valid candidate's joints clear occupied cells by", **_METRES)
    heading_tolerance_deg: float = setting(20.0, "degrees the final heading may miss the goal heading by "
                                                 "before the message says so", lo=0.0, hi=180.0)


LONG_GOALS = ("extend", "segments", "reject")


@dataclass
class LimitSettings:
    """What a request may ask, and how long goals are handled (``long_goals``: extend the duration,
    then segments; segments only; or reject)."""

    max_duration: float = setting(9.8, "longest motion, seconds", above=0.0, hi=3600.0)
    min_frames: int = setting(8, "shortest motion, frames", lo=1, hi=10000)
    max_candidates: int = setting(32, "most candidates per request", lo=1, hi=1024)
    max_speed: float = setting(1.6, "m/s of a bare goal (farther goals take longer)", above=0.0, hi=100.0)
    max_keyframe_speed: float = setting(4.0, "m/s up to which timed keyframes are honoured", above=0.0, hi=100.0)
    long_goals: str = setting("extend", "what a goal too far for one plan does", choices=LONG_GOALS)
    max_segments: int = setting(10, "most segments of a long goal", lo=1, hi=1000)


@dataclass
class PostSettings:
    """Post-processing of the sampled motion: the stage-1 path is smoothed and, with a route,
    walked at the route's pace (``gmd_ros.planning.stages``); ``keyframe_snap``: timed keyframes and
    the goal made exact by a smooth correction; ``foot_cleanup``: the chosen joints grounded and
    their feet planted (``gmd_ros.motion.cleanup``)."""

    keyframe_snap: bool = setting(True, "timed keyframes and the goal made exact by a smooth correction")
    foot_cleanup: bool = setting(True, "ground the motion, then plant the feet")


@dataclass
class PlannerSettings:
    """Every planner setting, one group per concern (the module docstring lists the groups)."""

    stage1: Stage1Settings = field(default_factory=Stage1Settings)
    stage2: Stage2Settings = field(default_factory=Stage2Settings)
    ablation: AblationSettings = field(default_factory=AblationSettings)
    imputation: ImputationSettings = field(default_factory=ImputationSettings)
    goals: GoalSettings = field(default_factory=GoalSettings)
    selection: SelectionSettings = field(default_factory=SelectionSettings)
    limits: LimitSettings = field(default_factory=LimitSettings)
    post: PostSettings = field(default_factory=PostSettings)
    models: ModelSettings = field(default_factory=ModelSettings)

    def validate(self) -> None:
        """Every leaf by its rule; :class:`SettingError` names the first refused one."""
        for name, value, rule in leaves(self):
            rule.check(name, value)

    def updated(self, changes: Mapping[str, Any]) -> "PlannerSettings":
        """A copy with ``changes`` applied: dotted names (``{"stage1.steps": 4}``) or nested dicts."""
        return settings_from_dict(_merge(dataclasses.asdict(self), unflatten(changes)))


# ----------------------------------------------------------------------------------------------
def fixed_steps(stage1: int, stage2: int) -> dict:
    """The changes that sample every request with ``stage1`` + ``stage2`` evenly spaced respaced
    steps (``stage1.step_caps`` off, ``stage2.spacing`` even), e.g. the published 1000 + 1000."""
    return {"stage1.steps": int(stage1), "stage1.step_caps": False, "stage2.steps": int(stage2),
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
        rule = known[name].metadata.get("rule")
        if rule is not None and rule.kind is float and isinstance(v, int) and not isinstance(v, bool):
            v = float(v)  # YAML's 100 for a float setting (its ROS parameter stays a double)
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
