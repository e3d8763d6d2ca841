import numpy as np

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
