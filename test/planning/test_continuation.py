"""Taking over a motion while it plays (gmd_ros.planning.continuation): where a plan starts, the
switch, the figures that measure it, and the obstacle checks of a newer map."""
from __future__ import annotations

import math

import numpy as np
import pytest
from harness import node_planner

from gmd_ros import frames
from gmd_ros.maps import OccupancyGrid, sdf_from_grid
from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.body import JOIN_FRAMES, in_motion, rigid_projection
from gmd_ros.planning import continuation as cont
from gmd_ros.types import FPS, MotionRequest, MotionResult, Pose2D, Status


def walking(T=80, speed=1.2, y=0.0, x0=0.0):
    """A rigid skeleton gliding along +x at ``speed`` (map frame, z up), its root path and yaw 0."""
    rest = frames.hml_to_ros(np.asarray(sk.rest_pose(), np.float64))
    rest = rest - rest[0] + np.array([0.0, 0.0, 0.95])
    rest[:, 2] -= rest[:, 2].min()  # soles on the floor
    t = np.arange(T) / FPS
    joints = rest[None] + np.stack([x0 + speed * t, np.full(T, y), np.zeros(T)], -1)[:, None]
    root = np.stack([x0 + speed * t, np.full(T, y), np.zeros(T)], -1)
    return MotionResult(Status.OK, "walking", joints=joints.astype(np.float32), root=root.astype(np.float32),
                        rotations=np.zeros((T, 22, 4), np.float32), features=np.zeros((T, 263), np.float32))


def test_playing_maps_time_to_frames_and_holds_the_last():
    p = cont.Playing(walking(40), t0=10.0, request=MotionRequest())
    assert p.frame_at(9.0) == 0 and p.frame_at(10.0) == 0 and p.frame_at(10.0 + 5 / FPS) == 5
    assert p.frame_at(100.0) == 39 and not p.moving(100.0) and p.moving(10.5)
    assert p.time_of(20) == pytest.approx(11.0)


def test_switch_frame_is_ahead_of_the_playback_or_none_past_the_end():
    p = cont.Playing(walking(40), t0=0.0, request=MotionRequest())
    assert cont.switch_frame(p, 0.5) == 10 + cont.SWITCH_SLACK
    assert cont.switch_frame(p, 1.95) is None  # frame 39 is the last: nothing left to take over


def test_schedule_plays_each_motion_from_its_start_and_a_newer_one_replaces_later_ones():
    s = cont.Schedule()
    a = cont.Playing(walking(40), 0.0, MotionRequest())
    b = cont.Playing(walking(40), 1.0, MotionRequest())
    c = cont.Playing(walking(40), 0.5, MotionRequest())
    s.add(a, now=0.0)
    s.add(b, now=0.2)
    assert s.at(0.9)[0] is a and s.at(1.2)[0] is b and s.at(1.2)[1] == 4
    s.add(c, now=0.3)  # switches earlier than b: b is never played
    assert s.newest() is c and s.at(1.2)[0] is c and s.at(0.4)[0] is a


def test_continued_request_starts_on_the_played_frame_with_its_body():
    r = walking(40)
    p = cont.Playing(r, 0.0, MotionRequest())
    req = cont.continued_request(MotionRequest(goal=Pose2D(5, 0, 0)), p, 12)
    assert req.start == p.pose(12)
    assert np.array_equal(req.lead_in, r.joints[11:13 + cont.OVERLAP]) and in_motion(req.lead_in[:2])
    end = cont.continued_request(MotionRequest(goal=Pose2D(5, 0, 0)), p, 39)  # the last frame: no overlap
    assert np.array_equal(end.lead_in, r.joints[38:40])
    limits = type("L", (), {"max_duration": 10, "min_frames": 8, "max_candidates": 4})()
    req.validate(limits)
    from gmd_ros.types import MAX_OVERLAP, PlanningError
    with pytest.raises(PlanningError, match="lead_in must be 2 to"):
        MotionRequest(lead_in=r.joints[:MAX_OVERLAP + 3]).validate(limits)  # too long an overlap
    with pytest.raises(PlanningError, match="more than the plan's"):
        short = type("L", (), {"max_duration": 10, "min_frames": 4, "max_candidates": 4})()
        MotionRequest(duration=0.25, lead_in=r.joints[:8]).validate(short)  # longer than the plan
    assert not in_motion(np.repeat(r.joints[:1], 2, 0))


