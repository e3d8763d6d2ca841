"""Route-first planning (gmd_ros.route, planning.long_goals) and the raw-grid plan checks."""
import math

import numpy as np
import pytest

from gmd_ros import plan_checks
from gmd_ros.maps import OccupancyGrid, SignedDistanceField
from gmd_ros.planner import Planner, PlannerSettings
from gmd_ros.planning.long_goals import split_request
from gmd_ros.planning.settings import LimitSettings
from gmd_ros.route import coast_steps, free_run, pace_for_text, plan_route, ramp_profile, retime
from gmd_ros.planning.turns import route_turns
from gmd_ros.types import MotionRequest, PlanningError, Pose2D, Status
from gmd_ros.models.tiny import tiny_motion_model, tiny_trajectory_model

RES = 0.05


def grid_from_boxes(w_m, h_m, boxes, res=RES) -> OccupancyGrid:
    """A walled hall w x h metres (origin 0, 0) with occupied boxes (x0, y0, x1, y1)."""
    a = np.zeros((int(h_m / res), int(w_m / res)), np.int8)
    a[:2], a[-2:], a[:, :2], a[:, -2:] = 100, 100, 100, 100
    for x0, y0, x1, y1 in boxes:
        a[int(y0 / res):int(y1 / res), int(x0 / res):int(x1 / res)] = 100
    return OccupancyGrid.from_array(a, res, Pose2D(0.0, 0.0, 0.0))


@pytest.fixture(scope="module")
def rack():
    """An 8 x 5 m hall with a rack from the left wall to x = 5.5 at y = 2.1 .. 2.9."""
    return SignedDistanceField.from_grid(grid_from_boxes(8.0, 5.0, [(0.0, 2.1, 5.5, 2.9)]), inflation=0.25)


@pytest.fixture(scope="module")
def walled_room():
    """A 10 x 6 m hall with a closed room (walls all round) in its right part."""
    boxes = [(6.0, 0.0, 6.15, 6.0)]  # a wall from floor to ceiling: the right part has no door
    return SignedDistanceField.from_grid(grid_from_boxes(10.0, 6.0, boxes), inflation=0.25)


def test_pace_for_text():
    assert pace_for_text("a person walks forward") == pytest.approx(1.3)
    assert pace_for_text("a person runs quickly") == pytest.approx(3.0)
    assert pace_for_text("someone walks slowly") == pytest.approx(0.8)
    assert pace_for_text("") == pytest.approx(1.3)


def test_ramp_profile_speeds_up_and_slows_down():
    u = ramp_profile(41, True, True, 6)
    v = np.diff(u)
    assert u[0] == 0.0 and u[-1] == pytest.approx(1.0) and np.all(v > 0)
    assert v[0] < 0.2 * v[20] and v[-1] < 0.2 * v[20]           # slow at both ends
    assert np.allclose(v[8:32], v[20])                          # constant pace between
    w = np.diff(ramp_profile(41, False, False, 6))
    assert np.allclose(w, w[0])                                 # a join keeps its pace


@pytest.mark.parametrize("a, b", [((1.5, 1.2), (1.5, 3.8)),     # around the rack: costs more than the bound
                                  ((1.0, 1.0), (7.0, 4.0)),     # an open diagonal, within it
                                  ((6.5, 1.0), (6.5, 4.0))])    # past the rack's end
def test_the_bounded_search_finds_the_whole_maps_shortest_path(rack, a, b):
    from scipy.sparse.csgraph import dijkstra

    from gmd_ros.route import route_graph

    g = route_graph(rack)
    ia, ib = (g.node(g.cell(p)) for p in (a, b))
    _, pred = dijkstra(g.graph, indices=ia, return_predecessors=True)  # the whole map, no bound
    node, cells = ib, []
    while node >= 0:
        cells.append(node)
        node = pred[node]
    path = g.shortest(a, b)
    assert len(path) == len(cells)
    r, c = g.cells(np.array(cells[::-1]))
    centres = np.stack([(c + 0.5) * g.cell_size, (r + 0.5) * g.cell_size], -1)
    assert np.allclose(path[1:-1], centres[1:-1])


