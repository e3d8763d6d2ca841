"""The plan problem (gmd_ros.planning.problem): after the last keyframe the reference coasts to
rest, short of an obstacle; which ends are free."""
import math

import numpy as np
import pytest
from harness import rack_hall

from gmd_ros.models.tiny import tiny_motion_model, tiny_trajectory_model
from gmd_ros.planner import Planner, PlannerSettings
from gmd_ros.planning.long_goals import split_request
from gmd_ros.types import MotionRequest, Pose2D


@pytest.fixture(scope="module")
def rack():
    """An 8 x 5 m hall with a rack from the left wall to x = 5.5 at y = 2.1 .. 2.9."""
    return rack_hall()


@pytest.fixture(scope="module")
def planner():
    s = PlannerSettings().updated({"stage1.steps": 4, "stage2.steps": 3})
    return Planner(tiny_trajectory_model(), tiny_motion_model(), s)


def _keyframe_problem(planner, sdf=None, **kw):
    from gmd_ros.planning.problem import PlanProblem
    from gmd_ros.types import Keyframe

    req = MotionRequest(start=Pose2D(6.5, 1.0, math.pi / 2), duration=4.0, seed=0,
                        keyframes=(Keyframe(1.0, 6.5, 2.0), Keyframe(2.0, 6.5, 3.5)), **kw)
    (piece,) = split_request(req, planner.settings.limits, sdf=sdf)
    return PlanProblem.from_request(piece.request, piece.route, piece.ramps, planner._coast(piece, sdf))


def test_after_the_last_keyframe_the_reference_coasts_to_rest(planner):
    from gmd_ros import frames

    p = _keyframe_problem(planner)
    assert p.coast is not None and p.coast_frames() == 39           # room for all 39 frames after 2 s
    ref = frames.canonical_to_map(p.reference().double().numpy(), p.start)
    step = np.linalg.norm(np.diff(ref, axis=0), axis=1)
    assert np.allclose(ref[40], (6.5, 3.5), atol=1e-5)              # the keyframe, on time
    assert step[40] == pytest.approx(step[35], rel=1e-3)            # the last leg's pace carries on
    assert np.allclose(ref[41:, 0], 6.5, atol=1e-5) and np.all(np.diff(ref[40:, 1]) > 0)  # along it
    assert step[-1] < 0.2 * step[40]                                # at rest at the end
    goal = _keyframe_problem(planner, goal=Pose2D(6.5, 4.0, 0.0))
    assert goal.coast is None                                       # a goal ends the walk itself


def test_the_coast_stops_short_of_an_obstacle(planner, rack):
    from gmd_ros import frames

    # the last leg runs up the gap at x = 6.5 past the rack's end, straight at the hall's top wall
    p = _keyframe_problem(planner, rack)
    assert p.coast < 5.0 - 0.1 - 0.25 - 3.5                         # the wall (2 cells) inflated 0.25 m
    ref = frames.canonical_to_map(p.reference().double().numpy(), p.start)
    assert p.coast_frames() < 39                                     # it comes to rest early
    assert float(rack.query_np(ref).min()) > planner.settings.goals.safe_distance - 1e-6
    assert np.allclose(ref[-10:], ref[-1], atol=1e-6)               # and stands there


def test_only_a_plan_with_nothing_at_its_end_has_a_free_end(planner):
    from gmd_ros.planning.problem import PlanProblem

    text_only = MotionRequest(text="a person walks", duration=4.0, seed=0)
    assert PlanProblem.from_request(text_only).free_end
    assert not _keyframe_problem(planner).free_end                           # keyframes: a route leads
    assert not _keyframe_problem(planner, goal=Pose2D(6.5, 4.0, 0.0)).free_end  # a goal ends it