def test_splice_starts_on_the_played_frame_and_fades_the_offset_out():
    old = walking(80)
    p = cont.Playing(old, 0.0, MotionRequest())
    k = 30
    new = walking(60, x0=float(old.root[k, 0]))
    new.joints = new.joints + np.float32([0.04, 0.03, 0.0])  # the new plan's body sits 5 cm off
    new.root[:, :2] += np.float32([0.04, 0.03])
    out = cont.splice(p, k, new)
    assert np.allclose(out.joints[0], old.joints[k], atol=1e-5)  # no jump at the switch
    assert np.allclose(out.root[0], old.root[k], atol=1e-5)
    assert np.allclose(out.joints[JOIN_FRAMES:], new.joints[JOIN_FRAMES:], atol=1e-5)  # then the new plan
    assert np.allclose(out.joints, rigid_projection(out.joints), atol=1e-5)  # bones kept
    f = {n: v for n, v in out.costs.items() if n.startswith("switch.")}
    assert f["switch.root_jump"] < 0.01 and f["switch.fastest_joint"] < 1.2 + 0.05 * FPS / JOIN_FRAMES * 2


def test_a_late_switch_takes_the_new_plan_from_the_same_instant():
    old = walking(80)
    p = cont.Playing(old, 0.0, MotionRequest())
    new = walking(60, x0=float(old.root[30, 0]))
    out = cont.splice(p, 30, new, at=34)
    assert np.allclose(out.joints[0], old.joints[34], atol=1e-5) and len(out.joints) == 56
    assert np.allclose(out.joints[-1], new.joints[-1], atol=1e-5)
    with pytest.raises(ValueError):
        cont.splice(p, 30, new, at=29)  # before the frame it was made for


def test_take_over_switches_after_the_playback_or_says_why_not():
    old = walking(80)
    p = cont.Playing(old, t0=0.0, request=MotionRequest())
    k = 30
    new = walking(60, x0=float(old.root[k, 0]))
    now = 20 / FPS  # frame 20 plays: a plan for frame 30 switches there, on time
    taken = cont.take_over(p, k, new, now)
    assert taken.frame == k and not taken.again and taken.result.ok
    assert taken.start_time == pytest.approx(p.time_of(k)) and "at its frame 30" in taken.result.message
    late = cont.take_over(p, k, new, (k + 4) / FPS)  # ready late: 4 + SWITCH_SLACK frames after k
    assert late.frame == k + 4 + cont.SWITCH_SLACK and late.result.costs["switch.late_frames"] == 6
    too_late = cont.take_over(p, k, new, (k + cont.MAX_LATE + 1) / FPS)
    assert too_late.frame is None and too_late.again and too_late.result.status == Status.TIMEOUT
    obstacle = cont.take_over(p, k, new, now, before=k)  # the switch would come at the obstacle
    assert obstacle.frame is None and not obstacle.again and obstacle.result.status == Status.TIMEOUT
    blocked = cont.take_over(p, k, new, now, blocked=lambda m: 3)  # the join passes an obstacle
    assert blocked.frame is None and blocked.again and blocked.result.status == Status.NO_VALID_PLAN
    ended = cont.take_over(p, 79, walking(40, x0=float(old.root[79, 0])), 10.0)  # the motion has ended
    assert ended.frame == 79 and ended.start_time == 10.0 and "last frame" in ended.result.message
    # what take_over refuses, a plan being made can be stopped at
    assert not cont.too_late(p, k, now) and not cont.too_late(p, k, (k + cont.MAX_LATE - cont.SWITCH_SLACK) / FPS)
    assert cont.too_late(p, k, (k + cont.MAX_LATE + 1) / FPS) and cont.too_late(p, k, now, before=k)
    assert not cont.too_late(p, 79, 10.0)  # continuing from the last frame is never late


