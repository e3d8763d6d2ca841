"""The benchmark's prompt files (bench/text_following/) against the text checks' behaviours
(gmd_ros.text_checks.BEHAVIOURS) and the caption templates: every behaviour has prompts, the
data-phrasing prompts are captions the v1 templates make, the held-out paraphrases are none (of v1, v2 or v3)."""
import os
import sys

import numpy as np

from gmd_ros import text_checks as tc
from gmd_ros.data import captions as cap
from gmd_ros.data import synth

ROOT = os.path.join(os.path.dirname(__file__), "..")
sys.path.insert(0, os.path.join(ROOT, "bench"))
import text_following as bench  # noqa: E402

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
        rng, missing = np.random.default_rng(0), set(prompts)
        for _ in range(200000 if b == "stop_and_go" else 6000):  # 3 clauses: rarer; stops once all are made
            missing -= {cap.make_caption(d, rng, "v1") for d in DESCRIPTORS[b]}
            if not missing:
                break
        assert not missing, (b, missing)


def test_held_out_paraphrases_are_no_caption_of_either_template_set():
    para = {p for _, p in bench.read_prompts(bench.PARAPHRASES)}
    for phrasing in ("v1", "v2", "v3"):
        made = set()
        for descs in DESCRIPTORS.values():
            made |= _template_captions(descs, 1500, phrasing, seed=1)
        leaked = para & made  # only the leaked prompts in a failure's message
        assert not leaked, (phrasing, sorted(leaked))
    rng = np.random.default_rng(3)
    for i in range(300):  # and of the data set's own motions
        prog = synth.make_program(synth.motion_seed(0, i))
        for phrasing in ("v1", "v2", "v3"):
            caps = cap.make_captions(prog.desc, rng, 3, phrasing)
            leaked = para & (set(caps) | {cap.mirror_caption(c) for c in caps})
            assert not leaked, (phrasing, sorted(leaked))
