"""The gmd_planner node's parameters: one table of descriptors, and checks that name the parameter.

Node parameters are listed in :data:`NODE_PARAMETERS`. Every planner setting becomes a parameter
too: the :class:`~gmd_ros.planner.PlannerSettings` dataclass tree is walked, and a field at
``settings.<a>.<b>`` is the parameter ``planner.<a>.<b>`` (``planner.stage1.guidance.scale``), its
default taken from the settings the node starts from (the ``planner_config`` file, see
:func:`file_settings`, or the settings of a planner handed to the node). :data:`SPECS` gives each parameter its range, choices and
whether it is read-only (a change that cannot be applied to a running node); a parameter missing
from the table gets a plain descriptor.

:func:`check` validates a whole set of values (the candidate configuration) and raises
:class:`ParameterError` naming the parameter; the node calls it at start-up and for every
``ros2 param set``.
"""
from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, Iterable, Iterator, Optional

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

PREFIX = "planner"

# Node parameters that are not planner settings: name -> default (types follow the defaults).
NODE_PARAMETERS = {
    "trajectory_model": "",
    "motion_model": "",
    "device": "cpu",
    "torch_threads": 2,
    "map_frame": "map",
    "static_frames": [""],
    "require_map": True,
    "occupied_threshold": 65,
    "unknown_policy": "obstacle",
    "body_radius": 0.25,
    "planner_config": "",
    "default_text": "a person walks forward",
    "default_duration": 6.0,
    "default_candidates": 4,
    "start_x": 0.0,
    "start_y": 0.0,
    "start_yaw": 0.0,
    "max_queue": 2,
    "plan_timeout": 60.0,
    "max_map_cells": 16_000_000,
    "max_text_length": 1000,
    "max_keyframes": 32,
    "publish_sdf": True,
    "playback": True,
    "replan_rate": 0.0,
    "robot": "none",
}

# Planner settings (dotted paths below PlannerSettings) that the node sets from its own
# parameters (``models``: the device and the model files); a path also skips every field below it.
NOT_PARAMETERS = frozenset({"models"})


@dataclass(frozen=True)
class Spec:
    """How one parameter is described: ``lo``/``hi`` an inclusive range, ``above`` an exclusive
    lower bound (checked by :func:`check`), ``choices`` the allowed strings."""

    description: str = ""
    lo: Optional[float] = None
    hi: Optional[float] = None
    above: Optional[float] = None
    choices: tuple = ()
    read_only: bool = False


_RELOAD = "read-only: the node loads it at start-up"
_BIG = 1_000_000_000