def test_switch_figures_see_a_sliding_stance_foot_and_a_step_in_the_root():
    old = walking(40, speed=0.0)  # standing: both feet on the floor
    after = old.joints[20:].astype(np.float64).copy()
    after[1:11, 10, 0] += np.linspace(0.003, 0.03, 10)  # the left foot slides 3 cm over the switch
    after[11:, 10, 0] += 0.03
    f = cont.switch_figures(old.joints[:21], after)
    assert f["foot_slide"] == pytest.approx(0.03, abs=1e-3)
    after = old.joints[20:].astype(np.float64).copy()
    after[1:] += np.array([0.1, 0.0, 0.0])  # the whole body jumps 10 cm
    f = cont.switch_figures(old.joints[:21], after)
    assert f["root_jump"] == pytest.approx(0.1, abs=1e-3) and f["fastest_joint"] == pytest.approx(2.0, abs=1e-3)
    f = cont.switch_figures(old.joints[:21], old.joints[20:])
    assert f["foot_slide"] == 0.0 and f["root_jump"] == 0.0 and f["fastest_joint"] == 0.0


def test_the_cmu_clips_stance_feet_pass_the_switch_slide_check_at_every_frame():
    """A check real motion fails is a wrong check: the real walks' feet, each frame taken as a switch."""
    import glob
    import os

    from gmd_ros.data.bvh_import import import_clip
    from gmd_ros.motion.body import CONTACT_SPEED

    top = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    slides, loose = [], []
    for amc in sorted(glob.glob(os.path.join(top, "data_real", "cmu", "*.amc"))):
        asf = os.path.join(os.path.dirname(amc), os.path.basename(amc).split("_")[0] + ".asf")
        j = frames.hml_to_ros(np.asarray(import_clip(amc, asf=asf), np.float64))
        for s in range(1, len(j) - 1):
            w = j[max(0, s - cont.WINDOW - 1):s + cont.WINDOW + 1]
            c = min(s, cont.WINDOW + 1)
            slides.append(cont.switch_figures(w[:c + 1], w[c:])["foot_slide"])
            # the same stance at the contact rule's 0.5 m/s: landing and roll-off too
            loose.append(cont._stance_slide(w, c, FPS, CONTACT_SPEED))
    assert len(slides) > 200
    assert max(slides) <= 0.0201  # the plausible-body limit at a switch
    assert max(loose) > 0.03  # what the stance at 0.5 m/s would have called a slide


def _box_map(x0, x1, y0=-0.5, y1=0.5):
    a = np.zeros((80, 160), np.int8)  # 16 x 8 m at 0.1 m, origin (-2, -4)
    res = 0.1
    a[int((y0 + 4) / res):int((y1 + 4) / res), int((x0 + 2) / res):int((x1 + 2) / res)] = 100
    return sdf_from_grid(OccupancyGrid.from_array(a, res, Pose2D(-2.0, -4.0, 0.0)))


def test_first_blocked_frame_uses_the_plans_collision_rule_and_stop_goal_keeps_its_distance():
    r = walking(120)  # 0 .. 7.1 m along x
    sdf = _box_map(5.0, 5.5)
    blocked = cont.first_blocked_frame(r, sdf, 0.0, 0.03)
    x = float(r.root[blocked, 0])
    assert 5.0 - 0.25 - 0.2 < x < 5.0  # the inflated root (0.25 m) or a hand reaches the box first
    assert cont.first_blocked_frame(r, sdf, 0.0, 0.03, start=blocked + 20) is None  # past the box: clear
    assert cont.first_blocked_frame(r, _box_map(5.0, 5.5, 2.0, 3.0), 0.0, 0.03) is None
    p = cont.Playing(r, 0.0, MotionRequest())
    stop = cont.stop_goal(p, blocked, first=10)
    assert x - stop.x == pytest.approx(cont.STOP_DISTANCE, abs=1.2 / FPS)
    assert cont.stop_goal(p, blocked, first=blocked - 2) is None  # no room left to stop before it


