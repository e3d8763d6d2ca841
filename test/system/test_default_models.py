"""Quality checks of the embedded default models (models/*.safetensors) at the default settings.

These are the shipped artefacts a user gets with no download; the full evaluation is
`python -m gmd_ros.evaluate` (docs/evaluation.md describes it). Fixed seeds; a few plans only.
"""
import math
import os

import numpy as np
import pytest
import torch
from harness import TOP

from gmd_ros import frames, text_checks
from gmd_ros.maps import load_map, sdf_from_grid
from gmd_ros.motion import metrics
from gmd_ros.models.loading import ModelSettings
from gmd_ros.planner import Planner, PlannerSettings
from gmd_ros.types import Keyframe, MotionRequest, Pose2D, Status

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def planner():
    torch.manual_seed(0)
    return Planner.from_default(PlannerSettings())


@pytest.fixture(scope="module")
def sandbox():
    return sdf_from_grid(load_map(os.path.join(TOP, "maps", "tb3_sandbox.yaml")))


def test_embedded_models_are_shipped_and_small():
    files = [os.path.join(ModelSettings().dir, f) for f in ("trajectory.safetensors", "motion.safetensors")]
    assert all(os.path.isfile(f) for f in files), files
    assert sum(os.path.getsize(f) for f in files) <= 50 * 2 ** 20


PILLAR_WALK = MotionRequest(text="a person walks forward", start=Pose2D(-2.0, -0.55, 0.0),
                            goal=Pose2D(2.0, 0.55, 0.0), duration=6.0, num_candidates=4, seed=0)


def test_pillar_field_walk_is_whole_body_clear_or_refused(planner, sandbox):
    """Between the sandbox's pillars (0.7 m gaps) the models' arms swing into them: at the defaults
    this walk is refused rather than delivered with a wrist in a pillar, and a refusal carries no
    trajectory."""
    res = planner.plan(PILLAR_WALK, sdf=sandbox)
    if res.ok:
        pts = torch.as_tensor(res.joints[..., :2].reshape(-1, 2))
        assert float(sandbox(pts).min()) + sandbox.inflation > 0.0
    else:
        assert res.status == Status.NO_VALID_PLAN and "joint in an occupied cell" in res.message
        assert res.joints.shape[0] == 0 and res.root.shape[0] == 0


def test_plan_through_the_pillar_field_is_collision_free_and_reaches_the_goal(planner, sandbox):
    # the straight line from start to goal crosses the pillar at (0, 0); the root-only check of the
    # published GMD (selection.whole_body false): the root clears the inflated pillars
    root_only = Planner(planner.trajectory_stage.model, planner.motion_stage.model,
                        planner.settings.updated({"selection.whole_body": False}))
    res = root_only.plan(PILLAR_WALK, sdf=sandbox)
    assert res.status == Status.OK, res.message
    assert res.costs["min_clearance"] > 0.0
    assert np.hypot(*(res.root[-1, :2] - [2.0, 0.55])) < 0.2
    assert metrics.obstacle_penetration(res.root[:, :2], sandbox, radius=0.0) == 0.0
    joints_hml = frames.ros_to_hml(res.joints)
    # The model's own joints skate (0.6-0.7 on the held-out set); the stance/swing clean-up
    # ("plant") delivers ~0.02 with a foot standing on the floor in ~85 % of the frames (data: 98 %).
    skating = metrics.foot_skating_ratio(joints_hml)
    assert skating <= 0.05
    assert skating == pytest.approx(res.costs["foot_skating"], abs=1e-6)
    assert res.costs["foot_skating"] <= res.costs["foot_skating_raw"]
    support = metrics.foot_contact_shares(joints_hml)["support"]
    assert support >= 0.7 and support == pytest.approx(res.costs["foot_support"])
    assert np.isfinite(res.features).all() and res.joints.shape == (120, 22, 3)
    # a person stands on the floor: the feet are near z = 0 and the head well above the pelvis
    assert res.joints[..., 2].min() > -0.05
    assert (res.joints[:, 15, 2] - res.joints[:, 0, 2]).min() > 0.3


def test_keyframes_are_reached(planner):
    start = Pose2D(0.0, 0.0, 0.5)
    kfs = (Keyframe(2.0, 1.2, 1.0), Keyframe(4.0, 2.0, 2.2), Keyframe(6.0, 3.5, 2.5))
    res = planner.plan(MotionRequest(text="a person walks", start=start, keyframes=kfs, duration=6.0,
                                     num_candidates=2, seed=1))
    assert res.status == Status.OK, res.message
    for k in kfs:
        assert np.hypot(*(res.root[k.frame() if k.frame() < len(res.root) else -1, :2] - [k.x, k.y])) < 0.2


def test_reach_is_per_axis_forward_runs_are_planned_backward_ones_rejected(planner):
    """The model's x0 clamp allows ~15.6 m ahead but only ~10.8 m behind (the data mean lies ahead)."""
    start = Pose2D(1.0, -2.0, 0.5)
    ahead = (math.cos(start.yaw), math.sin(start.yaw))
    def req(d):
        kf = Keyframe(5.0, start.x + d * ahead[0], start.y + d * ahead[1])
        return MotionRequest(text="a person runs forward", start=start, keyframes=(kf,), duration=6.0, seed=0)
    assert planner.reach.radius() < 13.0                          # beyond the every-direction radius ...
    res = planner.plan(req(13.0))                           # ... but within the forward reach
    assert res.status == Status.OK, res.message
    res = planner.plan(req(-13.0))
    assert res.status == Status.INVALID_REQUEST and "reach" in res.message