def test_route_goes_around_the_rack(rack):
    a, b = (1.5, 1.2), (1.5, 3.8)  # 2.6 m apart in a straight line, through the rack
    r = plan_route(rack, [a, b])
    assert r.length > 2 * 4.0 + 1.6                             # round the far end at x = 5.5
    assert np.allclose(r.points[0], a) and np.allclose(r.points[-1], b)
    assert float(rack.query_np(r.points).min()) > 0.0           # the root fits all the way
    assert r.points[:, 0].max() > 5.5


def test_the_route_keeps_its_distance_from_a_pillar_the_straight_line_grazes():
    """The step cost grows near obstacles (1 + 10 exp(-d / 0.15)): a route past a pillar bows
    away from it instead of taking the shortest line, which grazes its inflated edge."""
    pillar = SignedDistanceField.from_grid(grid_from_boxes(8.0, 6.0, [(3.5, 2.0, 4.5, 3.0)]), inflation=0.25)
    a, b = (1.0, 3.3), (7.0, 3.3)   # 0.3 m above the pillar's top edge: 0.05 m inflated clearance
    line = np.stack([np.linspace(a[0], b[0], 200), np.full(200, a[1])], -1)
    assert float(pillar.query_np(line).min()) == pytest.approx(0.05, abs=0.03)
    r = plan_route(pillar, [a, b])
    assert float(pillar.query_np(r.points).min()) > 0.3
    assert r.length < 1.2 * 6.0     # a bow (on the 8-connected grid), not a detour


def test_walled_off_goal_is_no_route_naming_the_goal(walled_room):
    with pytest.raises(PlanningError) as e:
        plan_route(walled_room, [(2.0, 3.0), (8.0, 3.0)])
    assert e.value.status == Status.NO_VALID_PLAN
    assert "the goal (8.00, 3.00)" in e.value.message and "not connected to the start" in e.value.message


def test_goal_behind_a_rack_gets_the_route_duration(rack):
    # it leaves along +x and arrives along -x, facing the goal yaw: no turn on the spot at either end
    req = MotionRequest(start=Pose2D(1.5, 1.2, 0.0), goal=Pose2D(1.5, 3.8, math.pi), duration=6.0, seed=0)
    (piece,) = split_request(req, LimitSettings(), sdf=rack)
    assert sum(route_turns(req, piece.route)) == 0.0
    need = piece.route.length / 1.3 + 0.6
    assert need > 6.0 and piece.request.duration == pytest.approx(min(9.8, math.ceil(need * 2) / 2))


def test_retime_keeps_shape_and_anchors():
    import torch

    t = np.linspace(0, 1, 40) ** 2  # a path that accelerates
    path = torch.tensor(np.stack([t * 4.0, np.sin(t * 3.0)], -1)[None], dtype=torch.float32)
    out = retime(path, [39], ramps=(False, False))
    assert torch.allclose(out[0, [0, -1]], path[0, [0, -1]])
    step = torch.linalg.norm(torch.diff(out[0], dim=0), dim=-1)
    assert float(step.max() - step.min()) < 0.02 * float(step.mean()) + 1e-3  # even pace


def test_coast_steps_walk_on_then_come_to_rest():
    s = coast_steps(31, 20, 6)                                  # 30 steps, at rest 20 in
    v = np.diff(s)
    assert s[0] == 0.0 and np.allclose(v[:14], 1.0)             # the pace it starts with
    assert np.all(np.diff(v[14:20]) < 0) and v[19] < 0.1        # slows over the last 6 steps
    assert np.allclose(v[20:], 0.0)                             # and stands
    assert s[-1] == pytest.approx(20 - 3)                       # 14 + 6 x 0.5 steps
    assert coast_steps(31, 99, 6)[-1] == pytest.approx(30 - 3)  # at most all of them


