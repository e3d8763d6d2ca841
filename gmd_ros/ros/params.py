"""The gmd_planner node's parameters: one table of typed rules, the descriptors built from them, and
checks that name the parameter and the rule.

:data:`NODE_PARAMETERS` holds the node's own parameters, each with its default and its
:class:`~gmd_ros.planning.settings.Rule`. :data:`PLANNER_PARAMETERS` lists the planner settings that
are parameters too, ``planner.<group>.<key>`` (``planner.stage1.steps``): their rules are the
settings' own (``gmd_ros.planning.settings``) and their defaults those of the settings the node
starts from (the ``planner_config`` file, see :func:`file_settings`, or the settings of a planner
handed to the node). Every other planner setting lives only in that file.

:func:`check` validates a whole set of values (the candidate configuration) and raises
:class:`ParameterError` naming the parameter and the rule; the node calls it at start-up and for
every ``ros2 param set``.
"""
from __future__ import annotations

from typing import Iterable, NamedTuple, Optional

from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor

from gmd_ros.planning.settings import Rule, SettingError, leaves

PREFIX = "planner"


class Param(NamedTuple):
    default: object
    rule: Rule


def _param(default, doc: str, **rule) -> Param:
    return Param(default, Rule(doc, type(default), **rule))


_RELOAD = "read-only: the node loads it at start-up"
_BIG = 1_000_000_000

# The node's own parameters: name -> (default, rule). config/gmd.yaml lists the same defaults.
NODE_PARAMETERS = {
    "trajectory_model": _param("", f"trajectory model checkpoint ('' = the embedded default); {_RELOAD}",
                               read_only=True),
    "motion_model": _param("", f"motion model checkpoint ('' = the embedded default); {_RELOAD}", read_only=True),
    "device": _param("cpu", f"torch device of the models; {_RELOAD}", read_only=True),
    "torch_threads": _param(2, "torch intra-op threads (0 = torch's default), applied between plans", lo=0, hi=256),
    "map_frame": _param("map", "frame of the map, the plans and the requests"),
    "static_frames": _param([""], "'frame_id x y yaw' entries: the pose of frame_id in the map frame"),
    "require_map": _param(True, "false: plan in open space until a map arrives"),
    "occupied_threshold": _param(65, "map cells >= this are obstacles (the last map is converted again)",
                                 lo=0, hi=100),
    "unknown_policy": _param("obstacle", "what an unknown (-1) map cell is (the last map is converted again)",
                             choices=("obstacle", "free")),
    "body_radius": _param(0.25, "metres the obstacles are inflated by (the last map is converted again)",
                          lo=0.0, hi=100.0),
    "planner_config": _param("", "planner settings YAML ('' = share/gmd_ros/config/planner.yaml), the defaults "
                                 f"of the planner.* parameters; {_RELOAD}", read_only=True),
    "default_text": _param("a person walks forward", "text of a request with an empty text, and of goal_pose plans"),
    "default_duration": _param(6.0, "seconds of a request with duration 0, and of goal_pose plans",
                               above=0.0, hi=3600.0),
    "default_candidates": _param(4, "candidates of a request with num_candidates 0", lo=1, hi=1024),
    "start_x": _param(0.0, "x of the first plan's start (later: the last plan's end, or initialpose)",
                      lo=-1e6, hi=1e6, read_only=True),
    "start_y": _param(0.0, "y of the first plan's start", lo=-1e6, hi=1e6, read_only=True),
    "start_yaw": _param(0.0, "yaw of the first plan's start (radians)", lo=-1e3, hi=1e3, read_only=True),
    "max_queue": _param(2, f"requests that may wait behind the running one; {_RELOAD}", lo=0, hi=1024,
                        read_only=True),
    "plan_timeout": _param(60.0, "seconds a request waits for its plan (at most a day)", above=0.0, hi=86400.0),
    "max_map_cells": _param(16_000_000, "larger maps are refused", lo=1, hi=2 ** 40),
    "publish_sdf": _param(True, "publish the SDF of each map on gmd/sdf"),
    "playback": _param(True, f"play the motion on gmd/playback (and gmd/joint_states); {_RELOAD}", read_only=True),
    "robot": _param("none", "joint-state output: none, avatar, g1, h1, or a robot YAML path (gmd_ros.robots); "
                            "read at start-up", read_only=True),
    "replan_rate": _param(0.0, "Hz at which the node replans toward the goal being walked to, from the motion "
                               "being played (0: only on a new goal or a map that blocks the motion)", lo=0.0, hi=10.0),
}

