"""The planner node's parameters: declared from the schema of :mod:`gmd_ros.ros.params`, checked
as a whole on every set (a refusal names the parameter and the rule), and turned into what the
running node applies between plans (:class:`Applied`)."""
from __future__ import annotations

import dataclasses
from typing import Callable

from rcl_interfaces.msg import SetParametersResult

from gmd_ros.maps import MapSettings
from gmd_ros.ros import convert, params
from gmd_ros.ros.params import NODE_PARAMETERS, PREFIX, ParameterError


@dataclasses.dataclass(frozen=True)
class Applied:
    """What a parameter set changes in the running node; applied on the worker between plans."""

    planner: object
    resolver: convert.FrameResolver
    map_settings: MapSettings  # how a map becomes the SDF
    torch_threads: int


class NodeParameters:
    """The parameters of ``node``: the node's own and the planner's (``planner.*``).

    ``planner``: a Planner (or an object with ``plan`` and ``settings``) whose settings are the
    planner parameters' defaults; None loads it from the model parameters and the planner_config
    file.  A planner without ``settings`` (a test double) keeps its own, and sets of planner.*
    are refused.  Bad values raise :class:`~gmd_ros.ros.params.ParameterError` here, naming the
    parameter; a bad checkpoint fails here, naming the file."""

    def __init__(self, node, planner=None):
        self._node = node
        self._defaults: dict = {}
        for name, param in NODE_PARAMETERS.items():
            self._declare(name, param)
        template = getattr(planner, "settings", None) if planner is not None else None
        if template is None:  # the node loads the planner: the planner_config file on the device parameter
            template = params.file_settings(self.value("planner_config"), self.value("device"))
        self._template = template
        for name, param in params.planner_parameters(template).items():
            self._declare(name, param)
        values = self.values()
        changed = [n for n, v in values.items() if v != self._defaults[n]]
        settings, _ = params.check(values, template, changed)
        if planner is None:
            planner = self._load_planner(settings)
        rebuild = hasattr(planner, "settings") and planner.settings != settings
        self.initial = self._prepare(values, changed, planner, rebuild)
        self._pending = self.initial  # the newest accepted state (applied on the worker later)

    def _declare(self, name: str, param) -> None:
        self._defaults[name] = param.default
        self._node.declare_parameter(name, param.default, params.descriptor(name, param))

    def value(self, name: str):
        return self._node.get_parameter(name).value

    def values(self) -> dict:
        return {name: self.value(name) for name in self._defaults}

    def planner_settings(self):
        """The PlannerSettings the current parameter values describe."""
        return params.check(self.values(), self._template, [])[0]

    def listen(self, on_accepted: Callable[[Applied, list], None]) -> None:
        """Check every later set, and call ``on_accepted(applied, changes)`` once one is taken."""
        self._node.add_on_set_parameters_callback(self._on_set)
        self._node.add_post_set_parameters_callback(lambda changes: on_accepted(self._pending, changes))

    def _load_planner(self, settings):
        from gmd_ros.planner import Planner

        return Planner.from_files(self.value("trajectory_model") or None, self.value("motion_model") or None,
                                  settings=settings)

    def _prepare(self, values: dict, names, planner, rebuild: bool) -> Applied:
        """The node state ``values`` describe; raises ParameterError naming the parameter (one of
        ``names``, those being set, where the planner refuses the combination)."""
        settings, static = params.check(values, self._template, names)
        if rebuild:
            try:  # the same models with other settings (schedules respaced, spaces rebuilt)
                planner = type(planner)(planner.traj_model, planner.motion_model, settings)
            except (AttributeError, TypeError, ValueError) as exc:
                named = [n for n in names if n.startswith(PREFIX + ".")]
                raise ParameterError(named or [PREFIX], f"the planner cannot take these settings: {exc}") from None
        map_settings = MapSettings(int(values["occupied_threshold"]), values["unknown_policy"],
                                   float(values["body_radius"]))
        return Applied(planner=planner, resolver=convert.FrameResolver(values["map_frame"], static),
                       map_settings=map_settings, torch_threads=int(values["torch_threads"]))

    def _on_set(self, changes) -> SetParametersResult:
        """A ``ros2 param set``: the whole candidate configuration is checked, and refused with a
        reason naming the parameter."""
        values = self.values()
        for prm in changes:
            values[prm.name] = prm.value
        names = [prm.name for prm in changes]
        try:
            rebuild = any(n.startswith(PREFIX + ".") for n in names)
            self._pending = self._prepare(values, names, self._pending.planner, rebuild)
        except ParameterError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        return SetParametersResult(successful=True)
