"""The node's parameters over real rclpy: descriptors, refused sets with their reason, accepted sets
that change the next plan, start-up errors that name the parameter, and the one table of rules
every parameter is checked and described by."""
from __future__ import annotations

import numpy as np
import pytest

from harness import action_goal, grid_msg, motion_request, serving, tiny_planner

pytestmark = pytest.mark.ros


@pytest.fixture
def served(ros_context):
    with serving(ros_context, {"require_map": False, "playback": False, "publish_sdf": False}) as h:
        yield h


def param_client(h):
    from rclpy.parameter_client import AsyncParameterClient

    client = AsyncParameterClient(h.client, f"{h.namespace}/gmd_planner")
    assert client.wait_for_services(timeout_sec=10.0)
    return client


def set_remote(h, client, **values):
    """``ros2 param set`` through the parameter service: the SetParametersResult per value."""
    from rclpy.parameter import Parameter

    fut = client.set_parameters([Parameter(k.replace("__", "."), value=v) for k, v in values.items()])
    assert h.wait_for(fut.done, 10.0)
    return fut.result().results


def action_plan(h, req):
    """Plan through the action: (result, [(progress, stage)])."""
    from rclpy.action import ActionClient

    from gmd_ros.action import GenerateMotion as GenerateMotionAction

    client = getattr(h, "_action_client", None) or ActionClient(h.client, GenerateMotionAction, "plan_motion")
    h._action_client = client
    assert client.wait_for_server(timeout_sec=10.0)
    feedback = []
    fut = client.send_goal_async(action_goal(req), feedback_callback=lambda m: feedback.append(
        (m.feedback.progress, m.feedback.stage)))
    assert h.wait_for(fut.done, 10.0)
    handle = fut.result()
    assert handle.accepted
    res = handle.get_result_async()
    assert h.wait_for(res.done, 60.0)
    return res.result().result, feedback


@pytest.mark.parametrize("name, value, fragment", [
    ("planner.stage1.steps", -3, "out of range"),
    ("planner.limits.max_candidates", 0, "out of range"),
    ("planner.limits.long_goals", "sometimes", "not one of extend, segments, reject"),
    ("unknown_policy", "maybe", "not one of obstacle, free"),
    ("plan_timeout", -1.0, "must be > 0"),
    ("plan_timeout", 0.0, "must be > 0"),
    ("plan_timeout", float("inf"), "not a finite number"),
    ("planner.stage2.guidance.scale", float("nan"), "out of range"),  # rclpy checks the descriptor first
    ("planner.stage2.guidance.scale", -5.0, "out of range"),
    ("default_duration", float("inf"), "not a finite number"),
    ("static_frames", ["odom 1 2"], "must be 'frame_id x y yaw'"),
    ("map_frame", " ", "must not be empty"),
    ("device", "cuda", "read-only"),
    ("max_queue", 9, "read-only"),
    ("replan_rate", 11.0, "out of range"),
])
def test_a_bad_value_is_refused_with_a_reason_naming_the_parameter(served, name, value, fragment):
    client = param_client(served)
    before = served.node.p(name)
    [result] = set_remote(served, client, **{name.replace(".", "__"): value})
    assert not result.successful
    assert name in result.reason and fragment in result.reason, result.reason
    assert served.node.p(name) == before
    assert served.call(motion_request()).success  # the node still plans with the old values


def test_descriptors_carry_ranges_choices_and_read_only(served):
    client = param_client(served)
    fut = client.describe_parameters(["planner.stage1.steps", "planner.stage2.guidance.scale", "unknown_policy",
                                      "device", "plan_timeout", "planner.limits.long_goals"])
    assert served.wait_for(fut.done, 10.0)
    steps, scale, unknown, device, timeout, long_goals = fut.result().descriptors
    assert (steps.integer_range[0].from_value, steps.integer_range[0].to_value) == (1, 10000)
    assert scale.floating_point_range[0].from_value == 0.0
    assert "one of: obstacle, free" in unknown.description
    assert "one of: extend, segments, reject" in long_goals.description
    assert device.read_only and not steps.read_only
    assert "(> 0)" in timeout.description


