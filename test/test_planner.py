"""Planner.plan (Algorithm 1) with tiny random models: well-formed results, statuses, switches, long
goals in segments, a walled-off goal, a stand text overruled by a far goal."""
import numpy as np
import pytest
import torch
from harness import walled_hall
from tiny_models import FEW_STEPS, fast, tiny_motion_model, tiny_trajectory_model

from gmd_ros import plan_checks
from gmd_ros.maps import OccupancyGrid, SignedDistanceField
from gmd_ros.planner import Planner, PlannerSettings, text_overruled_note
from gmd_ros.planning.long_goals import split_request
from gmd_ros.types import Keyframe, MotionRequest, PlanningError, Pose2D, Status


@pytest.fixture(scope="module")
def models():
    return tiny_trajectory_model(), tiny_motion_model()


@pytest.fixture(scope="module")
def planner(models):
    return Planner(models[0], models[1], fast())


@pytest.fixture(scope="module")
def sdf():
    a = np.zeros((200, 200), np.int8)  # 10 x 10 m, origin (-5, -5)
    a[:, :4] = 100
    a[90:110, 140:160] = 100  # 1 m square at map (2..3, -0.5..0.5)
    return SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(-5, -5, 0)), inflation=0.2)


def test_plan_returns_well_formed_result(planner):
    req = MotionRequest(text="a person walks forward", start=Pose2D(1.0, -2.0, 0.3), goal=Pose2D(2.5, -1.0, 1.0),
                        duration=2.0, num_candidates=2, seed=0)
    fr, stages = [], []
    r = planner.plan(req, progress=lambda f, stage: (fr.append(f), stages.append(stage)))
    assert r.status == Status.OK, r.message
    T = req.num_frames
    assert r.joints.shape == (T, 22, 3) and r.root.shape == (T, 3) and r.features.shape == (T, 263)
    assert r.joints.dtype == np.float32 and np.isfinite(r.joints).all()
    assert {"stage1", "stage2", "total"} <= set(r.timings)
    assert {"keyframe", "heading", "goal_error"} <= set(r.costs)
    # map frame: starts at the start pose, ends at the goal (imputed trajectory)
    assert np.allclose(r.root[0, :2], [1.0, -2.0], atol=0.05)
    assert np.allclose(r.root[-1, :2], [2.5, -1.0], atol=0.2)
    assert r.costs["goal_error"] < 0.2
    assert np.allclose(r.joints[:, 0, :2], r.root[:, :2], atol=1e-4)  # pelvis over the root
    assert fr and fr == sorted(fr) and fr[-1] == pytest.approx(1.0)
    assert stages == sorted(stages, key=['trajectory', 'motion'].index) and set(stages) == {'trajectory', 'motion'}
    assert r.text == req.text


def test_seed_reproducible(planner):
    req = MotionRequest(goal=Pose2D(1.5, 0.5, 0.0), duration=1.5, seed=7)
    a, b = planner.plan(req), planner.plan(req)
    assert np.array_equal(a.joints, b.joints)
    c = planner.plan(MotionRequest(goal=Pose2D(1.5, 0.5, 0.0), duration=1.5, seed=8))
    assert not np.array_equal(a.features, c.features)


def test_keyframes_and_obstacles(planner, sdf):
    req = MotionRequest(start=Pose2D(0.0, 0.0, 0.0), goal=Pose2D(1.0, 2.0, 1.57), duration=3.0,
                        keyframes=(Keyframe(1.0, 0.5, 1.0),), num_candidates=3, seed=1)
    r = planner.plan(req, sdf=sdf)
    assert r.status in (Status.OK, Status.NO_VALID_PLAN), r.message
    assert "obstacle" in r.costs and "min_clearance" in r.costs
    f = Keyframe(1.0, 0.5, 1.0).frame()
    if r.status == Status.NO_VALID_PLAN:  # a failed plan carries no trajectory
        assert r.root.shape[0] == 0 and r.joints.shape[0] == 0 and r.features.shape[0] == 0
    else:
        assert np.linalg.norm(r.root[f, :2] - [0.5, 1.0]) < 0.2
        xy = torch.tensor(r.root[:, :2])
        assert float(sdf(xy).min()) > 0  # hard collision check: never inside the inflated obstacle


