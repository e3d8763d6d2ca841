"""The raw-grid plan checks (gmd_ros.plan_checks) on known answers."""
import numpy as np
import pytest
from harness import grid_from_boxes

from gmd_ros import plan_checks
from gmd_ros.types import Pose2D


def test_plan_checks_known_answers():
    g = grid_from_boxes(4.0, 4.0, [(2.0, 2.0, 2.5, 2.5)])
    joints = np.zeros((3, 2, 3))
    joints[:, :, :2] = [1.0, 1.0]
    joints[1, 1, :2] = [2.2, 2.2]    # inside the box
    joints[2, 1, :2] = [9.0, 9.0]    # outside the map
    hits = plan_checks.body_collisions(joints, g)
    assert hits.tolist() == [[False, False], [False, True], [False, True]]
    clear = plan_checks.root_clearance(np.array([[1.0, 1.0], [2.25, 1.5]]), g)
    assert clear[0] == pytest.approx(0.9, abs=0.03) and clear[1] == pytest.approx(0.5, abs=0.03)
    xy = np.stack([np.arange(20) * 0.05, np.zeros(20)], -1)
    assert plan_checks.speed_burst(xy) == pytest.approx(1.0)
    xy[-1, 0] += 0.3                 # a 6 m/s jump in the last frame
    assert plan_checks.speed_burst(xy) > 5.0
    root = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 3.1]], np.float32)
    assert plan_checks.goal_error(root, Pose2D(0.0, 0.0, -3.1)) == pytest.approx(5.0)