def test_a_good_value_changes_the_next_plan(served):
    client = param_client(served)
    result, feedback = action_plan(served, motion_request(seed=1))
    assert result.success, result.error_msg
    assert [s for _, s in feedback].count("trajectory") == 2  # FAST: 2 + 1 steps
    assert all(r.successful for r in set_remote(served, client, planner__stage1__steps=5,
                                                  planner__stage2__steps=3))
    result, feedback = action_plan(served, motion_request(seed=1))
    assert result.success, result.error_msg
    stages = [s for _, s in feedback]
    assert (stages.count("trajectory"), stages.count("motion")) == (5, 3), feedback


def test_map_frame_and_static_frames_take_effect(served):
    from gmd_ros.types import Status

    client = param_client(served)
    req = motion_request()
    req.start.header.frame_id = req.goal.header.frame_id = "odom"
    res = served.call(req)
    assert res.error_code == Status.INVALID_REQUEST and "odom" in res.error_msg
    assert all(r.successful for r in set_remote(served, client, map_frame="odom"))
    res = served.call(req)
    assert res.success, res.error_msg
    assert res.plan.header.frame_id == "odom"
    assert all(r.successful for r in set_remote(served, client, static_frames=["base 1.0 0.0 0.0"]))
    req.start.header.frame_id = req.goal.header.frame_id = "base"
    res = served.call(req)
    assert res.success, res.error_msg
    x0 = res.plan.path.poses[0].pose.position.x
    assert x0 == pytest.approx(1.0, abs=0.05)  # (0, 0) in "base" is (1, 0) in odom


def test_unknown_policy_converts_the_last_map_again(served):
    from gmd_ros.types import Status

    client = param_client(served)
    assert all(r.successful for r in set_remote(served, client, require_map=True))
    served.publish_map(grid_msg(np.full((40, 40), -1, np.int8), origin=(-2.0, -2.0)))
    res = served.call(motion_request(goal=(0.5, 0.2), duration=0.5))
    assert res.error_code == Status.START_OCCUPIED and "unknown map cell" in res.error_msg, res.error_msg
    assert all(r.successful for r in set_remote(served, client, unknown_policy="free"))
    res = served.call(motion_request(goal=(0.5, 0.2), duration=0.5))  # the same map, not sent again
    assert res.success, res.error_msg


def test_start_up_errors_name_the_parameter(ros_context):
    from rclpy.exceptions import InvalidParameterValueException
    from rclpy.parameter import Parameter

    from gmd_ros.ros.node import GmdPlannerNode
    from gmd_ros.ros.params import ParameterError

    def build(**values):
        GmdPlannerNode(planner=tiny_planner(), context=ros_context,
                       parameter_overrides=[Parameter(k.replace("__", "."), value=v) for k, v in values.items()])

    with pytest.raises(ParameterError, match="unknown_policy: 'maybe' is not one of obstacle, free"):
        build(unknown_policy="maybe")
    with pytest.raises(InvalidParameterValueException, match="planner.stage1.steps"):
        build(planner__stage1__steps=-3)
    with pytest.raises(ParameterError, match="static_frames"):
        build(static_frames=["odom 1"])


def test_planner_config_gives_the_planner_parameters_their_defaults(ros_context, tmp_path):
    """planner_config: the planner.* defaults of a node that loads its planner; a bad file names it."""
    from rclpy.parameter import Parameter
    from harness import write_tiny_models

    from gmd_ros.ros.node import GmdPlannerNode
    from gmd_ros.ros.params import ParameterError

    traj, motion = write_tiny_models(str(tmp_path))

    def build(config):
        values = {"trajectory_model": traj, "motion_model": motion, "planner_config": str(config),
                  "require_map": False, "playback": False}
        return GmdPlannerNode(context=ros_context, parameter_overrides=[Parameter(k, value=v)
                                                                         for k, v in values.items()])

    good = tmp_path / "planner.yaml"
    good.write_text("planner:\n  stage1:\n    steps: 3\n  limits:\n    long_goals: reject\n")
    node = build(good)
    try:
        assert (node.p("planner.stage1.steps"), node.p("planner.limits.long_goals")) == (3, "reject")
        assert node.p("planner.stage2.steps") == 7  # a key the file leaves out keeps its default
        assert node._planner.settings.stage1.steps == 3
    finally:
        node.destroy_node()
    bad = tmp_path / "bad.yaml"
    bad.write_text("planner:\n  stage1:\n    stepz: 3\n")
    with pytest.raises(ParameterError, match=r"parameter planner_config: .*bad\.yaml.*'stage1\.stepz'"):
        build(bad)


