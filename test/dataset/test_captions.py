import numpy as np
import pytest

from gmd_ros.data import captions as cap


def test_three_distinct_captions_with_matching_words():
    rng = np.random.default_rng(0)
    c = cap.make_captions([("walk", {"speed": "slow"}), ("turn", {"side": 1.0, "angle": 1.5})], rng)
    assert len(c) == 3 and len(set(c)) == 3
    assert all("left" in t and "right" not in t for t in c)
    c = cap.make_captions([("run", {"speed": "run"})], rng)
    assert all(any(w in t for w in ("run", "sprint")) for t in c)


def test_humanml3d_line_roundtrip():
    line = cap.humanml3d_line("a person walks forward slowly")
    text, toks, s, e = line.split("#")
    assert text == "a person walks forward slowly" and s == "0.0" and e == "0.0"
    assert "walk/VERB" in toks and "person/NOUN" in toks
    assert cap.parse_humanml3d_line(line) == ("a person walks forward slowly", 0.0, 0.0)
    assert cap.parse_humanml3d_line("a man jumps#a/DET man/NOUN jump/VERB#1.5#3.0") == ("a man jumps", 1.5, 3.0)


def test_v3_captions_name_the_motions_side_and_hand_and_vary_more_than_v2():
    rng = np.random.default_rng(1)
    for side, word, other in ((1.0, "left", "right"), (-1.0, "right", "left")):
        for desc in ([("sidestep", {"side": side})], [("walk", {"speed": "normal"}), ("turn", {"side": side, "angle": 1.5})],
                     [("turn_place", {"side": side, "angle": 1.4})], [("arc", {"speed": "slow", "side": side})]):
            for c in cap.make_captions(desc, rng, 40, phrasing="v3"):
                assert word in c and other not in c, (desc, c)
    for st, hand in (("wave_l", "left"), ("wave_r", "right")):
        for c in cap.make_captions([("style", {"style": st, "speed": "none"})], rng, 40, phrasing="v3"):
            assert hand in c and ("right" if hand == "left" else "left") not in c, c
    stand = [("stand_shift", {})]
    v2 = {cap.make_caption(stand, rng, "v2") for _ in range(400)}
    v3 = {cap.make_caption(stand, rng, "v3") for _ in range(400)}
    assert len(v3) > 2 * len(v2)
    assert not any("walk" in c.split(" ", 2)[-1] and "without" not in c for c in v3), "a 'stand' caption that walks"
    with pytest.raises(ValueError, match="unknown caption phrasing 'v9'"):
        cap.make_caption(stand, rng, "v9")


def test_v3_before_they_drops_the_verbs_s():
    """'a person walks before they turn left': every v3 phrasing's first verb loses its -s cleanly."""
    from gmd_ros.data import phrasings
    for key, options in phrasings.EXTRA3.items():
        for o in options:
            verb = o.split(" ", 1)[0].rstrip(",")
            assert verb.endswith("s") and not verb.endswith(("ies", "ches", "shes", "sses")), (key, o)
