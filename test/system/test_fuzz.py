"""Property/fuzz tests: malformed /generate_motion requests and map messages.

Every malformed input must get its *specific* error code and message; the node stays up and no
exception escapes a ROS callback (RecordingNode wraps each callback and records escapes).  Map
errors have no response: the next request shows NO_MAP with the rejection reason, or the
previous map is kept.  Example counts are bounded so the file runs in well under a minute.
"""
from __future__ import annotations

import array
import math
import string
import time

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from harness import NodeHarness, grid_msg, motion_request, room_map, tiny_planner

pytestmark = pytest.mark.ros

COMMON = dict(deadline=None, database=None, suppress_health_check=[HealthCheck.function_scoped_fixture,
                                                                    HealthCheck.too_slow])
MAX_CANDIDATES = 4
MAX_KEYFRAMES = 4  # of the valid requests drawn
NODE_MAX_KEYFRAMES = 32  # gmd_ros.ros.node.MAX_KEYFRAMES
MAX_TEXT = 1000  # gmd_ros.ros.node.MAX_TEXT_LENGTH
NODE_PARAMS = {"require_map": True, "playback": False, "publish_sdf": False, "default_duration": 1.0,
               "default_text": "a person strolls", "static_frames": ["odom 1.0 0.0 0.0"]}

TALLY = {"tried": 0, "answered": 0, "maps_tried": 0, "maps_handled": 0}


def S():
    from gmd_ros.types import Status

    return Status


@pytest.fixture(scope="module")
def ctx():
    import rclpy
    c = rclpy.Context()
    rclpy.init(context=c)
    yield c
    c.try_shutdown()


@pytest.fixture(scope="module")
def served(ctx):
    """A node with the room map (8 x 8 m, a box at (2, 2), a walled pocket at (-2, 2))."""
    h = NodeHarness(ctx, tiny_planner({"limits.max_candidates": MAX_CANDIDATES}), NODE_PARAMS)
    h.publish_map(grid_msg(room_map()))
    assert h.node._sdf is not None and h.node._sdf.width == 80, h.node.error_logs
    yield h
    assert not h.node.escaped, h.node.escaped
    h.close()


def ask(h, req):
    TALLY["tried"] += 1
    res = h.call(req)
    TALLY["answered"] += 1
    return res


def expect(res, code, *fragments):
    assert (res.error_code, res.success) == (int(code), int(code) == 0), (res.error_code, res.error_msg)
    for f in fragments:
        assert f in res.error_msg, (f, res.error_msg)


def yaw_of(q):
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))


# ---------------------------------------------------------------------------------- poses
FIELDS = {"x": ("position", "x"), "y": ("position", "y"), "z": ("position", "z"), "qx": ("orientation", "x"),
          "qy": ("orientation", "y"), "qz": ("orientation", "z"), "qw": ("orientation", "w")}


