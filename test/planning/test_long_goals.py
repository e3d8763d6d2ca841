"""Long goals (gmd_ros.planning.long_goals): a request kept, extended or cut into segments along
its route, and the segments merged into one motion without a jump."""
import math
from dataclasses import replace

import numpy as np
import pytest
from harness import rack_hall, stretched_walk

from gmd_ros import frames
from gmd_ros.motion import plausibility as P
from gmd_ros.planning.long_goals import split_request
from gmd_ros.planning.settings import LimitSettings
from gmd_ros.planning.turns import route_turns
from gmd_ros.types import MotionRequest, PlanningError, Pose2D


@pytest.fixture(scope="module")
def rack():
    """An 8 x 5 m hall with a rack from the left wall to x = 5.5 at y = 2.1 .. 2.9."""
    return rack_hall()


def test_split_request_keeps_extends_or_segments():
    """The route decides: kept when the duration suffices at a walk (1.3 m/s plus the ramps),
    extended when not, cut into pieces along the route beyond one window."""
    from gmd_ros.planning.long_goals import split_request
    from gmd_ros.planning.settings import LimitSettings

    lim = LimitSettings()
    near = MotionRequest(goal=Pose2D(2.0, 0.0, 0.0), duration=3.0, seed=1)
    (p,) = split_request(near, lim)
    assert p.request == near and p.route.length == pytest.approx(2.0) and p.ramps == (True, True)
    far = MotionRequest(goal=Pose2D(8.0, 0.0, 0.0), duration=3.0, seed=1)  # 8 / 1.3 + 0.6 = 6.75 s
    (ext,) = split_request(far, lim)
    assert ext.request.duration == 7.0 and ext.request.goal == far.goal
    run = replace(far, text="a person runs forward")  # 8 / 3.0 + 0.6 = 3.27 s
    assert split_request(run, lim)[0].request.duration == 3.5
    very_far = MotionRequest(goal=Pose2D(30.0, 0.0, 0.0), duration=3.0, seed=1)
    segs = split_request(very_far, lim)
    assert len(segs) == 3 and segs[-1].request.goal == very_far.goal
    assert [s.request.seed for s in segs] == [2, 3, 4]
    assert [s.ramps for s in segs] == [(True, False), (False, False), (False, True)]
    # inner goals lie on the route, facing along it, and each piece starts where the last one ends
    assert segs[0].request.goal.x == pytest.approx(10.0, abs=0.1) and segs[0].request.goal.yaw == pytest.approx(0.0)
    assert all(s.request.use_goal_heading for s in segs)
    assert np.allclose(segs[1].route.points[0], segs[0].route.points[-1])
    with pytest.raises(PlanningError, match="reach"):
        split_request(far, replace(lim, long_goals="reject"))


def test_goal_behind_a_rack_gets_the_route_duration(rack):
    # it leaves along +x and arrives along -x, facing the goal yaw: no turn on the spot at either end
    req = MotionRequest(start=Pose2D(1.5, 1.2, 0.0), goal=Pose2D(1.5, 3.8, math.pi), duration=6.0, seed=0)
    (piece,) = split_request(req, LimitSettings(), sdf=rack)
    assert sum(route_turns(req, piece.route)) == 0.0
    need = piece.route.length / 1.3 + 0.6
    assert need > 6.0 and piece.request.duration == pytest.approx(min(9.8, math.ceil(need * 2) / 2))


def test_segments_are_merged_without_a_jump():
    """merge_segments fades each segment onto the last one's final frame: a 1 m jump between two
    segments' bodies becomes a motion no faster than its own, and the figures are the whole motion's."""
    from gmd_ros.motion.representation import joints_to_features
    from gmd_ros.planning.long_goals import merge_segments
    from gmd_ros.planning.best_of import global_rotations
    from gmd_ros.types import MotionResult, Status

    clean, _ = stretched_walk(60)
    ros = frames.hml_to_ros(clean)

    def part(j, clearance):
        return MotionResult(Status.OK, "", joints=j.astype(np.float32), root=np.zeros((len(j), 3), np.float32),
                            rotations=global_rotations(j).astype(np.float32),
                            features=np.zeros((len(j), 263), np.float32),
                            costs={"min_clearance": clearance, "min_body_clearance": clearance, "goal_error": 0.0})

    a, b = ros[:31], np.array(ros[30:])
    b[..., 1] += 1.0  # the second segment's body 1 m to the side
    out = merge_segments([part(a, 0.5), part(b, 0.2)], "a person walks")
    assert len(out.joints) == 60
    assert P.joint_speed(frames.ros_to_hml(out.joints)).max() < P.joint_speed(clean).max() + 1.0 / 10 * 20 * 1.6
    assert out.costs["min_body_clearance"] == 0.2 and out.costs["min_clearance"] == 0.2  # the worst segment
    assert out.costs["fastest_joint"] == pytest.approx(P.joint_speed(frames.ros_to_hml(out.joints)).max(), rel=1e-4)
