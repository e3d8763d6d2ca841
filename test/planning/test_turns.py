"""Turns on the spot (gmd_ros.planning.turns): a start or a goal heading across the route adds the
time to turn, and the route's reference stands that long."""
import math

import numpy as np
import pytest

from gmd_ros.planner import PlannerSettings
from gmd_ros.types import MotionRequest, Pose2D


def test_a_start_facing_away_stands_to_turn_and_takes_longer():
    """A start yaw 180 degrees from the route: the duration grows by the turn's time and the route's
    reference stands that long before it walks off; a goal heading across the arrival, after it."""
    from gmd_ros.planning.long_goals import request_route, split_request
    from gmd_ros.planning.problem import PlanProblem
    from gmd_ros.planning.turns import TURN_RATE, FREE_TURN, route_turns

    lim = PlannerSettings().limits
    ahead = MotionRequest(text="a person walks", goal=Pose2D(2.0, 0.0, 0.0), duration=1.0)
    away = MotionRequest(text="a person walks", start=Pose2D(0.0, 0.0, math.pi), goal=Pose2D(2.0, 0.0, math.pi / 2),
                         duration=1.0)
    turns = route_turns(away, request_route(away))
    assert turns == pytest.approx(((math.pi - FREE_TURN) / TURN_RATE, (math.pi / 2 - FREE_TURN) / TURN_RATE))
    assert route_turns(ahead, request_route(ahead)) == (0.0, 0.0)
    assert route_turns(MotionRequest(text="a person walks backwards", start=Pose2D(0.0, 0.0, math.pi),
                                     goal=Pose2D(2.0, 0.0, math.pi)), request_route(away)) == (0.0, 0.0)
    pa, pb = split_request(ahead, lim)[0], split_request(away, lim)[0]
    assert pb.request.duration >= pa.request.duration + sum(turns) - 0.5
    prob = PlanProblem.from_request(pb.request, pb.route, pb.ramps)
    h0, h1 = prob.holds
    assert h0 == round(turns[0] * 20) and h1 == round(turns[1] * 20)
    ref = prob.reference().numpy()
    step = np.linalg.norm(np.diff(ref, axis=0), axis=-1)
    assert step[:h0].max() < 1e-9 and step[len(step) - h1:].max() < 1e-9 and step[h0:len(step) - h1].min() >= 0
    assert step[h0 + 8:len(step) - h1 - 8].min() > 0.02  # and walks in between
