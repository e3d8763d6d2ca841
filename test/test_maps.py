"""OccupancyGrid semantics, the map_server loader and the signed distance field."""
import math
import os

import numpy as np
import pytest
import torch
from harness import grid_4x2

from gmd_ros import frames
from gmd_ros.maps import (MapError, MapSettings, OccupancyGrid, SignedDistanceField, image_to_occupancy, load_map,
                          sdf_from_grid)
from gmd_ros.types import PlanningError, Pose2D, Status

SHARED_MAP = os.path.join(os.path.dirname(__file__), "..", "maps", "tb3_sandbox.yaml")  # shipped copy

RES = 0.02


def square_grid(origin=Pose2D(), size_m=5.0, sq_lo=2.0, sq_hi=3.0):
    """A free size_m x size_m map (grid frame) with a 1 m square obstacle [sq_lo, sq_hi]^2."""
    n = int(round(size_m / RES))
    a = np.zeros((n, n), np.int8)
    lo, hi = int(round(sq_lo / RES)), int(round(sq_hi / RES))
    a[lo:hi, lo:hi] = 100
    return OccupancyGrid.from_array(a, RES, origin)


def grid_to_map(origin, xy_grid):
    return frames.local_to_map(np.asarray(xy_grid, float), origin.x, origin.y, origin.yaw)


@pytest.mark.parametrize("origin", [Pose2D(0, 0, 0), Pose2D(-3.0, 1.5, 0.7), Pose2D(2.0, -1.0, -2.5)])
def test_square_obstacle_sign_and_distance(origin):
    sdf = SignedDistanceField.from_grid(square_grid(origin), outside="clamp")
    q = lambda p: float(sdf.query(torch.tensor(grid_to_map(origin, p))))
    # centre of the 1 m square: -0.5 m (bilinear flattens the ridge by at most half a cell)
    assert q([2.5, 2.5]) == pytest.approx(-0.5, abs=RES / 2 + 1e-6)
    # half a metre from each edge, outside: +0.5 m
    for p in ([3.5, 2.5], [1.5, 2.5], [2.5, 3.5], [2.5, 1.5]):
        assert q(p) == pytest.approx(0.5, abs=1e-4)
    # on the edge: 0; just inside negative, just outside positive
    assert q([3.0, 2.5]) == pytest.approx(0.0, abs=1e-4)
    assert q([2.95, 2.5]) < 0 < q([3.05, 2.5])
    # diagonal from a corner: Euclidean, not Manhattan
    d = 0.3
    assert q([3.0 + d, 3.0 + d]) == pytest.approx(math.hypot(d, d), abs=RES)


def test_rotated_origin_lookup_matches_cells():
    origin = Pose2D(1.0, 2.0, math.pi / 2)  # grid x axis along map +y
    sdf = SignedDistanceField.from_grid(square_grid(origin), outside="clamp")
    # grid point (2.5, 2.5) -> map (1 - 2.5, 2 + 2.5) = (-1.5, 4.5)
    assert float(sdf.query(torch.tensor([-1.5, 4.5]))) < -0.4
    assert float(sdf.query(torch.tensor([2.5, 4.5]))) > 0  # not rotated this would be inside
    grid = square_grid(origin)
    assert grid.value_at([-1.5, 4.5]) == 100 and grid.value_at([-1.5, 2.5]) == 0
    assert grid.contains(np.array([-1.5, 4.5])) and not grid.contains(np.array([2.5, 4.5]))


def test_inflation_and_threshold_and_unknown_policy():
    a = np.zeros((50, 50), np.int8)
    a[20:30, 20:30] = 60  # below the default threshold 65
    a[0:5, :] = -1
    g = OccupancyGrid.from_array(a, 0.1)
    free_pt = torch.tensor([[2.5, 2.5]])
    assert float(SignedDistanceField.from_grid(g, unknown="free", outside="clamp").query(free_pt)) > 1.0
    assert float(SignedDistanceField.from_grid(g, occupied_threshold=50, outside="clamp").query(free_pt)) < 0
    s0 = SignedDistanceField.from_grid(g, unknown="obstacle", outside="clamp")
    s1 = SignedDistanceField.from_grid(g, unknown="obstacle", inflation=0.3, outside="clamp")
    p = torch.tensor([2.5, 1.5])  # 1.0 m above the unknown band (which ends at y = 0.5)
    assert float(s0.query(p)) == pytest.approx(1.0, abs=1e-4)
    assert float(s1.query(p)) == pytest.approx(0.7, abs=1e-4)
    assert float(SignedDistanceField.from_grid(g, unknown="free", outside="clamp").query(p)) > 1.5


