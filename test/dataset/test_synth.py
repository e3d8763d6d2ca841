"""Procedural motion generator: determinism, physical validity, captions that match the motion."""
import json
import os

import numpy as np
import pytest

from gmd_ros.data import synth
from gmd_ros.motion import metrics
from gmd_ros.motion import representation as rep

ACTIONS = list(synth.ACTION_WEIGHTS)


@pytest.fixture(scope="module")
def samples():
    return {a: [synth.generate_motion(3, i, action=a) for i in range(3)] for a in ACTIONS}


def test_same_seed_same_motion_different_seed_differs():
    j1, t1, m1 = synth.generate_motion(0, 17)
    j2, t2, m2 = synth.generate_motion(0, 17)
    assert np.array_equal(j1, j2) and t1 == t2 and m1 == m2
    j3, _, _ = synth.generate_motion(1, 17)
    assert j3.shape != j1.shape or not np.allclose(j1, j3)


def test_shapes_lengths_and_canonical_start(samples):
    for a, lst in samples.items():
        for j, texts, meta in lst:
            assert j.ndim == 3 and j.shape[1:] == (22, 3) and j.dtype == np.float32
            assert 2 * synth.FPS <= len(j) <= 10 * synth.FPS + 1, (a, len(j))
            assert np.all(np.isfinite(j))
            assert np.allclose(j[0, 0, [0, 2]], 0.0, atol=1e-5), a
            fwd = rep.facing_directions(j[:1])[0]
            assert fwd[1] > 0.999, (a, fwd)  # facing +z
            assert abs(j[..., 1].min()) < 1e-5  # floor at y = 0


def test_bone_lengths_constant_and_match_skeleton(samples):
    ref = np.linalg.norm(synth.rest_offsets()[1:], axis=-1)
    for a, lst in samples.items():
        for j, _, _ in lst:
            bl = synth.bone_lengths(j)
            assert np.abs(bl - ref).max() < 1e-3, a


def test_feet_do_not_skate_and_nothing_below_floor(samples):
    ratios = []
    for a, lst in samples.items():
        for j, _, _ in lst:
            assert j[..., 1].min() > -0.02
            r = metrics.foot_skating_ratio(j)
            assert r <= 0.1, (a, r)
            ratios.append(r)
    assert np.mean(ratios) <= 0.02


def test_planted_toe_is_exactly_still():
    j, _, _ = synth.generate_motion(0, 2, action="walk")
    toe = j[:, 10]
    still = np.linalg.norm(np.diff(toe, axis=0), axis=-1) < 1e-6
    assert still.mean() > 0.3  # the left toe is planted for a good part of a walk


def test_speeds_follow_the_action():
    sp = {a: np.mean([synth.generate_motion(5, i, action=a)[2]["mean_speed"] for i in range(4)])
          for a in ("stand", "walk", "jog", "run", "turn_in_place")}
    assert sp["stand"] < 0.15 and sp["turn_in_place"] < 0.25
    assert 0.5 < sp["walk"] < 2.1
    assert sp["run"] > sp["jog"] > sp["walk"]
    assert sp["run"] > 2.6


def test_direction_words_match_motion():
    for i in range(12):
        j, texts, meta = synth.generate_motion(7, i, action="walk_backward")
        root = j[:, 0, [0, 2]]
        assert root[-1, 1] < -0.5  # moved backwards (-z)
        assert all("backward" in t or "reverse" in t for t in texts)
    for i in range(12):
        j, texts, meta = synth.generate_motion(7, i, action="walk_turn")
        left = meta["turn_deg"] > 0
        for t in texts:
            assert ("left" in t) == left and ("right" in t) == (not left), (t, meta["turn_deg"])
    for i in range(6):
        _, texts, _ = synth.generate_motion(7, i, action="walk")
        assert not any("backward" in t or "run" in t for t in texts)


def test_end_points_cover_all_directions():
    ends = np.array([[m["end_x"], m["end_z"]] for m in
                     (synth.generate_motion(11, i, action="goto")[2] for i in range(60))])
    ang = np.arctan2(ends[:, 0], ends[:, 1])
    hist, _ = np.histogram(ang, bins=4, range=(-np.pi, np.pi))
    assert np.all(hist > 0), hist
    assert np.linalg.norm(ends, axis=1).max() < 12.0


# ------------------------------------------------------------------------------ pinned output
# test/data/synth_golden.npz holds motions generated at commit 4ccd1dc (before the generator was
# split into sections): every 4th frame of the joints, the captions and the metadata of jumps,
# goto, zigzag, turning in place, running, a random action and each upper-body style.  The data
# set's content is part of the trained models' provenance, so a refactor must reproduce it.
# Regenerate only when the data is meant to change: python test/dataset/test_synth.py --write-golden
GOLDEN = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "synth_golden.npz")


