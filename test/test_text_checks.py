"""The text-following checks (gmd_ros.text_checks) and the benchmark's prompt files.

Each check passes a procedural motion that does its behaviour and fails motions that do not (the
mirror image of a left/right behaviour, a walk for "stand", a walk that keeps going for "stop", a
quarter turn for "turn around", ...)."""
import os
import sys

import numpy as np
import pytest

from gmd_ros import text_checks as tc
from gmd_ros.data import captions as cap
from gmd_ros.data import synth

ROOT = os.path.join(os.path.dirname(__file__), "..")
sys.path.insert(0, os.path.join(ROOT, "bench"))
import text_following as bench  # noqa: E402


def motion(action, segments=None, side=None, style=None, seed=0):
    """A procedural motion of ``action`` (its program's segments replaced by ``segments``)."""
    rng = synth.motion_seed(99, seed)
    prog = synth.make_program(rng, action)
    if segments is not None:
        prog.segments = segments
    if style is not None:
        prog.style = style
    j, _ = synth.synthesize(prog, rng)
    return synth.canonicalize(j)


S = synth.Segment


def test_sidestep_checks_take_the_side_the_motion_took_and_its_mirror_the_other():
    right = motion("sidestep", [S(4.0, 0.0, -0.5, 0.0)])
    v = tc.check("sidestep_right", right)
    assert v.ok and v.side == -1, v.why
    assert not tc.check("sidestep_left", right).ok
    left = synth.mirror_joints(right)
    assert tc.check("sidestep_left", left).ok and tc.check("sidestep_left", left).side == 1
    assert not tc.check("sidestep_right", left).ok
    walk = motion("walk", [S(4.0, 1.2, 0.0, 0.0)])
    assert tc.check("sidestep_left", walk).side == 0 and not tc.check("sidestep_left", walk).ok


def test_turn_checks_read_the_net_body_yaw():
    left90 = motion("walk_turn", [S(1.5, 1.2), S(np.pi / 2 / 1.2, 1.0, 0.0, 1.2), S(1.5, 1.2)])
    assert tc.check("turn_left", left90).ok and tc.check("turn_left", left90).side == 1
    assert not tc.check("turn_right", left90).ok
    assert not tc.check("turn_around", left90).ok
    right90 = synth.mirror_joints(left90)
    assert tc.check("turn_right", right90).ok and not tc.check("turn_left", right90).ok
    around = motion("turn_in_place", [S(0.5), S(np.pi / 1.6, 0.0, 0.0, -1.6), S(1.0)])
    assert tc.check("turn_around", around).ok, tc.check("turn_around", around).why
    assert -200 < tc.measure(around).net_yaw_deg < -160
    straight = motion("walk", [S(4.0, 1.2, 0.0, 0.0)])
    assert not tc.check("turn_left", straight).ok and not tc.check("turn_around", straight).ok
    assert abs(tc.measure(straight).net_yaw_deg) < 5  # the gait's pelvis twist is smoothed out


def test_stand_and_stop_checks():
    stand = motion("stand", [S(6.0)])
    v = tc.check("stand", stand)
    assert v.ok and tc.measure(stand).drift < 0.1, v.why
    creep = motion("walk", [S(6.0, 0.3, 0.0, 0.0)])  # 1.8 m in 6 s
    assert not tc.check("stand", creep).ok
    stop = motion("stop", [S(3.0, 1.3), S(2.0)])
    assert tc.check("stop", stop).ok and tc.measure(stop).final_speed < 0.15
    keeps_going = motion("walk", [S(5.0, 1.3)])
    assert not tc.check("stop", keeps_going).ok
    assert not tc.check("stop", stand).ok  # never moved
    go = motion("start", [S(1.5), S(3.5, 1.3)])
    assert tc.check("start", go).ok and not tc.check("start", keeps_going).ok
    stop_go = motion("stop_and_go", [S(2.0, 1.3), S(1.5), S(2.5, 1.3)])
    assert tc.check("stop_and_go", stop_go).ok
    assert not tc.check("stop_and_go", keeps_going).ok and not tc.check("stop_and_go", go).ok


def test_pace_direction_and_jump_checks():
    walk = motion("walk", [S(5.0, 1.2)])
    assert tc.check("walk", walk).ok
    assert not tc.check("run", walk).ok and not tc.check("walk_slow", motion("walk", [S(5.0, 1.9)])).ok
    run = motion("run", [S(5.0, 3.2)])
    assert tc.check("run", run).ok and not tc.check("walk", run).ok
    assert not tc.check("jump", run).ok  # a run's flight phase is no jump
    back = motion("walk_backward", [S(5.0, -0.8)])
    assert tc.check("backwards", back).ok and not tc.check("walk", back).ok
    assert not tc.check("backwards", walk).ok
    jump = motion("jump")
    assert tc.check("jump", jump).ok and not tc.check("jump", walk).ok