def test_query_is_differentiable_and_points_away_from_obstacle():
    sdf = SignedDistanceField.from_grid(square_grid())
    p = torch.tensor([[3.4, 2.6], [2.6, 1.7]], requires_grad=True)
    sdf.query(p).sum().backward()
    g = p.grad.numpy()
    assert g[0, 0] > 0.9 and abs(g[0, 1]) < 0.1  # right of the square: gradient +x
    assert g[1, 1] < -0.9  # below: gradient -y


def test_outside_policies():
    g = square_grid()
    wall = SignedDistanceField.from_grid(g, outside="obstacle")
    clamp = SignedDistanceField.from_grid(g, outside="clamp")
    pts = torch.tensor([[-1.0, 2.5], [-2.0, 2.5], [0.5, 2.5]])
    v = wall.query(pts).numpy()
    assert v[0] == pytest.approx(-1.0, abs=1e-4) and v[1] == pytest.approx(-2.0, abs=1e-4)
    assert v[2] == pytest.approx(0.5, abs=1e-4)  # inside the map: distance to the map edge wall
    c = clamp.query(pts).numpy()
    assert c[0] == pytest.approx(c[1]) and c[0] > 1.5
    p = torch.tensor([-1.0, 2.5], requires_grad=True)
    wall.query(p).backward()
    assert p.grad[0] > 0.9  # points back into the map
    assert not wall.contains(np.array([-1.0, 2.5])) and wall.contains(np.array([0.5, 2.5]))


def test_empty_and_full_maps():
    free = SignedDistanceField.from_grid(OccupancyGrid.from_array(np.zeros((10, 10), np.int8), 0.1), outside="clamp")
    assert float(free.query(torch.tensor([0.5, 0.5]))) > 1.0
    full = SignedDistanceField.from_grid(OccupancyGrid.from_array(np.full((10, 10), 100, np.int8), 0.1))
    assert float(full.query(torch.tensor([0.5, 0.5]))) < 0


def test_to_grid_visualisation():
    sdf = SignedDistanceField.from_grid(square_grid(), inflation=0.2)
    vis = sdf.to_grid(max_distance=1.0)
    assert vis.width == sdf.width and vis.height == sdf.height
    a = vis.as_array()
    assert a.min() >= 0 and a.max() == 100
    assert a[125, 125] == 100  # centre of the obstacle
    assert a[125, 155] == 100  # 0.11 m outside, within the inflation
    assert a[125, 200] < a[125, 170]  # fades with distance


@pytest.mark.parametrize("kw,msg", [
    (dict(width=3, height=3, resolution=0.1, data=np.zeros(8)), "width\\*height"),
    (dict(width=3, height=3, resolution=0.0, data=np.zeros(9)), "resolution"),
    (dict(width=3, height=3, resolution=-1.0, data=np.zeros(9)), "resolution"),
    (dict(width=0, height=3, resolution=0.1, data=np.zeros(0)), "width"),
    (dict(width=3, height=3, resolution=0.1, data=np.full(9, 101)), "-1..100"),
])
def test_grid_validation(kw, msg):
    with pytest.raises(MapError, match=msg) as e:
        OccupancyGrid(**kw)
    assert isinstance(e.value, ValueError) and isinstance(e.value, PlanningError)
    assert e.value.status == Status.NO_MAP


def test_bad_policies():
    g = square_grid()
    with pytest.raises(ValueError):
        SignedDistanceField.from_grid(g, unknown="maybe")
    with pytest.raises(ValueError):
        SignedDistanceField.from_grid(g, outside="wrap")
    with pytest.raises(ValueError):
        SignedDistanceField.from_grid(g, inflation=-1)


def test_map_server_rules():
    px = np.array([[0, 254, 205, 255, 128]], float)
    assert image_to_occupancy(px).tolist() == [[100, 0, -1, 0, -1]]
    assert image_to_occupancy(px, negate=True).tolist() == [[0, 100, 100, 100, -1]]
    sc = image_to_occupancy(px, mode="scale")
    assert sc[0, 0] == 100 and sc[0, 1] == 0 and 0 < sc[0, 4] < 100


def test_load_pgm_row_order(tmp_path):
    # 3 x 2 image: top row black (occupied), bottom row white (free)
    img = bytes([0, 0, 0, 255, 255, 255])
    (tmp_path / "m.pgm").write_bytes(b"P5\n# c\n3 2\n255\n" + img)
    (tmp_path / "m.yaml").write_text("image: m.pgm\nresolution: 0.5\norigin: [1.0, 2.0, 0.3]\n"
                                     "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")
    g = load_map(str(tmp_path / "m.yaml"))
    assert (g.width, g.height, g.resolution) == (3, 2, 0.5)
    assert g.origin == Pose2D(1.0, 2.0, 0.3)
    assert g.as_array()[0].tolist() == [0, 0, 0]  # origin row = bottom of the image
    assert g.as_array()[1].tolist() == [100, 100, 100]
    with pytest.raises(MapError):
        load_map(str(tmp_path / "missing.yaml"))


