"""A request whose text asks to stay in place but whose goal lies away: planned as any goal
request, and the result message says the text was overruled by the goal."""
import numpy as np
import pytest

from gmd_ros import text_checks as tc
from gmd_ros.data import captions as cap
from gmd_ros.data import synth
from gmd_ros.planner import Planner, PlannerSettings, text_overruled_note
from gmd_ros.types import Keyframe, MotionRequest, Pose2D, Status
from tiny_models import tiny_motion_model, tiny_trajectory_model


def test_asks_to_stand_tells_the_data_captions_of_standing_motions():
    """Every caption of a "stand" motion asks to stand; no caption of a travelling or turning
    motion does; the style motions it says stand in place do stay within the stand drift."""
    rng = np.random.default_rng(0)
    seen = {True: 0, False: 0}
    for i in range(400):
        prog = synth.make_program(synth.motion_seed(0, i))
        caps = [c for ph in ("v1", "v2") for c in cap.make_captions(prog.desc, rng, 3, ph)]
        says = [tc.asks_to_stand(c) for c in caps]
        if prog.action == "stand":
            assert all(says), [c for c, s in zip(caps, says) if not s]
        elif prog.action != "walk_style":
            assert not any(says), [c for c, s in zip(caps, says) if s]
        elif any(says):
            joints, _, _ = synth.generate_motion(0, i)
            assert tc.measure(joints).drift <= tc.STAND_DRIFT, [c for c, s in zip(caps, says) if s]
        seen[any(says)] += 1
    assert seen[True] > 10 and seen[False] > 100
    for text in ("someone stays in place without moving", "the man is standing there, not going anywhere",
                 "a person remains standing in one spot"):
        assert tc.asks_to_stand(text), text
    for text in ("a person stands still and then walks forward", "someone turns around where they stand",
                 "a person pirouettes in place once", "a person walks a few steps and comes to a halt"):
        assert not tc.asks_to_stand(text), text


@pytest.fixture(scope="module")
def planner():
    return Planner(tiny_trajectory_model(), tiny_motion_model(),
                   PlannerSettings().updated({"stage1.steps": 4, "stage2.steps": 3, "selection.goal_tolerance": 50.0}))


def test_a_far_goal_overrules_a_stand_text_and_the_message_says_so(planner):
    far = MotionRequest(text="a person stands still", start=Pose2D(1.0, -1.0, 0.4), goal=Pose2D(6.0, -1.0, 0.0),
                        duration=4.0, num_candidates=2, seed=5)
    r = planner.plan(far)
    assert r.status == Status.OK, r.message
    assert "the text asks to stay in place, overruled by the goal 5.00 m away" in r.message
    assert r.message.startswith("planned ")  # the plan's own message, then the note
    # planned as any goal request: the selection held it to the goal
    assert r.costs["goal_error"] <= planner.settings.selection.goal_tolerance
    walk = planner.plan(MotionRequest(text="a person walks forward", start=far.start, goal=far.goal,
                                      duration=4.0, num_candidates=2, seed=5))
    assert walk.ok and "overruled" not in walk.message
    near = planner.plan(MotionRequest(text="a person stands still", start=far.start, goal=Pose2D(1.2, -1.1, 0.0),
                                      duration=4.0, num_candidates=2, seed=5))
    assert near.ok and "overruled" not in near.message
    text_only = planner.plan(MotionRequest(text="a person stands still", duration=4.0, num_candidates=2, seed=5))
    assert text_only.ok and "overruled" not in text_only.message


def test_the_note_names_the_farthest_target():
    req = MotionRequest(text="someone stays in place without moving", start=Pose2D(0.0, 0.0, 0.0),
                        keyframes=(Keyframe(1.0, 0.1, 0.0), Keyframe(3.0, 2.0, 0.0)), duration=4.0)
    assert text_overruled_note(req) == "; the text asks to stay in place, overruled by keyframe 1 2.00 m away (the plan goes there)"
    assert text_overruled_note(MotionRequest(text="someone stays in place without moving",
                                             goal=Pose2D(0.2, 0.1, 0.0))) == ""
    assert text_overruled_note(MotionRequest(text="a person jogs forward", goal=Pose2D(5.0, 0.0, 0.0))) == ""