def test_curve_circle_and_weave_checks():
    circle = motion("circle", [S(8.0, 1.2, 0.0, 0.8)])
    assert tc.check("circle", circle).ok and tc.check("curve_left", circle).ok
    assert not tc.check("curve_right", circle).ok and tc.check("curve_right", synth.mirror_joints(circle)).ok
    zig = motion("zigzag", [S(1.0, 1.2), S(0.5, 1.0, 0, 2.0), S(1.0, 1.2), S(0.5, 1.0, 0, -4.0), S(1.0, 1.2),
                            S(0.5, 1.0, 0, 4.0), S(1.0, 1.2)])
    m = tc.measure(zig)
    assert m.reversals >= 2 and tc.check("zigzag", zig).ok and tc.check("s_curve", zig).ok
    assert not tc.check("circle", zig).ok
    walk = motion("walk", [S(5.0, 1.2)])
    assert not tc.check("zigzag", walk).ok and not tc.check("s_curve", walk).ok and not tc.check("circle", walk).ok


def test_count_reversals_hysteresis():
    t = np.linspace(0, 1, 200)
    assert tc.count_reversals(np.zeros(50), 0.3) == 0
    assert tc.count_reversals(np.sin(2 * np.pi * 2 * t), 0.3) == 4  # two peaks and two troughs, then back up
    assert tc.count_reversals(0.1 * np.sin(2 * np.pi * 2 * t), 0.3) == 0  # below the threshold


def test_arm_checks_name_the_raised_hand():
    wave_r = motion("walk_style", [S(4.0)], style="wave_r")
    v = tc.check("wave_right", wave_r)
    assert v.ok and v.side == -1, v.why
    assert not tc.check("wave_left", wave_r).ok
    wave_l = synth.mirror_joints(wave_r)
    assert tc.check("wave_left", wave_l).ok and not tc.check("wave_right", wave_l).ok
    up = motion("walk_style", [S(4.0)], style="arms_up")
    assert tc.check("arms_up", up).ok
    assert not tc.check("wave_left", up).ok and not tc.check("wave_right", up).ok  # both hands up
    assert tc.check("wave_left", up).side == 0
    plain = motion("stand", [S(4.0)])
    for b in ("wave_left", "wave_right", "arms_up", "hands_on_hips", "arms_out"):
        assert not tc.check(b, plain).ok, b
    assert tc.check("hands_on_hips", motion("walk_style", [S(4.0)], style="hands_hips")).ok
    assert tc.check("arms_out", motion("walk_style", [S(4.0)], style="arms_out")).ok


def test_the_training_motions_and_their_mirrors_pass_their_checks():
    rates = bench.data_pass_rates(150)
    covered = {b for b, _ in rates}
    assert {"stand", "walk", "sidestep_left", "sidestep_right", "turn_left", "turn_right", "stop",
            "wave_left", "wave_right"} <= covered
    for key, oks in rates.items():
        assert all(oks), (key, oks)


def test_mirror_joints_swaps_sides_and_is_an_involution():
    j = motion("walk_style", [S(2.0, 1.0)], style="wave_l")
    m = synth.mirror_joints(j)
    assert np.allclose(synth.mirror_joints(m), j)
    assert np.allclose(m[:, 20, 0], -j[:, 21, 0]) and np.allclose(m[:, 20, 1], j[:, 21, 1])
    child_of_mirror = synth.MIRROR_JOINTS[1:] - 1  # bone k (child k + 1) <-> its mirror bone
    assert np.allclose(synth.bone_lengths(m), synth.bone_lengths(j)[:, child_of_mirror], atol=1e-5)
    # the mirror of a left sidestep steps right
    assert tc.check("sidestep_right", synth.mirror_joints(motion("sidestep", [S(4.0, 0.0, 0.5, 0.0)]))).ok


