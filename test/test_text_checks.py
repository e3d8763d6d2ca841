"""The text-following checks (gmd_ros.text_checks).

Each check passes a procedural motion that does its behaviour and fails motions that do not (the
mirror image of a left/right behaviour, a walk for "stand", a walk that keeps going for "stop", a
quarter turn for "turn around", ...); asks_to_stand tells the captions of standing motions."""
import os
import sys

import numpy as np
from harness import procedural_motion

from gmd_ros import text_checks as tc
from gmd_ros.data import captions as cap
from gmd_ros.data import synth

ROOT = os.path.join(os.path.dirname(__file__), "..")
sys.path.insert(0, os.path.join(ROOT, "bench"))
import text_following as bench  # noqa: E402

S = synth.Segment


def test_sidestep_checks_take_the_side_the_motion_took_and_its_mirror_the_other():
    right = procedural_motion("sidestep", [S(4.0, 0.0, -0.5, 0.0)])
    v = tc.check("sidestep_right", right)
    assert v.ok and v.side == -1, v.why
    assert not tc.check("sidestep_left", right).ok
    left = synth.mirror_joints(right)
    assert tc.check("sidestep_left", left).ok and tc.check("sidestep_left", left).side == 1
    assert not tc.check("sidestep_right", left).ok
    walk = procedural_motion("walk", [S(4.0, 1.2, 0.0, 0.0)])
    assert tc.check("sidestep_left", walk).side == 0 and not tc.check("sidestep_left", walk).ok


def test_turn_checks_read_the_net_body_yaw():
    left90 = procedural_motion("walk_turn", [S(1.5, 1.2), S(np.pi / 2 / 1.2, 1.0, 0.0, 1.2), S(1.5, 1.2)])
    assert tc.check("turn_left", left90).ok and tc.check("turn_left", left90).side == 1
    assert not tc.check("turn_right", left90).ok
    assert not tc.check("turn_around", left90).ok
    right90 = synth.mirror_joints(left90)
    assert tc.check("turn_right", right90).ok and not tc.check("turn_left", right90).ok
    around = procedural_motion("turn_in_place", [S(0.5), S(np.pi / 1.6, 0.0, 0.0, -1.6), S(1.0)])
    assert tc.check("turn_around", around).ok, tc.check("turn_around", around).why
    assert -200 < tc.measure(around).net_yaw_deg < -160
    straight = procedural_motion("walk", [S(4.0, 1.2, 0.0, 0.0)])
    assert not tc.check("turn_left", straight).ok and not tc.check("turn_around", straight).ok
    assert abs(tc.measure(straight).net_yaw_deg) < 5  # the gait's pelvis twist is smoothed out


def test_stand_and_stop_checks():
    stand = procedural_motion("stand", [S(6.0)])
    v = tc.check("stand", stand)
    assert v.ok and tc.measure(stand).drift < 0.1, v.why
    creep = procedural_motion("walk", [S(6.0, 0.3, 0.0, 0.0)])  # 1.8 m in 6 s
    assert not tc.check("stand", creep).ok
    stop = procedural_motion("stop", [S(3.0, 1.3), S(2.0)])
    assert tc.check("stop", stop).ok and tc.measure(stop).final_speed < 0.15
    keeps_going = procedural_motion("walk", [S(5.0, 1.3)])
    assert not tc.check("stop", keeps_going).ok
    assert not tc.check("stop", stand).ok  # never moved
    go = procedural_motion("start", [S(1.5), S(3.5, 1.3)])
    assert tc.check("start", go).ok and not tc.check("start", keeps_going).ok
    stop_go = procedural_motion("stop_and_go", [S(2.0, 1.3), S(1.5), S(2.5, 1.3)])
    assert tc.check("stop_and_go", stop_go).ok
    assert not tc.check("stop_and_go", keeps_going).ok and not tc.check("stop_and_go", go).ok


def test_pace_direction_and_jump_checks():
    walk = procedural_motion("walk", [S(5.0, 1.2)])
    assert tc.check("walk", walk).ok
    assert not tc.check("run", walk).ok and not tc.check("walk_slow", procedural_motion("walk", [S(5.0, 1.9)])).ok
    run = procedural_motion("run", [S(5.0, 3.2)])
    assert tc.check("run", run).ok and not tc.check("walk", run).ok
    assert not tc.check("jump", run).ok  # a run's flight phase is no jump
    back = procedural_motion("walk_backward", [S(5.0, -0.8)])
    assert tc.check("backwards", back).ok and not tc.check("walk", back).ok
    assert not tc.check("backwards", walk).ok
    jump = procedural_motion("jump")
    assert tc.check("jump", jump).ok and not tc.check("jump", walk).ok


def test_curve_circle_and_weave_checks():
    circle = procedural_motion("circle", [S(8.0, 1.2, 0.0, 0.8)])
    assert tc.check("circle", circle).ok and tc.check("curve_left", circle).ok
    assert not tc.check("curve_right", circle).ok and tc.check("curve_right", synth.mirror_joints(circle)).ok
    zig = procedural_motion("zigzag", [S(1.0, 1.2), S(0.5, 1.0, 0, 2.0), S(1.0, 1.2), S(0.5, 1.0, 0, -4.0), S(1.0, 1.2),
                            S(0.5, 1.0, 0, 4.0), S(1.0, 1.2)])
    m = tc.measure(zig)
    assert m.reversals >= 2 and tc.check("zigzag", zig).ok and tc.check("s_curve", zig).ok
    assert not tc.check("circle", zig).ok
    walk = procedural_motion("walk", [S(5.0, 1.2)])
    assert not tc.check("zigzag", walk).ok and not tc.check("s_curve", walk).ok and not tc.check("circle", walk).ok


def test_count_reversals_hysteresis():
    t = np.linspace(0, 1, 200)
    assert tc.count_reversals(np.zeros(50), 0.3) == 0
    assert tc.count_reversals(np.sin(2 * np.pi * 2 * t), 0.3) == 4  # two peaks and two troughs, then back up
    assert tc.count_reversals(0.1 * np.sin(2 * np.pi * 2 * t), 0.3) == 0  # below the threshold


def test_arm_checks_name_the_raised_hand():
    wave_r = procedural_motion("walk_style", [S(4.0)], style="wave_r")
    v = tc.check("wave_right", wave_r)
    assert v.ok and v.side == -1, v.why
    assert not tc.check("wave_left", wave_r).ok
    wave_l = synth.mirror_joints(wave_r)
    assert tc.check("wave_left", wave_l).ok and not tc.check("wave_right", wave_l).ok
    up = procedural_motion("walk_style", [S(4.0)], style="arms_up")
    assert tc.check("arms_up", up).ok
    assert not tc.check("wave_left", up).ok and not tc.check("wave_right", up).ok  # both hands up
    assert tc.check("wave_left", up).side == 0
    plain = procedural_motion("stand", [S(4.0)])
    for b in ("wave_left", "wave_right", "arms_up", "hands_on_hips", "arms_out"):
        assert not tc.check(b, plain).ok, b
    assert tc.check("hands_on_hips", procedural_motion("walk_style", [S(4.0)], style="hands_hips")).ok
    assert tc.check("arms_out", procedural_motion("walk_style", [S(4.0)], style="arms_out")).ok


def test_the_training_motions_and_their_mirrors_pass_their_checks():
    rates = bench.data_pass_rates(150)
    covered = {b for b, _ in rates}
    assert {"stand", "walk", "sidestep_left", "sidestep_right", "turn_left", "turn_right", "stop",
            "wave_left", "wave_right"} <= covered
    for key, oks in rates.items():
        assert all(oks), (key, oks)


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