# The one table of descriptors, keyed by parameter name (planner settings as "planner.<path>").
SPECS = {
    "trajectory_model": Spec(f"trajectory model checkpoint ('' = the embedded default); {_RELOAD}", read_only=True),
    "motion_model": Spec(f"motion model checkpoint ('' = the embedded default); {_RELOAD}", read_only=True),
    "device": Spec(f"torch device of the models; {_RELOAD}", read_only=True),
    "torch_threads": Spec("torch intra-op threads (0 = torch's default), applied between plans", 0, 256),
    "robot": Spec("joint-state output: none, avatar, g1, h1, or a robot YAML path (gmd_ros.robots); "
                  "read at start-up", read_only=True),
    "map_frame": Spec("frame of the map, the plans and the requests"),
    "static_frames": Spec("'frame_id x y yaw' entries: the pose of frame_id in the map frame"),
    "require_map": Spec("false: plan in open space until a map arrives"),
    "occupied_threshold": Spec("map cells >= this are obstacles (the last map is converted again)", 0, 100),
    "unknown_policy": Spec("what an unknown (-1) map cell is (the last map is converted again)",
                           choices=("obstacle", "free")),
    "body_radius": Spec("metres the obstacles are inflated by (the last map is converted again)", 0.0, 100.0),
    "planner_config": Spec("planner settings YAML ('' = share/gmd_ros/config/planner.yaml), the defaults of "
                           f"the planner.* parameters; {_RELOAD}", read_only=True),
    "default_text": Spec("text of a request with an empty text, and of goal_pose plans"),
    "default_duration": Spec("seconds of a request with duration 0, and of goal_pose plans", hi=3600.0, above=0.0),
    "default_candidates": Spec("candidates of a request with num_candidates 0", 1, 1024),
    "start_x": Spec("x of the first plan's start (later: the last plan's end, or initialpose)", read_only=True),
    "start_y": Spec("y of the first plan's start", read_only=True),
    "start_yaw": Spec("yaw of the first plan's start", read_only=True),
    "max_queue": Spec(f"requests that may wait behind the running one; {_RELOAD}", 0, 1024, read_only=True),
    "plan_timeout": Spec("seconds a request waits for its plan (at most a day)", hi=86400.0, above=0.0),
    "max_map_cells": Spec("larger maps are refused", 1, 2 ** 40),
    "max_text_length": Spec("longer texts are refused", 0, _BIG),
    "max_keyframes": Spec("requests with more keyframes are refused", 0, _BIG),
    "publish_sdf": Spec("publish the SDF of each map on gmd/sdf"),
    "playback": Spec(f"play the motion on gmd/playback (and gmd/joint_states); {_RELOAD}", read_only=True),
    "replan_rate": Spec("Hz at which the node replans toward the goal being walked to, from the motion being "
                        "played (0: only on a new goal or a map that blocks the motion)", 0.0, 10.0),
    # planner settings ("planner.<group>.<key>", gmd_ros.planning.settings; config/planner.yaml documents each)
    f"{PREFIX}.stage1.steps": Spec("respaced denoising steps of the trajectory stage", 1, 10000),
    f"{PREFIX}.stage2.steps": Spec("respaced denoising steps of the motion stage", 1, 10000),
    f"{PREFIX}.stage1.route_steps": Spec("at most this many trajectory-stage steps for a goal its route leads "
                                         "(>= planner.stage1.steps: no cap)", 1, 10000),
    f"{PREFIX}.stage1.line_steps": Spec("at most this many trajectory-stage steps at or above imputation.tau "
                                        "for keyframes (their p2p line is imputed there); the steps below "
                                        "tau are set by stage1.line_below of planner_config "
                                        "(>= planner.stage1.steps: none dropped)", 1, 10000),
    **{f"{PREFIX}.{stage}.spacing": Spec(f"how the {what}-stage steps lie over the model's: even, quad (dense at "
                                         "low noise), rquad (dense at high noise)", choices=("even", "quad", "rquad"))
       for stage, what in (("stage1", "trajectory"), ("stage2", "motion"))},
    **{f"{PREFIX}.{stage}.x0_average.copies": Spec(f"predictions averaged into the x0 of the {what}-stage steps "
                                                   "below x0_average.below_t (1 = the plain prediction)", 1, 64)
       for stage, what in (("stage1", "trajectory"), ("stage2", "motion"))},
    **{f"{PREFIX}.{stage}.x0_average.below_t": Spec(f"the {what} stage averages x0 at the steps below this "
                                                    "timestep", 0, 1000)
       for stage, what in (("stage1", "trajectory"), ("stage2", "motion"))},
    f"{PREFIX}.stage1.cfg": Spec("classifier-free guidance weight of the trajectory stage", 0.0, 100.0),
    f"{PREFIX}.stage2.cfg": Spec("classifier-free guidance weight of the motion stage", 0.0, 100.0),
    f"{PREFIX}.stage1.guidance.min_t": Spec("no trajectory-stage guidance below this timestep", 0, 1000),
    f"{PREFIX}.stage2.guidance.min_t": Spec("no motion-stage guidance below this timestep", 0, 1000),
    f"{PREFIX}.imputation.tau": Spec("the point-to-point line is imputed while t >= tau", 0, 1000),
    f"{PREFIX}.imputation.min_t": Spec("no keyframe imputation below this timestep", 0, 1000),
    f"{PREFIX}.imputation.after_keyframes": Spec("after the last keyframe of a plan without a goal: coast "
                                                  "(walk on, slowing to rest at the end, where the map is "
                                                  "free) or stand (the published p2p line)",
                                                  choices=("coast", "stand")),
    f"{PREFIX}.imputation.facing.enabled": Spec("stage 2 imputes the heading along the path in the facing mode "
                                           "(forward, sideways, backwards) the motion model picks"),
    f"{PREFIX}.imputation.facing.decide_t": Spec("the facing mode is read off the motion model's x0 at the first "
                                                 "step with t at or below this", 0, 1000),
    f"{PREFIX}.imputation.facing.min_speed": Spec("m/s of the path above which the facing is imputed", 0.0, 100.0),
    f"{PREFIX}.imputation.facing.min_seconds": Spec("seconds on end the path must move that fast", 0.0, 100.0),
    f"{PREFIX}.imputation.facing.min_agreement": Spec("the facing is imputed only where the model's own facing "
                                                      "keeps one mode this well (0..1)", 0.0, 1.0),
    f"{PREFIX}.goals.safe_distance": Spec("metres kept beyond the inflated obstacles (Eq. 13)", 0.0, 100.0),
    **{f"{PREFIX}.{stage}.guidance.scale": Spec(f"classifier-guidance scale of the {what} stage (0 = none)", 0.0, 1e9)
       for stage, what in (("stage1", "trajectory"), ("stage2", "motion"))},
    **{f"{PREFIX}.{stage}.guidance.max_step": Spec(f"largest guidance step of the {what} stage (model units)",
                                                   hi=1e6, above=0.0)
       for stage, what in (("stage1", "trajectory"), ("stage2", "motion"))},
    **{f"{PREFIX}.goals.{key}_weight": Spec(f"weight of the {what} goal term", 0.0, 1e9)
       for key, what in (("keyframe", "keyframe"), ("obstacle", "root obstacle"), ("heading", "heading"),
                         ("trajectory", "trajectory"), ("body_obstacle", "whole-body obstacle"))},
    f"{PREFIX}.goals.body_safe_distance": Spec("metres every joint keeps from occupied cells (Eq. 13 on the body)",
                                               0.0, 100.0),
    f"{PREFIX}.selection.collision_margin": Spec("metres a valid candidate's root clears the inflated obstacles by",
                                                 0.0, 100.0),
    f"{PREFIX}.selection.body_margin": Spec("metres a valid candidate's joints clear occupied cells by", 0.0, 100.0),
    f"{PREFIX}.selection.heading_tolerance_deg": Spec("degrees the final heading may miss the goal heading by "
                                                      "before the message says so", 0.0, 180.0),
    f"{PREFIX}.selection.goal_tolerance": Spec("metres a valid candidate may miss its goal/keyframes by",
                                               0.0, 1e6),
    f"{PREFIX}.limits.max_duration": Spec("longest motion, seconds", above=0.0),
    f"{PREFIX}.limits.min_frames": Spec("shortest motion, frames", 1, 10000),
    f"{PREFIX}.limits.max_candidates": Spec("most candidates per request", 1, 1024),
    f"{PREFIX}.limits.max_speed": Spec("m/s of a bare goal (farther goals take longer)", above=0.0),
    f"{PREFIX}.limits.max_keyframe_speed": Spec("m/s up to which timed keyframes are honoured", above=0.0),
    f"{PREFIX}.limits.long_goals": Spec("what a goal too far for one plan does",
                                        choices=("extend", "segments", "reject")),
    f"{PREFIX}.limits.max_segments": Spec("most segments of a long goal", 1, 1000),
    f"{PREFIX}.post.trajectory_smoothing": Spec("Gaussian sigma (frames) on the stage-1 path; 0 = off",
                                                0.0, 1000.0),
    f"{PREFIX}.post.keyframe_snap_sigma": Spec("frames over which the keyframe correction fades", 0.0, 1000.0),
    f"{PREFIX}.post.foot_cleanup_method": Spec("how the feet are fixed", choices=("plant", "lock")),
}