def _golden_cases():
    cases = [(3, 0, "jump"), (11, 1, "goto"), (7, 10, "zigzag"), (13, 0, "turn_in_place"), (7, 3, "run"), (0, 5, None)]
    cases += [(5, i, "walk_style") for i in (0, 1, 2, 3, 9)]  # wave_l, wave_r, hands_hips, arms_up, arms_out
    return cases


def write_golden(path=GOLDEN):
    arr, meta = {}, []
    for n, (seed, idx, a) in enumerate(_golden_cases()):
        j, t, m = synth.generate_motion(seed, idx, action=a)
        arr[f"joints{n}"] = j[::4]
        meta.append({"seed": seed, "index": idx, "action": a, "texts": t, "meta": m})
    arr["cases"] = np.array(json.dumps(meta))
    np.savez_compressed(path, **arr)


def test_generated_motions_match_the_pinned_ones():
    g = np.load(GOLDEN)
    cases = json.loads(str(g["cases"]))
    assert [(c["seed"], c["index"], c["action"]) for c in cases] == [tuple(c) for c in _golden_cases()]
    assert {c["meta"]["style"] for c in cases} >= {"wave_l", "wave_r", "hands_hips", "arms_up", "arms_out"}
    for n, c in enumerate(cases):
        j, texts, meta = synth.generate_motion(c["seed"], c["index"], action=c["action"])
        ref = g[f"joints{n}"]
        assert j[::4].shape == ref.shape, c
        # float32 output: 1e-6 m allows one rounding step of the largest coordinates (< 10 m)
        assert np.abs(j[::4] - ref).max() <= 1e-6, (c, float(np.abs(j[::4] - ref).max()))
        assert texts == c["texts"] and meta == c["meta"], c


def test_unknown_action_and_missing_body_params_are_errors():
    with pytest.raises(ValueError, match="unknown action 'fly'"):
        synth.make_program(np.random.default_rng(0), "fly")
    prog = synth.make_program(np.random.default_rng(0), "walk")
    prog.params = None
    with pytest.raises(ValueError, match="body params"):
        synth.synthesize(prog, np.random.default_rng(0))


def test_mirror_joints_swaps_sides_and_is_an_involution():
    from harness import procedural_motion  # here: this file also runs as a script (--write-golden)

    from gmd_ros import text_checks as tc

    S = synth.Segment
    j = procedural_motion("walk_style", [S(2.0, 1.0)], style="wave_l")
    m = synth.mirror_joints(j)
    assert np.allclose(synth.mirror_joints(m), j)
    assert np.allclose(m[:, 20, 0], -j[:, 21, 0]) and np.allclose(m[:, 20, 1], j[:, 21, 1])
    child_of_mirror = synth.MIRROR_JOINTS[1:] - 1  # bone k (child k + 1) <-> its mirror bone
    assert np.allclose(synth.bone_lengths(m), synth.bone_lengths(j)[:, child_of_mirror], atol=1e-5)
    # the mirror of a left sidestep steps right
    assert tc.check("sidestep_right", synth.mirror_joints(procedural_motion("sidestep", [S(4.0, 0.0, 0.5, 0.0)]))).ok


def test_recaption_gives_a_sets_motions_new_captions_from_their_programs(tmp_path):
    from gmd_ros.data import captions as cap
    src, out = str(tmp_path / "src"), str(tmp_path / "v3")
    synth.write_dataset(src, 4, seed=0, workers=1, progress=False, mirror=True)
    assert synth.recaption(src, out, seed=0, phrasing="v3") == 8
    for f in ("train.txt", "val.txt", "test.txt", "Mean.npy", "meta.csv"):
        assert open(os.path.join(out, f), "rb").read() == open(os.path.join(src, f), "rb").read()
    first = sorted(os.listdir(os.path.join(src, "new_joints")))[0]
    assert np.array_equal(np.load(os.path.join(out, "new_joints", first)), np.load(os.path.join(src, "new_joints", first)))

    def texts(root, name):
        return [cap.parse_humanml3d_line(x)[0] for x in open(os.path.join(root, "texts", name + ".txt"))]
    for i in range(4):
        name = f"{i:06d}"
        mine = texts(out, name)
        rng = np.random.default_rng(np.random.SeedSequence([0, i, 23]))
        assert mine == cap.make_captions(synth.make_program(synth.motion_seed(0, i)).desc, rng, 3, "v3")
        assert texts(out, "M" + name) == [cap.mirror_caption(t) for t in mine]
    with pytest.raises(ValueError, match="must differ"):
        synth.recaption(src, src)


if __name__ == "__main__":
    import sys
    if sys.argv[1:] == ["--write-golden"]:
        write_golden()
        print("wrote", GOLDEN)