@settings(max_examples=30, **COMMON)
@given(which=st.sampled_from(["start", "goal"]), field=st.sampled_from(sorted(FIELDS)),
       value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_nonfinite_pose_is_invalid(served, which, field, value):
    req = motion_request()
    part, attr = FIELDS[field]
    setattr(getattr(getattr(req, which).pose, part), attr, value)
    expect(ask(served, req), S().INVALID_REQUEST, f"{which}: {field} is", "must be finite")


@settings(max_examples=10, **COMMON)
@given(index=st.integers(0, 1), attr=st.sampled_from(["time_from_start", "x", "y", "yaw"]),
       value=st.sampled_from([math.nan, math.inf, -math.inf]))
def test_nonfinite_keyframe_is_invalid(served, index, attr, value):
    req = motion_request(keyframes=[(0.5, 0.3, 0.1), (1.0, 0.6, 0.2)])
    req.keyframes[index].has_yaw = True
    setattr(req.keyframes[index], attr, value)
    expect(ask(served, req), S().INVALID_REQUEST, f"keyframe {index}: ", "must be finite")


@settings(max_examples=12, **COMMON)
@given(which=st.sampled_from(["start", "goal"]), tiny=st.sampled_from([0.0, -0.0, 1e-12, -3e-13, 1e-300]))
def test_zero_quaternion_is_invalid(served, which, tiny):
    req = motion_request()
    q = getattr(req, which).pose.orientation
    q.x = q.y = q.z = q.w = tiny
    expect(ask(served, req), S().INVALID_REQUEST, f"{which}: quaternion", "has no orientation")


@settings(max_examples=8, **COMMON)
@given(yaw=st.floats(-3.1, 3.1), log_scale=st.floats(-6.0, 6.0))
def test_non_normalised_quaternion_is_accepted_and_normalised(served, yaw, log_scale):
    """A quaternion of any non-zero norm is normalised; the plan starts facing its yaw."""
    req = motion_request(goal=(0.8, 0.2), duration=1.0)
    s = 10.0 ** log_scale
    q = req.start.pose.orientation
    q.x, q.y, q.z, q.w = 0.0, 0.0, s * math.sin(yaw / 2), s * math.cos(yaw / 2)
    res = ask(served, req)
    expect(res, S().OK)
    first = res.plan.path.poses[0].pose.orientation
    assert math.isclose(first.x ** 2 + first.y ** 2 + first.z ** 2 + first.w ** 2, 1.0, rel_tol=1e-6)
    assert abs(math.remainder(yaw_of(first) - yaw, 2 * math.pi)) < 1e-3, (yaw_of(first), yaw)


# ---------------------------------------------------------------------------------- map geometry
OUTSIDE = st.one_of(st.floats(4.001, 1e300), st.floats(-1e300, -4.001))  # 80 * float32(0.1) > 8 m
INSIDE = st.floats(-3.5, 3.5)


@settings(max_examples=20, **COMMON)
@given(which=st.sampled_from(["start", "goal"]), x=st.one_of(OUTSIDE, INSIDE), y=OUTSIDE, swap=st.booleans())
def test_pose_outside_the_map(served, which, x, y, swap):
    if swap:
        x, y = y, x
    req = motion_request()
    p = getattr(req, which).pose.position
    p.x, p.y = x, y
    code = S().START_OUTSIDE_MAP if which == "start" else S().GOAL_OUTSIDE_MAP
    expect(ask(served, req), code, f"{which} (", "is outside the map")


@settings(max_examples=20, **COMMON)
@given(which=st.sampled_from(["start", "goal", "keyframe"]),
       xy=st.one_of(st.tuples(st.floats(1.5, 2.49), st.floats(1.5, 2.49)),        # inside the box
                    st.tuples(st.floats(1.3, 1.45), st.floats(1.6, 2.4)),          # within the body radius
                    st.tuples(st.floats(-3.1, -2.6), st.floats(0.9, 3.1))))        # the pocket's wall
def test_pose_inside_an_obstacle(served, which, xy):
    if which == "keyframe":
        req = motion_request(keyframes=[(0.5, *xy)])
        expect(ask(served, req), S().GOAL_OCCUPIED, "keyframe 0 (", "is occupied")
        return
    req = motion_request()
    p = getattr(req, which).pose.position
    p.x, p.y = xy
    code = S().START_OCCUPIED if which == "start" else S().GOAL_OCCUPIED
    expect(ask(served, req), code, f"{which} (", "is occupied")


@pytest.mark.parametrize("seed", [1, 2])
def test_unreachable_goals(served, seed):
    # the pocket's centre is free but walled in: the router finds no collision-free way in
    res = ask(served, motion_request(goal=(-2.0, 2.0), duration=1.5, seed=seed, candidates=2))
    expect(res, S().NO_VALID_PLAN, "no route", "the goal (-2.00, 2.00) is in a region not connected to the start")
    # a spot in the pocket too narrow for the body
    res = ask(served, motion_request(goal=(-1.7, 2.0), seed=seed))
    expect(res, S().GOAL_OCCUPIED, "goal (-1.70, 2.00) is occupied")


# ---------------------------------------------------------------------------------- keyframes, duration
@settings(max_examples=20, **COMMON)
@given(times=st.lists(st.floats(0.05, 1.5), min_size=2, max_size=MAX_KEYFRAMES, unique=True).map(sorted),
       data=st.data())
def test_keyframes_out_of_order(served, times, data):
    i = data.draw(st.integers(1, len(times) - 1))
    times[i] = data.draw(st.sampled_from([times[i - 1], times[i - 1] * 0.5]))  # equal or earlier
    req = motion_request(keyframes=[(t, 0.2 + 0.1 * k, 0.0) for k, t in enumerate(times)], duration=1.5)
    expect(ask(served, req), S().INVALID_REQUEST, f"keyframe {i} at t=", "keyframes must be in order")


@settings(max_examples=15, **COMMON)
@given(t=st.one_of(st.floats(1.5001, 1e300), st.floats(-1e300, 0.0)))
def test_keyframe_past_the_duration_or_not_after_the_start(served, t):
    res = ask(served, motion_request(keyframes=[(t, 0.5, 0.0)], duration=1.5))
    if t > 1.5:
        expect(res, S().INVALID_REQUEST, "keyframe 0 at t=", "is past the duration 1.5 s")
    else:
        expect(res, S().INVALID_REQUEST, "keyframe 0 at t=", "is not after 0.0 s")


@settings(max_examples=25, **COMMON)
@given(d=st.one_of(st.floats(max_value=-1e-300), st.sampled_from([math.nan, math.inf, -math.inf]),
                   st.floats(9.8001, 1.7e308), st.floats(1e-300, 0.37)))
def test_bad_durations(served, d):
    res = ask(served, motion_request(duration=d))
    if not math.isfinite(d) or d <= 0:
        expect(res, S().INVALID_REQUEST, "duration must be > 0 s")
    elif d > 9.8:
        expect(res, S().INVALID_REQUEST, "exceeds the limit 9.8 s")
    else:
        expect(res, S().INVALID_REQUEST, "gives fewer than 8 frames")


def test_zero_duration_and_empty_text_take_the_defaults(served):
    # a goal near enough for the default 1.0 s at a stroll (the route would extend a longer one)
    res = ask(served, motion_request(goal=(0.15, 0.0), duration=0.0, text=""))
    expect(res, S().OK)
    assert len(res.plan.path.poses) == 20  # default_duration 1.0 s at 20 Hz
    assert res.plan.text == "a person strolls"  # default_text


# ---------------------------------------------------------------------------------- text, frames, limits
@settings(max_examples=12, **COMMON)
@given(n=st.one_of(st.integers(MAX_TEXT + 1, 100_000), st.just(100_000), st.just(MAX_TEXT + 1)),
       ch=st.sampled_from(["a", " ", "\u00e9", "\u4eba", "\U0001f600", "\n"]))
def test_long_text_is_refused(served, n, ch):
    res = ask(served, motion_request(text=ch * n))
    expect(res, S().INVALID_REQUEST, f"text has {n} characters, more than {MAX_TEXT}")


def test_text_at_the_limit_is_planned(served):
    res = ask(served, motion_request(text="walk " * (MAX_TEXT // 5), duration=0.5))
    expect(res, S().OK)


@settings(max_examples=15, **COMMON)
@given(which=st.sampled_from(["start", "goal"]),
       frame=st.text(string.ascii_letters + string.digits + "_/", min_size=1, max_size=24).filter(
           lambda f: f not in ("map", "odom")))
def test_unknown_frame_is_invalid(served, which, frame):
    req = motion_request()
    getattr(req, which).header.frame_id = frame
    expect(ask(served, req), S().INVALID_REQUEST, f"{which} is in frame {frame!r}", "cannot transform",
           "known frames: map, odom")


@settings(max_examples=10, **COMMON)
@given(n=st.integers(MAX_CANDIDATES + 1, 2 ** 32 - 1))
def test_too_many_candidates(served, n):
    expect(ask(served, motion_request(candidates=n)), S().INVALID_REQUEST,
           f"num_candidates must be in 1..{MAX_CANDIDATES}, got {n}")


@settings(max_examples=5, **COMMON)
@given(n=st.integers(NODE_MAX_KEYFRAMES + 1, 200))
def test_too_many_keyframes(served, n):
    req = motion_request(keyframes=[(0.01 * (k + 1), 0.1, 0.0) for k in range(n)])
    expect(ask(served, req), S().INVALID_REQUEST, f"{n} keyframes, more than {NODE_MAX_KEYFRAMES}")


def test_request_without_goal_or_keyframes(served):
    expect(ask(served, motion_request(goal=None)), S().INVALID_REQUEST, "neither a goal")


# ---------------------------------------------------------------------------------- anything at all
JUNK_FLOAT = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.floats(-5, 5))


@settings(max_examples=40, **COMMON)
@given(data=st.data())
def test_arbitrary_requests_always_get_a_known_code(served, data):
    """Arbitrary field values: always answered, with a defined code; success only with a sane plan."""
    from gmd_ros.msg import Keyframe
    from gmd_ros.srv import GenerateMotion

    d = data.draw
    req = GenerateMotion.Request(text=d(st.text(max_size=40)), duration=d(JUNK_FLOAT),
                                 num_candidates=d(st.sampled_from([1, 2, MAX_CANDIDATES + 1])), seed=d(st.integers(-2 ** 63, 2 ** 63 - 1)))
    for which in ("start", "goal"):
        setattr(req, f"use_{which}", d(st.booleans()))
        ps = getattr(req, which)
        ps.header.frame_id = d(st.sampled_from(["", "map", "odom", "base_link"]))
        ps.pose.position.x, ps.pose.position.y = d(JUNK_FLOAT), d(JUNK_FLOAT)
        o = ps.pose.orientation
        o.x, o.y, o.z, o.w = (d(st.one_of(JUNK_FLOAT, st.just(0.0))) for _ in range(4))
    req.use_goal_heading = d(st.booleans())
    req.keyframes = [Keyframe(time_from_start=d(JUNK_FLOAT), x=d(JUNK_FLOAT), y=d(JUNK_FLOAT),
                              has_yaw=d(st.booleans()), yaw=d(JUNK_FLOAT)) for _ in range(d(st.integers(0, 3)))]
    res = ask(served, req)
    codes = {int(c) for c in S()} - {int(S().BUSY), int(S().TIMEOUT), int(S().CANCELED), int(S().UNKNOWN),
                                      int(S().MODEL_ERROR)}
    assert res.error_code in codes, (res.error_code, res.error_msg)
    assert res.success == (res.error_code == 0)
    if res.success:
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in res.plan.path.poses])
        assert len(xy) >= 8 and np.isfinite(xy).all()
    else:
        assert res.error_msg and "internal error" not in res.error_msg


# ---------------------------------------------------------------------------------- map messages
def _bad_map(draw):
    """(message, fragment of the expected rejection reason)."""
    kind = draw(st.sampled_from(["length", "resolution", "zero_size", "frame", "values", "origin"]))
    w, h = draw(st.integers(1, 30)), draw(st.integers(1, 30))
    a = np.zeros((h, w), np.int8)
    if kind == "length":
        n = draw(st.integers(0, w * h + 40).filter(lambda n: n != w * h))
        return grid_msg(a, data=array.array("b", bytes(n))), f"map data has {n} values but width*height"
    if kind == "resolution":
        res = draw(st.one_of(st.sampled_from([0.0, -0.0, math.nan, math.inf, -math.inf]),
                             st.floats(-2.0 ** 60, -2.0 ** -20, width=32)))
        return grid_msg(a, res=res), "map resolution must be > 0 m/cell"
    if kind == "zero_size":
        which = draw(st.sampled_from(["width", "height"]))
        m = grid_msg(a)
        setattr(m.info, which, 0)
        m.data = array.array("b")
        return m, f"map {which} must be a positive integer"
    if kind == "frame":
        frame = draw(st.text(string.ascii_letters + "_/", min_size=1, max_size=12).filter(lambda f: f != "map"))
        return grid_msg(a, frame=frame), f"map frame {frame!r} is not the map_frame parameter 'map'"
    if kind == "values":
        v = draw(st.one_of(st.integers(-128, -2), st.integers(101, 127)))
        a.flat[draw(st.integers(0, a.size - 1))] = v
        return grid_msg(a), "map values must be in -1..100"
    m = grid_msg(a)  # origin
    field = draw(st.sampled_from(["x", "y", "qw"]))
    if field == "qw":
        m.info.origin.orientation.w = 0.0
        return m, "map origin: quaternion"
    setattr(m.info.origin.position, field, draw(st.sampled_from([math.nan, math.inf, -math.inf])))
    return m, f"map origin: {field} is"


@pytest.fixture
def mapless(ctx):
    h = NodeHarness(ctx, tiny_planner(), {"require_map": True, "playback": False, "publish_sdf": False})
    yield h
    assert not h.node.escaped, h.node.escaped
    h.close()


def send_map(h, msg, timeout=30.0):
    TALLY["maps_tried"] += 1
    dt = h.publish_map(msg, timeout)
    TALLY["maps_handled"] += 1
    return dt


@settings(max_examples=30, **COMMON)
@given(data=st.data())
def test_bad_map_before_any_map_gives_no_map_with_the_reason(mapless, data):
    msg, reason = _bad_map(data.draw)
    send_map(mapless, msg)
    assert mapless.node._sdf is None
    res = ask(mapless, motion_request())
    expect(res, S().NO_MAP, "no map to plan on (the last map was rejected: ", reason)
    assert any(reason in line for line in mapless.node.error_logs[-3:]), mapless.node.error_logs[-3:]


def test_map_over_the_cell_limit_before_any_map(mapless):
    from rclpy.parameter import Parameter

    mapless.node.set_parameters([Parameter("max_map_cells", value=100)])
    send_map(mapless, grid_msg(np.zeros((20, 20), np.int8)))
    expect(ask(mapless, motion_request()), S().NO_MAP, "map of 20x20 cells exceeds max_map_cells=100")
    mapless.node.set_parameters([Parameter("max_map_cells", value=400)])  # the limit is inclusive
    send_map(mapless, grid_msg(np.zeros((20, 20), np.int8)))
    assert mapless.node._sdf is not None and mapless.node._sdf.width == 20


@pytest.fixture(scope="module")
def mapped(ctx):
    h = NodeHarness(ctx, tiny_planner(), {"require_map": True, "playback": False, "publish_sdf": False})
    yield h
    assert not h.node.escaped, h.node.escaped
    h.close()


def _room(h):
    if getattr(h, "room_sdf", None) is None or h.node._sdf is not h.room_sdf:
        send_map(h, grid_msg(room_map()))
        h.room_sdf = h.node._sdf
        assert h.room_sdf is not None and h.room_sdf.width == 80
    return h.room_sdf


@settings(max_examples=30, **COMMON)
@given(data=st.data())
def test_bad_map_keeps_the_previous_map(mapped, data):
    room = _room(mapped)
    msg, reason = _bad_map(data.draw)
    send_map(mapped, msg)
    assert mapped.node._sdf is room
    assert f"map rejected, keeping the previous one: " in mapped.node.error_logs[-1]
    assert reason in mapped.node.error_logs[-1], mapped.node.error_logs[-1]
    # the answer only the room map gives: the goal is in its box
    expect(ask(mapped, motion_request(goal=(2.0, 2.0))), S().GOAL_OCCUPIED, "goal (2.00, 2.00) is occupied")


def test_map_of_only_unknown_cells(mapped):
    from rclpy.parameter import Parameter

    unknown = np.full((40, 40), -1, np.int8)
    send_map(mapped, grid_msg(unknown, origin=(-2.0, -2.0)))
    assert mapped.node._sdf is not None and mapped.node._sdf.width == 40  # accepted: unknown = obstacle
    assert float(mapped.node._sdf.values.max()) < 0
    expect(ask(mapped, motion_request(goal=(0.5, 0.2))), S().START_OCCUPIED,
           "start (0.00, 0.00) is on an unknown map cell")
    mapped.node.set_parameters([Parameter("unknown_policy", value="free")])
    try:
        send_map(mapped, grid_msg(unknown, origin=(-2.0, -2.0)))
        expect(ask(mapped, motion_request(goal=(0.5, 0.2), duration=0.5)), S().OK)
    finally:
        mapped.node.set_parameters([Parameter("unknown_policy", value="obstacle")])


def test_one_by_one_map(mapped):
    # a 5 cm cell is smaller than the body: its inside is occupied, the rest is outside the map
    send_map(mapped, grid_msg(np.zeros((1, 1), np.int8), res=0.05, origin=(0.0, 0.0)))
    assert (mapped.node._sdf.width, mapped.node._sdf.height) == (1, 1)
    expect(ask(mapped, motion_request(start=(0.02, 0.02), goal=(0.03, 0.03))), S().START_OCCUPIED)
    expect(ask(mapped, motion_request(start=(1.0, 1.0))), S().START_OUTSIDE_MAP)
    # one free 10 m cell is a usable map
    send_map(mapped, grid_msg(np.zeros((1, 1), np.int8), res=10.0, origin=(-5.0, -5.0)))
    expect(ask(mapped, motion_request(goal=(0.5, 0.2), duration=0.5)), S().OK)


def test_huge_map_is_refused_quickly_without_building_the_sdf(mapped, monkeypatch):
    from gmd_ros.maps import SignedDistanceField
    from gmd_ros.ros import convert

    room = _room(mapped)
    calls = []
    real_from_grid, real_grid_from_msg = SignedDistanceField.from_grid.__func__, convert.grid_from_msg
    monkeypatch.setattr(SignedDistanceField, "from_grid",
                        classmethod(lambda cls, *a, **k: calls.append("sdf") or real_from_grid(cls, *a, **k)))
    monkeypatch.setattr(convert, "grid_from_msg", lambda *a, **k: calls.append("grid") or real_grid_from_msg(*a, **k))
    t0 = time.perf_counter()
    msg = grid_msg(width=10_000, height=10_000, res=0.05, data=array.array("b", bytes(10_000 * 10_000)))
    build = time.perf_counter() - t0
    delivery = send_map(mapped, msg, timeout=120.0)
    del msg
    callback = mapped.node.map_seconds[-1]
    print(f"\n10000x10000 map: built in {build:.2f} s, published+delivered+handled in {delivery:.2f} s, "
          f"callback {callback * 1e3:.1f} ms")
    assert calls == []  # refused before the grid or the SDF was built
    assert callback < 0.5, callback
    assert mapped.node._sdf is room
    assert "map of 10000x10000 cells exceeds max_map_cells=16000000" in mapped.node.error_logs[-1]
    expect(ask(mapped, motion_request(goal=(2.0, 2.0))), S().GOAL_OCCUPIED)


# ---------------------------------------------------------------------------------- the node is still fine
def test_zz_node_still_serves_and_nothing_escaped(served, mapped):
    for h in (served, mapped):
        _room(h) if h is mapped else None
        expect(ask(h, motion_request(goal=(0.8, 0.2), duration=0.5)), S().OK)
        assert h.alive(), h.spin_error
        assert h.node.escaped == []
    print(f"\nfuzz: {TALLY['tried']} requests tried, {TALLY['answered']} answered; "
          f"{TALLY['maps_tried']} maps sent, {TALLY['maps_handled']} handled; 0 escaped exceptions")
    assert TALLY["tried"] == TALLY["answered"] > 200
    assert TALLY["maps_tried"] == TALLY["maps_handled"]