class ParameterError(ValueError):
    """A parameter value the node cannot use; the message names the parameter."""

    def __init__(self, names: Iterable[str], reason: str):
        self.names = sorted(names)
        super().__init__(f"parameter {', '.join(self.names)}: {reason}")


# -- the planner settings tree ---------------------------------------------------------------------
def settings_leaves(settings, prefix: str = PREFIX, path: tuple = ()) -> Iterator[tuple[str, tuple, Any]]:
    """``(parameter name, field path, value)`` for every scalar setting below ``settings``,
    nested dataclasses walked; the paths in :data:`NOT_PARAMETERS` and non-scalar fields skipped."""
    for f in dataclasses.fields(settings):
        here = path + (f.name,)
        if ".".join(here) in NOT_PARAMETERS or f.name in NOT_PARAMETERS:
            continue
        value = getattr(settings, f.name)
        if dataclasses.is_dataclass(value):
            yield from settings_leaves(value, prefix, here)
        elif isinstance(value, (bool, int, float, str)):
            yield ".".join((prefix,) + here), here, value


def file_settings(path: str, device: str):
    """The PlannerSettings of the ``planner_config`` file (``''`` = the package's
    ``config/planner.yaml``) on ``device``; a bad file raises ParameterError naming the parameter."""
    import yaml

    from gmd_ros.planning.settings import default_config_path, load_settings

    try:
        return load_settings(path or default_config_path()).updated({"models.device": device})
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise ParameterError(["planner_config"], f"{path or default_config_path()}: {exc}") from None


