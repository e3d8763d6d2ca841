"""The global route (gmd_ros.route): the search on the map, the pace of a text, the reference's
ramps, retiming, coasting and the route graph of an updated field."""
import numpy as np
import pytest
from harness import grid_from_boxes, rack_hall, walled_hall

from gmd_ros.maps import SignedDistanceField
from gmd_ros.route import coast_steps, free_run, pace_for_text, plan_route, ramp_profile, retime
from gmd_ros.types import PlanningError, Status


@pytest.fixture(scope="module")
def rack():
    """An 8 x 5 m hall with a rack from the left wall to x = 5.5 at y = 2.1 .. 2.9."""
    return rack_hall()


@pytest.fixture(scope="module")
def walled_room():
    """A 10 x 6 m hall with a closed room (walls all round) in its right part."""
    return walled_hall()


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


def test_a_detour_beyond_the_first_bound_widens_the_bound_instead_of_searching_the_whole_map(rack, monkeypatch):
    import scipy.sparse.csgraph as csgraph

    from gmd_ros.route import route_graph

    g, limits, search = route_graph(rack), [], csgraph.dijkstra
    monkeypatch.setattr(csgraph, "dijkstra", lambda *a, **kw: (limits.append(kw.get("limit", np.inf)), search(*a, **kw))[1])
    assert g.shortest((1.5, 1.2), (1.5, 3.8)) is not None  # around the rack: beyond the first bound
    assert len(limits) == 2 and np.isfinite(limits[-1]) and limits[1] > limits[0], limits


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


def test_route_goes_around_a_wall_and_reports_unreachable():
    from gmd_ros.maps import OccupancyGrid, SignedDistanceField
    from gmd_ros.route import plan_route
    from gmd_ros.types import PlanningError, Pose2D

    a = np.zeros((60, 60), np.int8)  # 6 x 6 m at 0.1 m, origin (-3, -3)
    a[:, 29:31] = 100  # a wall along x = 0 ...
    a[50:, 29:31] = 0  # ... with a gap for y > 2
    grid = OccupancyGrid.from_array(a, 0.1, Pose2D(-3.0, -3.0, 0.0))
    sdf = SignedDistanceField.from_grid(grid, inflation=0.2)
    path = plan_route(sdf, [(-2.0, -2.0), (2.0, -2.0)]).points
    assert np.allclose(path[0], [-2.0, -2.0]) and np.allclose(path[-1], [2.0, -2.0])
    assert sdf.query_np(path).min() > 0.0  # collision-free for the inflated body
    assert path[:, 1].max() > 2.0  # through the gap
    length = np.linalg.norm(np.diff(path, axis=0), axis=1).sum()
    assert 2 * np.hypot(2.0, 4.2) < length < 1.3 * 2 * np.hypot(2.0, 4.2)  # near the shortest detour
    a[50:, 29:31] = 100  # close the gap
    closed = SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.1, Pose2D(-3.0, -3.0, 0.0)), inflation=0.2)
    with pytest.raises(PlanningError, match="not connected to the start"):
        plan_route(closed, [(-2.0, -2.0), (2.0, -2.0)])