def test_tb3_sandbox_map():
    g = load_map(SHARED_MAP)
    assert (g.width, g.height, g.resolution) == (384, 384, 0.05)
    assert g.origin == Pose2D(-10.0, -10.0, 0.0)
    vals = set(np.unique(g.data).tolist())
    assert vals <= {-1, 0, 100} and {0, 100} <= vals
    free_share = float((g.data == 0).mean())
    assert 0.02 < free_share < 0.2
    sdf = SignedDistanceField.from_grid(g, inflation=0.2)
    # some free points exist with clearance and the map centre region is known
    assert float(sdf.values.max()) > 0.3


def test_large_map_sdf_matches_the_geometry():
    """A 2000 x 2000 map (timing is bench/run.py's job): distances between stripes are right."""
    a = np.zeros((2000, 2000), np.int8)
    a[::97, :] = 100                                   # occupied rows 0, 97, 194, ... (0.05 m cells)
    sdf = SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05))
    assert sdf.values.dtype == np.float32 and sdf.values.shape == (2000, 2000)
    y = torch.linspace(0.3, 99.7, 997)
    pts = torch.stack([torch.full_like(y, 50.0), y], -1)
    d = sdf.query(pts).numpy()
    rows = np.arange(0, 2000, 97) * 0.05               # lower edges of the occupied rows
    yy = y.numpy()
    edge = np.minimum(np.abs(yy[:, None] - rows[None]), np.abs(yy[:, None] - rows[None] - 0.05)).min(1)
    edge = np.minimum(edge, 100.0 - yy)                # outside the map counts as occupied
    inside = ((yy[:, None] >= rows[None]) & (yy[:, None] <= rows[None] + 0.05)).any(1)
    truth = np.where(inside, -edge, edge)
    assert np.abs(d - truth).max() < 0.05 + 1e-6       # within one cell everywhere


def test_the_sdf_offers_what_the_planner_reads_of_a_map_and_a_bare_callable_does_not():
    from gmd_ros.maps import DistanceMap, least_clearance, obstacle_distance

    a = np.zeros((60, 60), np.int8)
    a[25:35, 25:35] = 100  # a 1 m square in the middle of a 6 x 6 m map
    sdf = SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.1), inflation=0.2)
    assert isinstance(sdf, DistanceMap)
    assert not isinstance(lambda xy: np.ones(len(xy)), DistanceMap)
    pts = torch.tensor([[[1.5, 3.0], [2.0, 3.0]], [[3.0, 1.5], [3.0, 4.2]]])  # 1.0, 0.5 / 1.0, 0.7 m from it
    np.testing.assert_allclose(obstacle_distance(sdf, pts).numpy(), [[1.0, 0.5], [1.0, 0.7]], atol=0.02)
    np.testing.assert_allclose(least_clearance(sdf, pts).numpy(), [0.3, 0.5], atol=0.02)  # inflated
    np.testing.assert_allclose(least_clearance(sdf, pts, body=True).numpy(), [0.5, 0.7], atol=0.02)