@pytest.mark.parametrize("req,status", [
    (MotionRequest(duration=0.0), Status.INVALID_REQUEST),
    (MotionRequest(duration=-1.0), Status.INVALID_REQUEST),
    (MotionRequest(duration=60.0), Status.INVALID_REQUEST),
    (MotionRequest(num_candidates=0), Status.INVALID_REQUEST),
    (MotionRequest(num_candidates=1000), Status.INVALID_REQUEST),
    (MotionRequest(duration=3.0, keyframes=(Keyframe(2.0, 1, 0), Keyframe(1.0, 0.5, 0))), Status.INVALID_REQUEST),
    (MotionRequest(duration=3.0, keyframes=(Keyframe(4.0, 1, 0),)), Status.INVALID_REQUEST),
    (MotionRequest(start=Pose2D(-20, 0, 0)), Status.START_OUTSIDE_MAP),
    (MotionRequest(start=Pose2D(2.5, 0.0, 0)), Status.START_OCCUPIED),
    (MotionRequest(goal=Pose2D(30.0, 0.0, 0)), Status.GOAL_OUTSIDE_MAP),
    (MotionRequest(goal=Pose2D(2.5, 0.1, 0)), Status.GOAL_OCCUPIED),
    (MotionRequest(goal=Pose2D(1.0, 0.0, 0), keyframes=(Keyframe(1.0, 2.5, 0.0),)), Status.GOAL_OCCUPIED),
])
def test_bad_requests(planner, sdf, req, status):
    with pytest.raises(PlanningError) as e:
        planner.validate(req, sdf)
    assert e.value.status == status
    r = planner.plan(req, sdf=sdf)
    assert r.status == status and not r.ok and r.message


def test_cancel(planner):
    calls = []

    def cancel():
        calls.append(1)
        return len(calls) > 2

    r = planner.plan(MotionRequest(goal=Pose2D(1, 0, 0), duration=1.0, seed=0), should_cancel=cancel)
    assert r.status == Status.CANCELED


def test_a_cancel_during_the_last_step_ends_the_plan_before_the_selection(planner):
    done = []
    r = planner.plan(MotionRequest(goal=Pose2D(1, 0, 0), duration=1.0, seed=0),
                     progress=lambda fraction, _stage: done.append(fraction), should_cancel=lambda: 1.0 in done)
    assert done[-1] == 1.0 and r.status == Status.CANCELED, r.message


def test_long_goal_extends_duration(planner):
    r = planner.plan(MotionRequest(goal=Pose2D(6.0, 0.0, 0.0), duration=1.0, seed=0))
    assert r.status == Status.OK, r.message
    assert r.root.shape[0] >= int(6.0 / 1.6 * 20)
    assert np.linalg.norm(r.root[-1, :2] - [6.0, 0.0]) < 0.2