def with_values(settings, values: dict):
    """A copy of ``settings`` with ``{field path: value}`` replaced (nested dataclasses copied)."""
    heads: dict = {}
    for path, v in values.items():
        heads.setdefault(path[0], {})[path[1:]] = v
    changes = {}
    for name, sub in heads.items():
        changes[name] = sub[()] if () in sub else with_values(getattr(settings, name), sub)
    return dataclasses.replace(settings, **changes)


# -- descriptors -----------------------------------------------------------------------------------
def descriptor(name: str, default) -> ParameterDescriptor:
    spec = SPECS.get(name, Spec())
    text = spec.description or (f"PlannerSettings.{name[len(PREFIX) + 1:]}" if name.startswith(PREFIX + ".")
                                else "")
    if spec.choices:
        text += f" (one of: {', '.join(spec.choices)})"
    if spec.above is not None:
        text += f" (> {spec.above:g})"
    d = ParameterDescriptor(name=name, description=text, read_only=spec.read_only)
    if spec.lo is not None and not isinstance(default, bool):
        if isinstance(default, int):
            d.integer_range = [IntegerRange(from_value=int(spec.lo), to_value=int(spec.hi), step=1)]
        elif isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(spec.lo), to_value=float(spec.hi),
                                                         step=0.0)]
    return d


# -- checks ----------------------------------------------------------------------------------------
def _check_spec(name: str, value) -> None:
    """Every number must be finite; then the parameter's range, bound and choices."""
    number = isinstance(value, (int, float)) and not isinstance(value, bool)
    if number and not math.isfinite(value):
        raise ParameterError([name], f"{value!r} is not a finite number")
    spec = SPECS.get(name)
    if spec is None:
        return
    if spec.choices and value not in spec.choices:
        raise ParameterError([name], f"{value!r} is not one of {', '.join(spec.choices)}")
    if number and ((spec.lo is not None and value < spec.lo) or (spec.hi is not None and value > spec.hi)):
        lo = "-inf" if spec.lo is None else f"{spec.lo:g}"
        hi = "inf" if spec.hi is None else f"{spec.hi:g}"
        raise ParameterError([name], f"{value!r} is out of range [{lo}, {hi}]")
    if spec.above is not None and not value > spec.above:
        raise ParameterError([name], f"{value!r} must be > {spec.above:g}")


def check(values: dict, template, changed: Optional[Iterable[str]] = None):
    """Validate a full set of parameter values; returns ``(settings, static frames)``.

    ``template``: the PlannerSettings the planner values are laid over. ``changed``: the
    parameters being set (named when the planner's own ``validate()`` refuses the combination);
    all planner parameters when ``None``."""
    from gmd_ros.ros.convert import parse_static_frames

    names = list(values) if changed is None else list(changed)
    for name in names:
        _check_spec(name, values[name])
    if not str(values["map_frame"]).strip():
        raise ParameterError(["map_frame"], "must not be empty")
    try:
        static = parse_static_frames([e for e in values["static_frames"] if e.strip()])
    except (ValueError, TypeError) as exc:
        raise ParameterError(["static_frames"], str(exc)) from None
    leaves = {name: path for name, path, _ in settings_leaves(template)}
    settings = with_values(template, {path: values[name] for name, path in leaves.items()})
    try:
        settings.validate()
    except ValueError as exc:
        named = [n for n in names if n in leaves]
        said = [n for n in named if leaves[n][-1] in str(exc)]  # the field the message names
        raise ParameterError(said or named or list(leaves), str(exc)) from None
    return settings, static