@pytest.mark.parametrize("unknown", ["obstacle", "free"])
def test_an_updated_field_equals_the_whole_conversion_of_the_new_map(unknown):
    from gmd_ros.maps import SDF_RANGE, MapSettings, sdf_from_grid

    rng = np.random.default_rng(4)
    a = np.zeros((260, 220), np.int8)
    for _ in range(25):
        i, j = rng.integers(0, 240, 2)
        a[i:i + rng.integers(2, 20), j:j + rng.integers(2, 20)] = 100
    a[:6, :6] = -1
    settings = MapSettings(65, unknown, 0.25)
    field = sdf_from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(1.0, -2.0, 0.4)), settings)
    lone = np.zeros((260, 220), np.int8)
    lone[0, 0] = 100  # one obstacle cell in a corner: the far corner lies 17 m away
    far = sdf_from_grid(OccupancyGrid.from_array(lone, 0.05), settings)
    assert far.values.max() == pytest.approx(SDF_RANGE - 0.25)  # distances end at the range
    for k in range(6):
        b = a.copy()
        i, j = rng.integers(0, 230, 2)
        b[i:i + 25, j:j + 12] = 100 if k % 2 else 0  # an obstacle dropped, or one taken away
        if k == 5:
            b[-3:, -3:], b[:6, :6] = 100, 0  # at the border, and the unknown corner cleared
        grid = OccupancyGrid.from_array(b, 0.05, Pose2D(1.0, -2.0, 0.4))
        whole, updated = sdf_from_grid(grid, settings), sdf_from_grid(grid, settings, previous=field)
        def occ(x):
            return (x >= 65) | ((x < 0) & (unknown == "obstacle"))

        assert updated.previous() is field and updated.changed_cells == int((occ(b) != occ(a)).sum())
        assert np.array_equal(whole.values, updated.values)
        assert (whole.unknown_cells is None) == (updated.unknown_cells is None)
        if whole.unknown_cells is not None:
            assert np.array_equal(whole.unknown_cells, updated.unknown_cells)
    moved = OccupancyGrid.from_array(a, 0.05, Pose2D(2.0, -2.0, 0.4))  # another place: converted whole
    assert sdf_from_grid(moved, settings, previous=field).previous is None
    other = MapSettings(65, unknown, 0.4)  # other settings: converted whole
    assert sdf_from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(1.0, -2.0, 0.4)), other, previous=field).previous is None


def test_contains_is_the_half_open_rectangle_of_a_non_square_map():
    sdf = SignedDistanceField.from_grid(grid_4x2(), inflation=0.0)
    pts = [(0.0, 0.0), (3.99, 1.99), (4.0, 1.0), (1.0, 2.0), (-0.01, 1.0), (1.0, -0.01), (3.0, 1.5), (2.5, 3.0)]
    assert sdf.contains(np.array(pts)).tolist() == [True, True, False, False, False, False, True, False]
    assert bool(sdf.contains([0.0, 0.0])) and not bool(sdf.contains([4.5, 0.5]))


def test_sdf_from_grid_applies_every_map_setting():
    a = np.zeros((4, 8), np.int8)
    a[1, 1] = 50   # occupied only under a threshold <= 50
    a[2, 6] = -1   # unknown
    grid = OccupancyGrid.from_array(a, 0.5, Pose2D(0.0, 0.0, 0.0))
    for settings in (MapSettings(), MapSettings(40, "free", 0.1), MapSettings(90, "obstacle", 0.4)):
        got = sdf_from_grid(grid, settings)
        want = SignedDistanceField.from_grid(grid, occupied_threshold=settings.occupied_threshold,
                                             unknown=settings.unknown, inflation=settings.body_radius)
        assert np.array_equal(got.values, want.values)
    assert np.array_equal(sdf_from_grid(grid).values, sdf_from_grid(grid, MapSettings()).values)
    low, high = sdf_from_grid(grid, MapSettings(40, "free", 0.1)), sdf_from_grid(grid, MapSettings(90, "free", 0.1))
    cell = np.array([[0.75, 0.75]])  # the 50 cell
    assert low.query_np(cell)[0] < 0 < high.query_np(cell)[0]
    unknown = np.array([[3.25, 1.25]])
    assert sdf_from_grid(grid, MapSettings(unknown="obstacle")).query_np(unknown)[0] < 0
    assert sdf_from_grid(grid, MapSettings(unknown="free")).query_np(unknown)[0] > 0


def _box_map(rng, shape=(260, 220)):
    a = np.zeros(shape, np.int8)
    for _ in range(25):
        i, j = rng.integers(0, shape[0] - 20), rng.integers(0, shape[1] - 20)
        a[i:i + rng.integers(2, 20), j:j + rng.integers(2, 20)] = 100
    a[:6, :6] = -1
    return a