def test_plan_times_expect_the_quickest_recent_plan():
    t = cont.PlanTimes(first=1.5)
    assert t.expect(4) == 1.5
    for s in (0.5, 0.9, 0.6):
        t.record(4, s)
    assert t.expect(4) == 0.5 and t.expect(1) == 1.5
    for s in (0.7,) * cont.PlanTimes.KEEP:  # only the last KEEP count
        t.record(4, s)
    assert t.expect(4) == 0.7


def test_a_plan_that_continues_a_motion_takes_its_body_and_keeps_its_pace():
    from gmd_ros.motion.body import continued_features

    planner = node_planner()
    first = planner.plan(MotionRequest(goal=Pose2D(2.0, 0.0, 0.0), duration=4.0, seed=1))
    p = cont.Playing(first, 0.0, MotionRequest())
    req = cont.continued_request(MotionRequest(goal=Pose2D(2.0, 1.0, 0.0), duration=3.0, seed=2), p, 30)
    pieces = []
    real = planner._plan_one
    planner._plan_one = lambda piece, *a, **kw: pieces.append(piece) or real(piece, *a, **kw)
    out = planner.plan(req)
    assert out.ok, out.message
    lead = continued_features(req.lead_in, req.start)
    assert len(req.lead_in) == 2 + cont.OVERLAP and len(lead) == 1 + cont.OVERLAP
    assert np.allclose(out.features[0], lead[0], atol=1e-4)  # imputed: the start's whole body
    assert np.allclose(out.features[1:len(lead), 4:], lead[1:, 4:], atol=1e-4)  # and the body over the overlap
    assert np.allclose(out.root[0], first.root[30], atol=1e-5)
    moving = cont.continued_request(MotionRequest(goal=Pose2D(3.0, 0.5, 0.0), duration=3.0, seed=2),
                                    cont.Playing(walking(40), 0.0, MotionRequest()), 20)
    pieces.clear()
    assert planner.plan(moving).ok and pieces[0].ramps == (False, True)  # a walk goes on at its pace
    standing = cont.continued_request(MotionRequest(goal=Pose2D(2.0, 1.0, 0.0), duration=3.0, seed=2),
                                      cont.Playing(walking(40, speed=0.0), 0.0, MotionRequest()), 20)
    pieces.clear()
    assert planner.plan(standing).ok and pieces[0].ramps == (True, True)  # a body at rest speeds up


def test_brake_slows_the_motion_to_a_stop_along_its_own_path():
    r = walking(80, speed=1.2)
    p = cont.Playing(r, 0.0, MotionRequest())
    out = cont.brake(p, 20, 30)
    assert np.allclose(out.joints[0], r.joints[20], atol=1e-5) and np.allclose(out.joints[-1], r.joints[30], atol=1e-5)
    assert len(out.joints) == 2 * 10 + 1  # twice the frames' time
    speed = np.linalg.norm(np.diff(out.root[:, :2], axis=0), axis=-1) * FPS
    assert speed[0] <= 1.2 + 1e-4 and np.all(np.diff(speed) <= 1e-4) and speed[-1] < 0.1  # ever slower
    sdf = _box_map(5.0, 5.5)
    assert cont.first_blocked_frame(out, sdf, 0.0, 0.03) is None  # on the played path, short of the box


def test_a_far_offset_fades_slowly_enough_to_add_little_speed():
    old = walking(120)
    p = cont.Playing(old, 0.0, MotionRequest())
    new = walking(100, x0=float(old.root[30, 0]) + 0.0)
    new.joints = new.joints + np.float32([0.0, 1.0, 0.0])  # a plan that parted by 1 m sideways
    new.root[:, 1] += 1.0
    out = cont.splice(p, 30, new, at=30)
    n = cont.blend_frames(1.0)
    assert n > 50
    speed = np.linalg.norm(np.diff(out.root[:, :2], axis=0), axis=-1) * FPS
    assert speed.max() <= 1.2 + cont.BLEND_SPEED + 0.05  # the walk's pace plus at most the fade's share
    assert np.allclose(out.root[n:, :2], new.root[n:, :2], atol=1e-5)