# ------------------------------------------------------------------------------ prompt files
DESCRIPTORS = {
    "stand": [[("stand_shift", {})]],
    "walk_slow": [[("walk", {"speed": "slow"})]], "walk": [[("walk", {"speed": "normal"})]],
    "walk_fast": [[("walk", {"speed": "fast"})]], "jog": [[("jog", {"speed": "jog"})]],
    "run": [[("run", {"speed": "run"})]],
    "backwards": [[("backward", {"speed": "slow"})], [("backward", {"speed": "normal"})]],
    "sidestep_left": [[("sidestep", {"side": 1.0})]], "sidestep_right": [[("sidestep", {"side": -1.0})]],
    "turn_left": [[("walk", {"speed": "normal"}), ("turn", {"side": 1.0, "angle": 1.4})],
                  [("turn_place", {"side": 1.0, "angle": 1.4})]],
    "turn_right": [[("walk", {"speed": "normal"}), ("turn", {"side": -1.0, "angle": 1.4})],
                   [("turn_place", {"side": -1.0, "angle": 1.4})]],
    "turn_around": [[("turn_place", {"side": s, "angle": 3.1})] for s in (1.0, -1.0)]
    + [[("walk", {"speed": "normal"}), ("turn", {"side": s, "angle": 3.1})] for s in (1.0, -1.0)],
    "spin": [[("turn_place", {"side": s, "angle": 6.28})] for s in (1.0, -1.0)],
    "curve_left": [[("arc", {"speed": "normal", "side": 1.0})]],
    "curve_right": [[("arc", {"speed": "normal", "side": -1.0})]],
    "circle": [[("circle", {"speed": "normal", "side": s})] for s in (1.0, -1.0)],
    "s_curve": [[("s_curve", {"speed": "normal", "side": s})] for s in (1.0, -1.0)],
    "zigzag": [[("zigzag", {"speed": "normal"})]],
    "start": [[("stand", {}), ("walk", {"speed": "normal"})], [("stand", {}), ("jog", {"speed": "jog"})]],
    "stop": [[("walk", {"speed": "normal"}), ("stop", {})]],
    "stop_and_go": [[("walk", {"speed": "normal"}), ("stop", {}), ("walk_again", {})]],
    "jump": [[("jump", {"dist": 0.8})], [("jump", {"dist": 1.1})]],
}
for _b, _st in (("wave_left", "wave_l"), ("wave_right", "wave_r"), ("arms_up", "arms_up"),
                ("hands_on_hips", "hands_hips"), ("arms_out", "arms_out")):
    DESCRIPTORS[_b] = [[("style", {"style": _st, "speed": sp})] for sp in ("none", "normal")]


def _template_captions(descs, n, phrasing, seed=0):
    rng = np.random.default_rng(seed)
    return {cap.make_caption(d, rng, phrasing) for d in descs for _ in range(n)}


def test_every_behaviour_has_prompts_in_both_files():
    for path in (bench.DATA_PHRASING, bench.PARAPHRASES):
        got = {b for b, _ in bench.read_prompts(path)}
        assert got == set(tc.BEHAVIOURS), (path, set(tc.BEHAVIOURS) - got)
    assert set(DESCRIPTORS) == set(tc.BEHAVIOURS)


def test_data_phrasing_prompts_are_captions_the_v1_templates_make():
    by = {}
    for b, p in bench.read_prompts(bench.DATA_PHRASING):
        by.setdefault(b, []).append(p)
    for b, prompts in by.items():
        made = _template_captions(DESCRIPTORS[b], 200000 if b == "stop_and_go" else 6000, "v1")  # 3 clauses: rarer
        missing = [p for p in prompts if p not in made]
        assert not missing, (b, missing)


def test_held_out_paraphrases_are_no_caption_of_either_template_set():
    para = {p for _, p in bench.read_prompts(bench.PARAPHRASES)}
    for phrasing in ("v1", "v2"):
        made = set()
        for descs in DESCRIPTORS.values():
            made |= _template_captions(descs, 1500, phrasing, seed=1)
        assert not (para & made), (phrasing, para & made)
    rng = np.random.default_rng(3)
    for i in range(300):  # and of the data set's own motions
        prog = synth.make_program(synth.motion_seed(0, i))
        for phrasing in ("v1", "v2"):
            caps = cap.make_captions(prog.desc, rng, 3, phrasing)
            assert not (para & set(caps)) and not (para & {cap.mirror_caption(c) for c in caps})


def test_side_features_name_the_sides_and_scale_with_the_encoder_name():
    from gmd_ros.models.text import SIDE_DIM, get_text_encoder, side_features, text_dim
    assert side_features("a person sidesteps to the left").tolist() == [1.0, 0.0, 1.0]
    assert side_features("someone walks in a curve to the right").tolist() == [0.0, 1.0, -1.0]
    assert side_features("a person curves right and then left").tolist() == [1.0, 1.0, -1.0]
    assert side_features("a person walks forward").tolist() == [0.0, 0.0, 0.0]
    one, ten = get_text_encoder("hashing-16+sides"), get_text_encoder("hashing-16+sides10")
    assert one.dim == ten.dim == text_dim("hashing-16+sides10") == 16 + SIDE_DIM
    a, b = one.encode(["a person turns right"]), ten.encode(["a person turns right"])
    assert a[0, :16].tolist() == b[0, :16].tolist()  # the sentence part is the base encoder's
    assert b[0, 16:].tolist() == [0.0, 10.0, -10.0] and a[0, 16:].tolist() == [0.0, 1.0, -1.0]