@pytest.mark.parametrize("rebase", [0.0, 1e9], ids=["own-files", "one-file"])  # rebased at every update / never
def test_an_update_leaves_every_older_field_as_it_was(monkeypatch, rebase):
    """Versions share memory (gmd_ros.cow, forced on for a small map here): after a chain of
    updates each field still has its own values, display cells, route graph and unknown cells, and
    each equals the whole conversion of its own grid, bit for bit."""
    from gmd_ros import cow
    from gmd_ros.route import RouteGraph, route_graph

    monkeypatch.setattr(cow, "MIN_BYTES", 0)
    monkeypatch.setattr(cow, "REBASE_SHARE", rebase)
    rng = np.random.default_rng(7)
    a = _box_map(rng)
    settings = MapSettings(65, "obstacle", 0.25)
    origin = Pose2D(1.0, -2.0, 0.4)
    fields, grids, kept = [], [], []
    field = sdf_from_grid(OccupancyGrid.from_array(a, 0.05, origin), settings)
    assert field._store.shared  # a mapping of a file: what the updates share
    pts = np.stack([rng.uniform(0.0, 12.0, 400), rng.uniform(-2.5, 12.0, 400)], -1)
    for k in range(8):
        if k:
            b = grids[-1].as_array().copy()
            i, j = rng.integers(0, 240), rng.integers(0, 200)
            b[i:i + 12, j:j + 16] = (100, 0, -1)[k % 3]  # an obstacle dropped, one taken away, unknown
            field = sdf_from_grid(OccupancyGrid.from_array(b, 0.05, origin), settings, previous=fields[-1])
            assert field.previous() is fields[-1] and field._store.shared
        grids.append(OccupancyGrid.from_array(field._cells, 0.05, origin))
        fields.append(field)
        kept.append((field.values.copy(), field.to_grid().data.copy(), route_graph(field).graph.data.copy(),
                     field.query_np(pts)))
    for field, grid, (values, vis, weights, q) in zip(fields, grids, kept):
        whole = sdf_from_grid(grid, settings)
        assert np.array_equal(field.values, values) and np.array_equal(field.values, whole.values)
        assert np.array_equal(field.to_grid().data, vis) and np.array_equal(vis, whole.to_grid().data)
        assert np.array_equal(route_graph(field).graph.data, weights)
        assert np.array_equal(weights, RouteGraph(whole).graph.data)
        assert np.array_equal(field.query_np(pts), q) and np.array_equal(q, whole.query_np(pts))
        assert np.array_equal(field.on_unknown_cell(pts), whole.on_unknown_cell(pts))
        assert np.array_equal(field.obstacles, whole.obstacles)
        assert (field.unknown_cells is None) == (whole.unknown_cells is None)


def test_a_float64_query_converts_only_the_tiles_it_reads():
    """The float64 table fills the tiles around the points asked (the rest stays unconverted), and
    every answer is the one of the table converted whole, bit for bit, gradients included."""
    rng = np.random.default_rng(3)
    a = _box_map(rng, (300, 420))
    grid = OccupancyGrid.from_array(a, 0.05, Pose2D(-3.0, 2.0, 0.3))
    lazy, whole = SignedDistanceField.from_grid(grid, inflation=0.2), SignedDistanceField.from_grid(grid, inflation=0.2)
    whole._table("cpu", torch.float64)  # without points: converted whole
    assert whole._cache[("cpu", torch.float64)]._all
    corner = frames.local_to_map(np.array([[0.02, 0.03]]), -3.0, 2.0, 0.3)
    first = corner + rng.normal(0.0, 0.3, (20, 2))
    assert np.array_equal(lazy.query_np(first), whole.query_np(first))
    done = lazy._cache[("cpu", torch.float64)]._done
    assert 0 < done.sum() <= 4 and done[0, 0]  # the corner's tiles only
    for _ in range(30):  # anywhere, inside and outside the map, on tile edges and borders
        xy = frames.local_to_map(np.stack([rng.uniform(-1.0, 22.0, 15), rng.uniform(-1.0, 16.0, 15)], -1),
                                 -3.0, 2.0, 0.3)
        xy[0] = frames.local_to_map(np.array([64 * 0.05 - 0.025, 128 * 0.05 + 0.025]), -3.0, 2.0, 0.3)
        assert np.array_equal(lazy.query_np(xy), whole.query_np(xy))
    odd = np.array([[np.nan, 1.0], [1e9, -1e9], [np.inf, 0.0]])
    np.testing.assert_array_equal(lazy.query_np(odd), whole.query_np(odd))
    p1 = torch.tensor(first, dtype=torch.float64, requires_grad=True)
    p2 = torch.tensor(first, dtype=torch.float64, requires_grad=True)
    lazy.query(p1).sum().backward()
    whole.query(p2).sum().backward()
    assert torch.equal(p1.grad, p2.grad)


def test_the_changed_box_is_the_smallest_window_of_every_changed_cell():
    from gmd_ros.maps import _changed_box

    rng = np.random.default_rng(5)
    for shape in ((40, 64), (37, 61), (8, 8), (1, 16), (50, 3)):
        a = rng.integers(-1, 101, shape).astype(np.int8)
        assert _changed_box(a, a) is None and _changed_box(a, a.copy()) is None
        for _ in range(20):
            b = a.copy()
            n = rng.integers(1, 4)
            b[rng.integers(0, shape[0], n), rng.integers(0, shape[1], n)] += 1
            rows, cols = np.nonzero(a != b)
            want = None if not len(rows) else (rows.min(), rows.max() + 1, cols.min(), cols.max() + 1)
            assert _changed_box(a, b) == want