@pytest.mark.parametrize("seconds", [6.05, 6.15])
def test_a_duration_off_the_models_frame_step_is_planned_whole(planner, seconds):
    """The shipped U-Nets were trained on whole windows: a frame count off their 4-frame step is
    rounded up, not zero-padded (padded, the last frames put a knee metres from the pelvis)."""
    from gmd_ros.motion.representation import features_to_joints

    r = planner.plan(MotionRequest(text="a person walks", duration=seconds, num_candidates=2, seed=4))
    assert r.ok, r.message
    assert len(r.joints) % planner.frame_step == 0 and len(r.joints) >= round(seconds * 20)
    j = np.asarray(features_to_joints(r.features, absolute=True))
    assert np.linalg.norm(j - j[:, :1], axis=-1).max() < 1.3  # the model's own body stays a body


SIDE_PROMPTS = [("sidestep_left", "a person sidesteps to the left"), ("sidestep_right", "a person sidesteps to the right"),
                ("turn_left", "a person walks forward and turns left"), ("turn_right", "a person walks forward and turns right"),
                ("curve_left", "a person walks in a curve to the left"), ("curve_right", "a person walks in a curve to the right")]


def test_sidesteps_turns_and_curves_go_to_the_side_the_text_names(planner):
    sides = []
    for behaviour, prompt in SIDE_PROMPTS:
        named = text_checks.LEFT_RIGHT[behaviour]
        for seed in (1, 2):
            r = planner.plan(MotionRequest(text=prompt, duration=6.0, num_candidates=1, seed=seed))
            assert r.ok, r.message
            side = text_checks.check(behaviour, frames.ros_to_hml(np.asarray(r.joints, dtype=np.float64))).side
            assert side != -named, (prompt, seed)  # never the other side
            sides.append(side == named)
    assert sum(sides) >= 2 * len(sides) / 3, sides


def _hml_joints(r) -> np.ndarray:
    return frames.ros_to_hml(np.asarray(r.joints, dtype=np.float64))


def test_a_walk_that_stops_ends_standing(planner):
    """"walks ... and stops": every plan slows below 0.5 m/s by its last half second and at least
    half end below 0.15 m/s (the text check's stop); 2 prompts x seeds 1-8, 1 candidate (the
    plans end near 0.15 m/s: 4 of them cannot tell a half from a quarter)."""
    finals = []
    for prompt in ("a person walks forward and stops", "someone walks, then comes to a stop"):
        for seed in range(1, 9):
            r = planner.plan(MotionRequest(text=prompt, duration=6.0, num_candidates=1, seed=seed))
            assert r.ok, r.message
            m = text_checks.measure(_hml_joints(r))
            assert m.max_speed >= 0.5, (prompt, seed, m.max_speed)  # it walked first
            finals.append(m.final_speed)
    assert max(finals) < 0.5 and sum(f < 0.15 for f in finals) >= len(finals) / 2, finals


def test_a_wave_raises_the_hand_the_text_names(planner):
    """"waves their left / right hand": the named wrist above its shoulder, the other one down
    (the text check's wave) in at least 3 of 4 plans, and never the other hand alone; 1 candidate."""
    ok = []
    for behaviour, prompt in (("wave_left", "a person waves their left hand while standing"),
                              ("wave_right", "a person waves their right hand while standing")):
        for seed in (1, 2):
            r = planner.plan(MotionRequest(text=prompt, duration=6.0, num_candidates=1, seed=seed))
            assert r.ok, r.message
            v = text_checks.check(behaviour, _hml_joints(r))
            other = text_checks.MIRROR_OF[behaviour]
            assert not text_checks.check(other, _hml_joints(r)).ok, (prompt, seed, "the other hand")
            ok.append(v.ok)
    assert sum(ok) >= 3, ok


def _stray(path: np.ndarray, t: int) -> float:
    """How far frame ``t`` of ``path`` (T, 2) lies from the quadratic through the 7 frames before it."""
    idx = np.arange(t - 7, t)
    c = np.polyfit(idx, path[idx], 2)
    return float(np.linalg.norm(np.array([np.polyval(c[:, d], t) for d in range(2)]) - path[t]))


def test_a_text_only_path_ends_as_smoothly_as_it_runs(planner):
    """With no goal the end of the path is free: its last 3 frames stray from the path before them
    no more than twice as far as its other frames do (the sample's own last frames: up to 6x,
    3 of these 4 plans beyond 2x; 1 candidate)."""
    worst = []
    for text in ("a person walks forward and stops", "a person jogs in a circle"):
        for seed in (1, 2):
            res = planner.plan(MotionRequest(text=text, duration=6.0, num_candidates=1, seed=seed))
            assert res.ok, res.message
            xy = np.asarray(res.root, np.float64)[:, :2]
            interior = max(_stray(xy, t) for t in range(20, len(xy) - 10))
            end = max(_stray(xy, t) for t in range(len(xy) - 3, len(xy)))
            worst.append((end, interior))
    assert all(end <= 2.0 * interior for end, interior in worst), worst
