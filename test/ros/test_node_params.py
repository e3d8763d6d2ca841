"""The node's parameters over real rclpy: descriptors, refused sets with their reason, accepted sets
that change the next plan, start-up errors that name the parameter, config/gmd.yaml listing every
parameter the node declares, and the 30 it declares (their rule table: ros/test_params.py)."""
from __future__ import annotations

import os

import numpy as np
import pytest
import yaml
from harness import PARAMETERS, TOP, action_goal, action_server_ready, grid_msg, motion_request, serving, tiny_planner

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
    assert action_server_ready(client, 10.0)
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
        assert node.p("planner.stage2.steps") == 4  # a key the file leaves out keeps its default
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
    r = subprocess.run([sys.executable, "-m", "gmd_ros.ros.lifecycle", "--ros-args", "--params-file", str(bad)],
                       capture_output=True, text=True, timeout=120)
    err = r.stdout + r.stderr
    assert r.returncode == 1, err
    assert "[FATAL]" in err and "failed to start" in err and str(bad) in err, err
    assert "Traceback" not in err


def test_main_logs_a_bad_parameter_and_exits_1(capfd):
    from gmd_ros.ros.lifecycle import main

    rc = main(["gmd_planner", "--ros-args", "-p", "unknown_policy:=maybe", "-p", "require_map:=false"])
    err = capfd.readouterr().err
    assert rc == 1
    assert "[FATAL]" in err and "failed to start" in err and "unknown_policy" in err, err
    assert "Traceback" not in err


def test_the_node_declares_these_30_parameters(served):
    names = set(served.node._parameters) - {"use_sim_time", "start_type_description_service"}
    assert names == PARAMETERS and len(PARAMETERS) == 30


def test_config_yaml_matches_declared_parameters(ros_context, tmp_path):
    """config/gmd.yaml lists every parameter the node declares (typos would be ignored by ROS), and
    a node that loads its planner takes the planner parameters' defaults from planner_config."""
    from rclpy.parameter import Parameter
    from harness import write_tiny_models

    from gmd_ros.ros.node import GmdPlannerNode

    with open(os.path.join(TOP, "config", "gmd.yaml")) as f:
        params = yaml.safe_load(f)["gmd_planner"]["ros__parameters"]

    def flat(d, prefix=""):
        for k, v in d.items():
            if isinstance(v, dict):
                yield from flat(v, f"{prefix}{k}.")
            else:
                yield f"{prefix}{k}", v

    values = dict(flat(params))
    traj, motion = write_tiny_models(str(tmp_path))  # the planner is loaded by the node, from files
    overrides = {**values, "trajectory_model": traj, "motion_model": motion}
    node = GmdPlannerNode(context=ros_context,
                          parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()])
    try:
        declared = set(node._parameters) - {"use_sim_time", "start_type_description_service"}
        assert set(values) == declared, sorted(set(values) ^ declared)
        from gmd_ros.planning.settings import load_settings

        settings = node.planner_settings()  # planner_config '' = config/planner.yaml, device from the node
        assert settings == load_settings(os.path.join(TOP, "config", "planner.yaml")).updated(
            {"models.device": values["device"]})
        assert node._planner.settings == settings
        assert node.p("default_duration") == values["default_duration"]
    finally:
        node.destroy_node()