def test_a_params_file_with_a_yaml_error_ends_the_node_process_with_a_fatal_line_and_code_1(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "gmd.yaml"
    bad.write_text("gmd_planner:\n  ros__parameters:\n    device: [cpu\n")
    r = subprocess.run([sys.executable, "-m", "gmd_ros.ros.node", "--ros-args", "--params-file", str(bad)],
                       capture_output=True, text=True, timeout=120)
    err = r.stdout + r.stderr
    assert r.returncode == 1, err
    assert "[FATAL]" in err and "failed to start" in err and str(bad) in err, err
    assert "Traceback" not in err


def test_main_logs_a_bad_parameter_and_exits_1(capfd):
    from gmd_ros.ros.node import main

    rc = main(["gmd_planner", "--ros-args", "-p", "unknown_policy:=maybe", "-p", "require_map:=false"])
    err = capfd.readouterr().err
    assert rc == 1
    assert "[FATAL]" in err and "failed to start" in err and "unknown_policy" in err, err
    assert "Traceback" not in err


PARAMETERS = {
    "trajectory_model", "motion_model", "device", "torch_threads", "robot", "map_frame", "static_frames",
    "require_map", "occupied_threshold", "unknown_policy", "body_radius", "planner_config", "default_text",
    "default_duration", "default_candidates", "start_x", "start_y", "start_yaw", "max_queue", "plan_timeout",
    "max_map_cells", "publish_sdf", "playback", "replan_rate",
    "planner.stage1.steps", "planner.stage2.steps", "planner.stage1.guidance.scale", "planner.stage2.guidance.scale",
    "planner.limits.max_candidates", "planner.limits.long_goals"}


def test_the_node_declares_these_30_parameters(served):
    names = set(served.node._parameters) - {"use_sim_time", "start_type_description_service"}
    assert names == PARAMETERS and len(PARAMETERS) == 30


def _all_defaults():
    from gmd_ros.planning.settings import default_config_path, load_settings
    from gmd_ros.ros import params

    template = load_settings(default_config_path())
    table = {**params.NODE_PARAMETERS, **params.planner_parameters(template)}
    return template, table


def test_every_parameter_refuses_what_its_rule_refuses_naming_itself_and_the_rule():
    """Walks every parameter: the defaults pass; every number refuses NaN, +inf and -inf, and a
    value past each end of its range; every string with choices refuses another string; every value
    refuses one of another type. Each refusal names the parameter and the rule."""
    from gmd_ros.ros import params

    template, table = _all_defaults()
    defaults = {n: p.default for n, p in table.items()}
    params.check(dict(defaults), template)
    assert set(table) == PARAMETERS

    def refused(name, value, rule):
        with pytest.raises(params.ParameterError) as err:
            params.check({**defaults, name: value}, template, [name])
        assert f"parameter {name}: " in str(err.value) and rule in str(err.value), (name, value, str(err.value))

    for name, (default, rule) in table.items():
        if isinstance(default, bool):
            refused(name, 1, "not true or false")
        elif isinstance(default, (int, float)):
            refused(name, "1", "is not")
            if isinstance(default, float):
                for bad in (float("nan"), float("inf"), float("-inf")):
                    refused(name, bad, "not a finite number")
            else:
                refused(name, 0.5, "not an integer")
            assert rule.hi is not None, name  # every number has an upper bound
            refused(name, type(default)(rule.hi + 1), "out of range")
            if rule.lo is not None:
                refused(name, type(default)(rule.lo - 1), "out of range")
            else:
                assert rule.above is not None, name
                refused(name, type(default)(rule.above), f"must be > {rule.above:g}")
        elif isinstance(default, str):
            refused(name, 3, "not a string")
            if rule.choices:
                refused(name, "bogus", f"not one of {', '.join(rule.choices)}")
        else:
            refused(name, "odom 0 0 0", "not a list")


def test_the_ros_descriptors_come_from_the_same_rules():
    from gmd_ros.ros import params

    _template, table = _all_defaults()
    for name, param in table.items():
        d = params.descriptor(name, param)
        assert d.description == param.rule.describe() and d.read_only == param.rule.read_only
        ranges = list(d.integer_range) + list(d.floating_point_range)
        if param.rule.lo is not None:
            assert [(r.from_value, r.to_value) for r in ranges] == [(param.rule.lo, param.rule.hi)], name
        else:
            assert not ranges, name