# The planner settings that are ROS parameters too, as planner.<path>: the knobs of quality and speed
# and the request limits a user tunes; the planner_config file holds the rest.
PLANNER_PARAMETERS = ("stage1.steps", "stage2.steps", "stage1.guidance.scale", "stage2.guidance.scale",
                      "limits.max_candidates", "limits.long_goals")


class ParameterError(ValueError):
    """A parameter value the node cannot use; the message names the parameter."""

    def __init__(self, names: Iterable[str], reason: str):
        self.names = sorted(names)
        super().__init__(f"parameter {', '.join(self.names)}: {reason}")


def planner_parameters(settings) -> dict:
    """``{parameter name: Param(value in settings, rule)}`` of the planner settings that are parameters."""
    found = {path: Param(value, rule) for path, value, rule in leaves(settings)}
    return {f"{PREFIX}.{path}": found[path] for path in PLANNER_PARAMETERS}


def file_settings(path: str, device: str):
    """The PlannerSettings of the ``planner_config`` file (``''`` = the package's
    ``config/planner.yaml``) on ``device``; a bad file raises ParameterError naming the parameter."""
    import yaml

    from gmd_ros.planning.settings import default_config_path, load_settings

    try:
        return load_settings(path or default_config_path()).updated({"models.device": device})
    except (OSError, ValueError, yaml.YAMLError) as exc:
        raise ParameterError(["planner_config"], f"{path or default_config_path()}: {exc}") from None


def descriptor(name: str, param: Param) -> ParameterDescriptor:
    """The ROS descriptor of a parameter: its rule's text, read-only flag and range."""
    rule, default = param.rule, param.default
    d = ParameterDescriptor(name=name, description=rule.describe(), read_only=rule.read_only)
    if rule.lo is not None and rule.hi is not None:
        if isinstance(default, int) and not isinstance(default, bool):
            d.integer_range = [IntegerRange(from_value=int(rule.lo), to_value=int(rule.hi), step=1)]
        elif isinstance(default, float):
            d.floating_point_range = [FloatingPointRange(from_value=float(rule.lo), to_value=float(rule.hi),
                                                         step=0.0)]
    return d


def check(values: dict, template, changed: Optional[Iterable[str]] = None):
    """Validate a full set of parameter values; returns ``(settings, static frames)``.

    ``template``: the PlannerSettings the planner values are laid over. ``changed``: the
    parameters to check by their rules (all when ``None``)."""
    from gmd_ros.ros.convert import parse_static_frames

    rules = {**{n: p.rule for n, p in NODE_PARAMETERS.items()},
             **{n: p.rule for n, p in planner_parameters(template).items()}}
    for name in (values if changed is None else changed):
        try:
            rules[name].check(name, values[name])
        except SettingError as exc:
            raise ParameterError([name], exc.reason) from None
    if not str(values["map_frame"]).strip():
        raise ParameterError(["map_frame"], "must not be empty")
    try:
        static = parse_static_frames([e for e in values["static_frames"] if e.strip()])
    except (ValueError, TypeError) as exc:
        raise ParameterError(["static_frames"], str(exc)) from None
    try:
        settings = template.updated({path: values[f"{PREFIX}.{path}"] for path in PLANNER_PARAMETERS})
    except SettingError as exc:
        raise ParameterError([f"{PREFIX}.{exc.name}"], exc.reason) from None
    return settings, static
