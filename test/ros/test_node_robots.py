"""The node's joint output over real rclpy (tiny random models: plumbing and limits, not quality)."""
from __future__ import annotations

import time

import numpy as np
import pytest
from harness import NodeHarness, node_planner, walk_request

pytestmark = pytest.mark.ros


def _expected(robot):
    from gmd_ros.robots import avatar
    from gmd_ros.robots.config import load_robot_config
    from gmd_ros.robots.model import RobotModel

    if robot == "avatar":
        lo, hi, _ = avatar.joint_limits()
        return avatar.joint_names(), {n: (a, b) for n, a, b in zip(avatar.joint_names(), lo, hi)}
    cfg = load_robot_config(robot)
    model = RobotModel(cfg.urdf, cfg.base_link, {})
    return model.joint_names, {n: (lo, hi) for n, lo, hi in zip(model.joint_names, model.limits.lower,
                                                                 model.limits.upper)}


@pytest.mark.parametrize("robot", ["g1", "h1", "avatar"])
def test_plan_publishes_joint_trajectory_states_and_latched_description(ros_context, robot):
    from nav_msgs.msg import Path
    from sensor_msgs.msg import JointState
    from std_msgs.msg import String
    from trajectory_msgs.msg import JointTrajectory

    from gmd_ros.ros.joint_output import LATCHED

    h = NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": True, "robot": robot})
    try:
        time.sleep(0.2)  # the description was published at start-up: a late subscriber must still get it
        got = {"states": []}
        h.client.create_subscription(String, "robot_description", lambda m: got.setdefault("desc", m), LATCHED)
        h.client.create_subscription(JointTrajectory, "gmd/joint_trajectory",
                                     lambda m: got.setdefault("traj", m), LATCHED)
        h.client.create_subscription(JointState, "gmd/joint_states", lambda m: got["states"].append(m), 10)
        h.client.create_subscription(Path, "gmd/base_path", lambda m: got.setdefault("base", m), LATCHED)
        assert h.wait_for(lambda: "desc" in got, 10.0), "robot_description is not latched"
        assert got["desc"].data.lstrip().startswith("<") and "<robot" in got["desc"].data
        res = h.call(walk_request(duration=2.0))
        assert res.success, res.error_msg
        assert "no joint output" not in res.error_msg
        costs = dict(zip(res.plan.cost_names, res.plan.cost_values))
        assert costs["robot.limit_violations"] >= 0 and "robot.velocity_violations" in costs
        if robot != "avatar":  # a robot's plan also carries its self-collision and balance figures
            from gmd_ros.robots.balance import FIGURES

            assert {f"robot.{k}" for k in FIGURES} <= set(costs), sorted(costs)
        assert h.wait_for(lambda: "traj" in got, 30.0), "no gmd/joint_trajectory after a plan"
        assert h.wait_for(lambda: len(got["states"]) >= 3, 10.0), "no gmd/joint_states playback"
        names, limits = _expected(robot)
        traj = got["traj"]
        assert list(traj.joint_names) == names
        assert len(traj.points) == 40
        t = np.array([p.time_from_start.sec + 1e-9 * p.time_from_start.nanosec for p in traj.points])
        assert np.all(np.diff(t) > 0) and np.allclose(np.diff(t), 0.05)
        q = np.array([p.positions for p in traj.points])
        v = np.array([p.velocities for p in traj.points])
        assert q.shape == v.shape == (40, len(names)) and np.all(np.isfinite(v))
        lo = np.array([limits[n][0] for n in names])  # the URDF's limits (the avatar's: its own)
        hi = np.array([limits[n][1] for n in names])
        assert np.all(q >= lo - 1e-6) and np.all(q <= hi + 1e-6)
        state = got["states"][-1]
        assert set(names) <= set(state.name) and len(state.position) == len(state.name) == len(state.velocity)
        if robot == "avatar":
            assert "base" not in got
        else:
            assert h.wait_for(lambda: "base" in got, 10.0), "no gmd/base_path after a plan"
            assert len(got["base"].poses) == 40 and got["base"].header.frame_id == "map"
    finally:
        h.close()


class _Wrapped:
    """A planner whose results pass through ``change(result)`` (fault injection at the plan's end)."""

    def __init__(self, planner, change):
        self.planner, self.change = planner, change

    def plan(self, *args, **kwargs):
        return self.change(self.planner.plan(*args, **kwargs))


def test_a_plan_the_robot_cannot_take_is_answered_with_the_reason(ros_context):
    from trajectory_msgs.msg import JointTrajectory

    from gmd_ros.ros.joint_output import LATCHED

    def broken(result):
        result.joints = result.joints.copy()
        result.joints[3, 7] = np.nan  # one joint of one frame undefined: no robot pose fits it
        return result

    h = NodeHarness(ros_context, _Wrapped(node_planner(), broken), {"require_map": False, "playback": False,
                                                                 "robot": "h1"})
    try:
        got = []
        h.client.create_subscription(JointTrajectory, "gmd/joint_trajectory", got.append, LATCHED)
        res = h.call(walk_request(duration=2.0))
        assert res.success, res.error_msg  # the plan itself stands
        assert "no joint output (h1): ValueError" in res.error_msg and "NaN" in res.error_msg, res.error_msg
        time.sleep(0.3)
        assert not got
    finally:
        h.close()


def test_a_call_in_flight_at_shutdown_is_answered(ros_context):
    """Shutdown begins while the plan finishes: the retargeting stops and the call gets its answer."""
    import threading

    holder = {}

    def shut_down(result):
        t = threading.Thread(target=holder["node"].begin_shutdown, daemon=True)
        t.start()
        end = time.monotonic() + 5.0
        while not holder["node"].shutting_down() and time.monotonic() < end:
            time.sleep(0.01)
        return result

    h = NodeHarness(ros_context, _Wrapped(node_planner(), shut_down), {"require_map": False, "playback": False,
                                                                    "robot": "g1"})
    holder["node"] = h.node
    try:
        res = h.call(walk_request(duration=2.0), timeout=20.0)
        assert res.success, res.error_msg
        assert "no joint output (g1): Cancelled" in res.error_msg and "shutting down" in res.error_msg
    finally:
        h.close()


def test_bad_robot_parameter_fails_at_start_naming_it(ros_context):
    with pytest.raises(ValueError, match="robot='r2d2'"):
        NodeHarness(ros_context, node_planner(), {"require_map": False, "playback": False, "robot": "r2d2"})