def test_free_run_stops_before_a_wall(rack):
    # from (6.5, 2.5) along -x the rack's end (x = 5.5, inflated 0.25 m) is 0.75 m away
    run = free_run(rack, (6.5, 2.5), (-1.0, 0.0), 0.1, 5.0)
    assert 0.5 <= run <= 0.65
    assert float(rack.query_np(np.array([[6.5 - run, 2.5]]))[0]) > 0.1
    assert free_run(rack, (6.5, 1.0), (0.0, 1.0), 0.1, 1.0) == pytest.approx(1.0)  # open: max_len
    assert free_run(None, (0.0, 0.0), (1.0, 0.0), 0.1, 3.0) == 3.0
    assert free_run(rack, (6.5, 1.0), (0.0, 0.0), 0.1, 3.0) == 0.0


def test_retime_coasts_after_the_last_anchor():
    import torch

    path = torch.tensor(np.stack([np.linspace(0, 3.0, 60), np.zeros(60)], -1)[None], dtype=torch.float32)
    out = retime(path, [30], ramps=(False, True), ramp_frames=6, coast=20)
    step = torch.linalg.norm(torch.diff(out[0], dim=0), dim=-1).numpy()
    assert torch.allclose(out[0, [0, 30, 59]], path[0, [0, 30, 59]])
    assert np.allclose(step[:30], step[0], rtol=1e-4)           # the leg before keeps its pace
    assert step[30] > 0.9 * step[0] and step[49] < 0.2 * step[0]  # walks on, then slows
    assert np.allclose(step[50:], 0.0, atol=1e-6)               # at rest 20 frames after the anchor


@pytest.fixture(scope="module")
def planner():
    s = PlannerSettings().updated({"stage1.steps": 4, "stage2.steps": 3})
    return Planner(tiny_trajectory_model(), tiny_motion_model(), s)


def test_long_goal_plans_in_continuous_segments(models_far):
    req = MotionRequest(goal=Pose2D(25.0, 0.0, 0.0), duration=6.0, seed=3)
    pieces = split_request(req, models_far.settings.limits, models_far.reach)
    assert len(pieces) >= 3
    r = models_far.plan(req)
    assert r.ok, r.message
    v = plan_checks.root_speeds(r.root)
    assert np.abs(np.diff(v)).max() <= 0.5                     # no change of speed above 0.5 m/s per frame
    assert np.linalg.norm(r.root[-1, :2] - [25.0, 0.0]) < 0.05
    step = models_far.frame_step  # each piece rounded up to the models' frame step
    assert len(r.root) == sum(-(-p.request.num_frames // step) * step for p in pieces) - (len(pieces) - 1)


@pytest.fixture(scope="module")
def models_far(planner):
    """The tiny models reach about 3.6 m: allow the segments a 25 m goal needs."""
    return Planner(planner.trajectory_stage.model, planner.motion_stage.model,
                   planner.settings.updated({"limits.max_segments": 10}))


def test_walled_off_goal_plan_fails_without_a_trajectory(planner, walled_room):
    r = planner.plan(MotionRequest(start=Pose2D(2.0, 3.0, 0.0), goal=Pose2D(8.0, 3.0, 0.0), seed=0),
                     sdf=walled_room)
    assert r.status == Status.NO_VALID_PLAN and "the goal (8.00, 3.00)" in r.message
    assert r.root.shape[0] == 0 and r.joints.shape[0] == 0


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


def test_the_graph_of_an_updated_field_equals_a_new_graph_of_it():
    from gmd_ros.maps import OccupancyGrid, sdf_from_grid
    from gmd_ros.route import RouteGraph, route_graph
    from gmd_ros.types import Pose2D

    a = np.zeros((120, 160), np.int8)
    a[40:80, 60:64] = 100
    old = sdf_from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D()))
    before = route_graph(old)
    b = a.copy()
    b[20:100, 100:104] = 100  # a new wall
    new = sdf_from_grid(OccupancyGrid.from_array(b, 0.05, Pose2D()), previous=old)
    g, fresh = route_graph(new), RouteGraph(new)
    assert g is not before and np.array_equal(g.graph.data, fresh.graph.data)
    assert np.array_equal(g.free, fresh.free)
    assert np.array_equal(g.shortest((1.0, 1.0), (7.0, 4.0)), fresh.shortest((1.0, 1.0), (7.0, 4.0)))
    assert not np.array_equal(before.graph.data, g.graph.data)  # the old field's graph is left as it was