def test_timed_keyframes_keep_their_times_up_to_running_pace(planner):
    # 2.5 m in 1 s: faster than a walk (max_speed 1.6), within max_keyframe_speed 4 -> not retimed
    kfs = (Keyframe(t=0.5, x=1.25, y=0.0), Keyframe(t=1.0, x=2.5, y=0.0))
    r = planner.plan(MotionRequest(keyframes=kfs, duration=1.0, seed=0))
    assert r.status == Status.OK, r.message
    assert r.root.shape[0] == MotionRequest(duration=1.0).num_frames
    # 3 m in 0.5 s = 6 m/s: beyond max_keyframe_speed -> retimed to 3 / 4 = 0.75 s (15 frames), then
    # rounded up to the models' frame step
    r = planner.plan(MotionRequest(keyframes=(Keyframe(t=0.5, x=3.0, y=0.0),), duration=0.5, seed=0))
    assert r.status == Status.OK, r.message
    step = planner.frame_step
    assert r.root.shape[0] == -(-MotionRequest(duration=0.75).num_frames // step) * step


def test_long_goal_segments(models):
    p = Planner(*models, fast(limits__max_duration=2.0))
    r = p.plan(MotionRequest(goal=Pose2D(5.0, 0.0, 0.0), duration=2.0, seed=0))
    assert r.status == Status.OK, r.message
    assert "segments" in r.message
    assert np.linalg.norm(r.root[-1, :2] - [5.0, 0.0]) < 0.25
    rej = Planner(*models, fast(limits__max_duration=2.0, limits__long_goals="reject"))
    assert rej.plan(MotionRequest(goal=Pose2D(5.0, 0.0, 0.0), duration=2.0)).status == Status.INVALID_REQUEST


def test_a_plan_in_segments_hands_over_its_first_segments_before_the_whole_motion(models):
    p = Planner(*models, fast(limits__max_duration=2.0))
    req = MotionRequest(goal=Pose2D(5.0, 0.0, 0.0), duration=2.0, seed=0)
    so_far = []
    r = p.plan(req, on_segment=so_far.append)
    assert r.ok, r.message
    n = int(r.costs["segments"])
    assert n >= 2 and len(so_far) == n - 1  # after each segment but the last
    lengths = [len(m.joints) for m in so_far] + [len(r.joints)]
    assert all(a < b for a, b in zip(lengths, lengths[1:]))  # each hand-over longer, the whole longest
    for m in so_far:  # the whole motion begins with exactly the frames handed over
        assert m.ok and np.array_equal(m.joints, r.joints[:len(m.joints)])
        assert np.array_equal(m.root, r.root[:len(m.root)])
    assert np.array_equal(p.plan(req).joints, r.joints)  # the same motion as without the hand-over


def test_ablation_switches(models):
    traj, motion = models
    req = MotionRequest(goal=Pose2D(1.0, 0.5, 0.0), duration=1.5, seed=0)
    single = Planner(None, motion, fast(ablation__two_stage=False))
    r = single.plan(req)
    # (keyframes are imputed only for t >= 20, so a random model may drift off: NO_VALID_PLAN)
    assert r.status in (Status.OK, Status.NO_VALID_PLAN) and "stage1" not in r.timings
    assert r.joints.shape == ((30, 22, 3) if r.ok else (0, 22, 3)) and "stage2" in r.timings
    for kw in (dict(stage1__guidance__dense=False, stage2__guidance__dense=False), dict(ablation__p2p_imputation=False),
               dict(imputation__tau=1000)):
        assert Planner(traj, motion, fast(**kw)).plan(req).joints.shape == (30, 22, 3)
    noproj = Planner(traj, tiny_motion_model(projection=False), fast(ablation__emphasis_projection=False))
    assert noproj.plan(req).status == Status.OK
    with pytest.raises(ValueError):
        Planner(traj, motion, fast(ablation__emphasis_projection=False))


def test_keyframe_snap_makes_keyframes_exact(models):
    """keyframe_snap makes keyframes exact (the sampled miss stays in the costs)."""
    kfs = (Keyframe(t=0.5, x=0.6, y=0.2), Keyframe(t=1.2, x=1.2, y=-0.3))
    req = MotionRequest(keyframes=kfs, duration=1.5, seed=3)
    raw = Planner(*models, fast(post__keyframe_snap=False)).plan(req)
    snapped = Planner(*models, fast(post__keyframe_snap=True)).plan(req)
    assert raw.ok and snapped.ok, (raw.message, snapped.message)
    assert snapped.costs["goal_error"] < 1e-3 < raw.costs["goal_error"]
    assert snapped.costs["goal_error_sampled"] == pytest.approx(raw.costs["goal_error_sampled"], abs=1e-9)


def test_result_carries_global_rotations_in_the_map_frame(planner):
    """result.rotations (T, 22, 4) wxyz, map frame: a joint's global rotation turns each child's
    rest bone (ROS axes) onto the planned bone (checked where the parent has one child: the IK
    solves those exactly)."""
    from gmd_ros import frames
    from gmd_ros.motion import skeleton

    r = planner.plan(MotionRequest(start=Pose2D(1.0, 2.0, 0.7), goal=Pose2D(2.0, 3.0, 0.0), duration=1.5, seed=0))
    assert r.ok, r.message
    assert r.rotations.shape == (r.joints.shape[0], 22, 4) and r.rotations.dtype == np.float32
    np.testing.assert_allclose(np.linalg.norm(r.rotations, axis=-1), 1.0, atol=1e-5)
    rest = frames.hml_to_ros(skeleton.rest_offsets())
    children = {p: [j for j, q in enumerate(skeleton.PARENTS) if q == p] for p in range(22)}
    checked = 0
    for j in range(1, 22):
        p = skeleton.PARENTS[j]
        if len(children[p]) != 1:
            continue
        bone = r.joints[:, j] - r.joints[:, p]
        pred = skeleton.quat_rotate(r.rotations[:, p].astype(np.float64), np.broadcast_to(rest[j], bone.shape))
        cos = (bone * pred).sum(-1) / np.linalg.norm(bone, axis=-1) / np.linalg.norm(pred, axis=-1)
        assert cos.min() > 0.99, (j, cos.min())
        checked += 1
    assert checked >= 15


def test_warmup_encodes_the_text_and_plans(models):
    p = Planner(models[0], models[1], fast())
    enc = p.motion_model.text_encoder()
    enc._cache.pop("warm text", None)
    r = p.warmup(text="warm text", num_candidates=2)
    assert r.ok and r.root.shape[0] == 2 * 20 and "warm text" in enc._cache
    short = Planner(models[0], models[1], fast(limits__max_duration=1.0))
    with pytest.raises(PlanningError, match="warm-up plan failed"):
        short.warmup()


def test_a_route_led_goal_samples_one_stage1_path_for_all_candidates(models):
    from gmd_ros.planning.settings import ROUTE_STEPS
    from tiny_models import record_stage2
    p = Planner(*models, fast())
    _, paths = record_stage2(p, models[1])
    rows = []
    forward = models[0].net.forward
    models[0].net.forward = lambda x, *a, **k: (rows.append(x.shape[0]), forward(x, *a, **k))[1]
    try:
        r = p.plan(MotionRequest(text="walk", goal=Pose2D(1.5, 0.3, 0.0), duration=2.0, num_candidates=3, seed=0))
        kf = p.plan(MotionRequest(text="walk", keyframes=(Keyframe(1.0, 0.8, 0.2),), goal=Pose2D(1.5, 0.3, 0.0),
                                  duration=2.0, num_candidates=3, seed=0))
    finally:
        models[0].net.forward = forward
    assert r.ok and kf.ok and len(paths) == 2
    shared, own = paths
    assert shared.xz.shape[0] == 3 and all(torch.equal(shared.xz[0], shared.xz[b]) for b in (1, 2))
    assert not torch.equal(own.xz[0], own.xz[1])  # keyframes of its own: a path per candidate
    n1 = min(FEW_STEPS["stage1.steps"], ROUTE_STEPS)
    assert rows[:n1] == [2] * n1  # one path: the two classifier-free halves of one row
    assert rows[n1:] and set(rows[n1:]) == {6}


def test_a_batch_that_collides_with_the_shortcuts_is_planned_again_without_them(models, sdf, monkeypatch):
    """A route-led goal samples one stage-1 path for its candidates and stage 2 has guidance only
    at high noise; when that batch collides, the same batch is planned again without those
    shortcuts (a path per candidate, guidance at every step) before the route-following repair."""
    from gmd_ros.planning import stages
    from gmd_ros.types import MotionResult

    body = tiny_motion_model(1, body=True)  # its joints stay where a body has them: the whole-body check passes
    p = Planner(models[0], body, fast())
    tried = []
    real = p._algorithm1
    seen = {"shared": [], "cfg_min_t": []}
    real_sample = stages._Stage._sample

    def algorithm1(problem, *a, **kw):
        tried.append("quick" if problem.quick else ("repair" if problem.follow_route else "careful"))
        if problem.quick:  # the quick batch collides
            return MotionResult(Status.NO_VALID_PLAN, "no valid candidate out of 2: the best collides")
        return real(problem, *a, **kw)

    def sample(self, problem, goal, imputer, callback, traj_cond=None):
        if isinstance(self, stages.MotionStage):
            seen["cfg_min_t"].append(self.stage.cfg_min_t if problem.quick else 0)
        seen["shared"].append(problem.num_candidates)
        return real_sample(self, problem, goal, imputer, callback, traj_cond)

    monkeypatch.setattr(p, "_algorithm1", algorithm1)
    monkeypatch.setattr(stages._Stage, "_sample", sample)
    req = MotionRequest(text="a person walks", goal=Pose2D(1.5, 0.5, 0.0), duration=2.0, num_candidates=2, seed=3)
    r = p.plan(req, sdf=sdf)
    assert tried == ["quick", "careful"] and r.ok, (tried, r.message)
    assert "planned again: every candidate on its own path" in r.message
    assert seen["shared"][0] == 2 and seen["cfg_min_t"] == [0]  # both paths sampled; guidance at every step
    tried.clear()
    none = Planner(models[0], body, fast())  # no shortcut taken: no second try
    none.settings.stage1.shared_route, none.settings.stage2.cfg_min_t = False, 0
    monkeypatch.setattr(none, "_algorithm1", algorithm1)
    r = none.plan(req, sdf=sdf)
    assert tried[0] == "quick" and "careful" not in tried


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


@pytest.fixture(scope="module")
def walled_room():
    return walled_hall()


def test_walled_off_goal_plan_fails_without_a_trajectory(planner, walled_room):
    r = planner.plan(MotionRequest(start=Pose2D(2.0, 3.0, 0.0), goal=Pose2D(8.0, 3.0, 0.0), seed=0),
                     sdf=walled_room)
    assert r.status == Status.NO_VALID_PLAN and "the goal (8.00, 3.00)" in r.message
    assert r.root.shape[0] == 0 and r.joints.shape[0] == 0


@pytest.fixture(scope="module")
def lenient():
    """A tiny-model planner that takes any end as the goal (goal tolerance 50 m)."""
    return Planner(tiny_trajectory_model(), tiny_motion_model(),
                   PlannerSettings().updated({"stage1.steps": 4, "stage2.steps": 3, "selection.goal_tolerance": 50.0}))


def test_a_far_goal_overrules_a_stand_text_and_the_message_says_so(lenient):
    far = MotionRequest(text="a person stands still", start=Pose2D(1.0, -1.0, 0.4), goal=Pose2D(6.0, -1.0, 0.0),
                        duration=4.0, num_candidates=2, seed=5)
    r = lenient.plan(far)
    assert r.status == Status.OK, r.message
    assert "the text asks to stay in place, overruled by the goal 5.00 m away" in r.message
    assert r.message.startswith("planned ")  # the plan's own message, then the note
    # planned as any goal request: the selection held it to the goal
    assert r.costs["goal_error"] <= lenient.settings.selection.goal_tolerance
    walk = lenient.plan(MotionRequest(text="a person walks forward", start=far.start, goal=far.goal,
                                      duration=4.0, num_candidates=2, seed=5))
    assert walk.ok and "overruled" not in walk.message
    near = lenient.plan(MotionRequest(text="a person stands still", start=far.start, goal=Pose2D(1.2, -1.1, 0.0),
                                      duration=4.0, num_candidates=2, seed=5))
    assert near.ok and "overruled" not in near.message
    text_only = lenient.plan(MotionRequest(text="a person stands still", duration=4.0, num_candidates=2, seed=5))
    assert text_only.ok and "overruled" not in text_only.message


def test_the_note_names_the_farthest_target():
    req = MotionRequest(text="someone stays in place without moving", start=Pose2D(0.0, 0.0, 0.0),
                        keyframes=(Keyframe(1.0, 0.1, 0.0), Keyframe(3.0, 2.0, 0.0)), duration=4.0)
    assert text_overruled_note(req) == "; the text asks to stay in place, overruled by keyframe 1 2.00 m away (the plan goes there)"
    assert text_overruled_note(MotionRequest(text="someone stays in place without moving",
                                             goal=Pose2D(0.2, 0.1, 0.0))) == ""
    assert text_overruled_note(MotionRequest(text="a person jogs forward", goal=Pose2D(5.0, 0.0, 0.0))) == ""
