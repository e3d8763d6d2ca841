"""gmd_ros.evaluate plumbing: keyframe cases, metric aggregation, steering stats, maps, exports, and
known answers for the collision and reach counting (``evaluate_pairs``) and the default map that
resolves from an installed package.

Tiny random models (test/tiny_models.py) and a 3-motion procedural data folder; the numbers are
not quality measures, only the plumbing is checked (plus exact values on hand-made rows and the
direction convention on real procedural walks).
"""
import csv
import math
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
from harness import TOP
from tiny_models import tiny_motion_model, tiny_trajectory_model

from gmd_ros import evaluate as ev
from gmd_ros.planner import Planner, PlannerSettings
from gmd_ros.types import MotionResult, Pose2D, Status

FAST = {"stage1.steps": 3, "stage2.steps": 2}
ACTIONS = ["walk", "walk_backward", "stand"]


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    """HumanML3D layout with 3 procedural motions, all in test.txt (and train.txt), meta.csv."""
    from gmd_ros.data import captions as cap
    from gmd_ros.data.synth import _features, generate_motion
    from gmd_ros.motion.representation import compute_mean_std

    root = tmp_path_factory.mktemp("evaldata")
    (root / "new_joint_vecs").mkdir()
    (root / "texts").mkdir()
    feats, metas = [], []
    for i, a in enumerate(ACTIONS):
        j, texts, meta = generate_motion(0, i, action=a)
        f = _features(j)
        name = f"{i:06d}"
        np.save(root / "new_joint_vecs" / f"{name}.npy", f)
        (root / "texts" / f"{name}.txt").write_text("".join(cap.humanml3d_line(t) + "\n" for t in texts))
        feats.append(f)
        metas.append(dict(meta, name=name, split="test"))
    mean, std = compute_mean_std(feats)
    np.save(root / "Mean.npy", np.asarray(mean, np.float32))
    np.save(root / "Std.npy", np.asarray(std, np.float32))
    (root / "variant.txt").write_text("absolute\n")
    names = "\n".join(m["name"] for m in metas) + "\n"
    (root / "test.txt").write_text(names)
    (root / "train.txt").write_text(names)
    with open(root / "meta.csv", "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=["name", "split", "action", "mean_speed"])
        w.writeheader()
        for m in metas:
            w.writerow({k: m[k] for k in w.fieldnames})
    return root


@pytest.fixture(scope="module")
def planner():
    return Planner(tiny_trajectory_model(), tiny_motion_model(), PlannerSettings().updated(FAST))


def test_keyframe_cases_follow_the_ground_truth(data):
    from gmd_ros.data.humanml3d import read_texts

    cases = ev.make_keyframe_cases(str(data), "test", num=3, seed=0)
    assert sorted(c.action for c in cases) == sorted(ACTIONS)
    for c in cases:
        f = np.load(data / "new_joint_vecs" / f"{c.name}.npy")
        L = min(len(f), ev.HORIZON)
        assert len(c.frames) == 5 and len(set(c.frames.tolist())) == 5
        assert np.all(np.diff(c.frames) > 0) and c.frames.min() >= 1 and c.frames.max() < L
        # canonical data: the start is the map origin facing +x; ROS (x, y) = hml (z, x)
        assert c.start.x == pytest.approx(0, abs=1e-6) and c.start.y == pytest.approx(0, abs=1e-6)
        assert c.start.yaw == pytest.approx(0, abs=0.05)
        assert np.allclose(c.targets, f[c.frames][:, [2, 1]], atol=1e-5)
        assert c.text in [t for t, _, _ in read_texts(str(data / "texts" / f"{c.name}.txt"))]
        req = c.request(seed=3)
        assert req.num_frames == 120 and [k.frame() for k in req.keyframes] == c.frames.tolist()
    # deterministic
    again = ev.make_keyframe_cases(str(data), "test", num=3, seed=0)
    assert [c.frames.tolist() for c in again] == [c.frames.tolist() for c in cases]


def test_summary_matches_hand_computed_values():
    rows = [
        dict(planned=True, retimed=False, status="OK", seconds=1.0, foot_skating=0.1,
             distances=np.array([0.1, 0.1, 0.1, 0.1, 0.1])),
        dict(planned=True, retimed=True, status="OK", seconds=1.0, foot_skating=0.3,
             distances=np.array([0.0, 0.3, 0.0, 0.0, 0.6])),
        dict(planned=False, retimed=False, status="INVALID_REQUEST", seconds=0.0),
    ]
    s = ev.summarize_keyframes(rows)
    assert (s["samples"], s["planned"], s["rejected"], s["retimed"], s["ok"]) == (3, 2, 1, 1, 2)
    assert s["traj_err_20"] == pytest.approx(2 / 3)      # sample 2 and the rejected one
    assert s["traj_err_50"] == pytest.approx(2 / 3)
    assert s["loc_err_20"] == pytest.approx((2 + 5) / 15)
    assert s["loc_err_50"] == pytest.approx((1 + 5) / 15)
    assert s["avg_err"] == pytest.approx((0.5 + 0.9) / 10)
    assert s["foot_skating"] == pytest.approx(0.2)
    none = ev.summarize_keyframes(rows[2:])  # only a rejected request
    assert none["traj_err_50"] == 1.0 and none["loc_err_20"] == 1.0 and math.isnan(none["avg_err"])
    good = dict(s, foot_skating=0.01, foot_skating_raw=0.02, avg_err=0.01, loc_err_50=0.0)
    g = dict((n, ok) for n, _, ok in ev.gates(good, None, None))
    assert all(g.values()) and len(g) == 4
    g = dict((n, ok) for n, _, ok in ev.gates(good, None, None, kf_sampled=dict(avg_err=0.08, loc_err_50=0.0)))
    assert len(g) == 6 and [k for k, ok in g.items() if not ok] == ["Avg. err <= 0.05 m, sampler alone (keyframe_snap off)"]


def test_direction_stats_on_procedural_walks(data):
    """Forward walking moves along the heading, backward walking against it (the convention)."""
    meta = {r["name"]: r for r in csv.DictReader(open(data / "meta.csv"))}
    by_action = {m["action"]: n for n, m in meta.items()}
    fw = ev.motion_direction_stats(np.load(data / "new_joint_vecs" / f"{by_action['walk']}.npy"))
    bw = ev.motion_direction_stats(np.load(data / "new_joint_vecs" / f"{by_action['walk_backward']}.npy"))
    st = ev.motion_direction_stats(np.load(data / "new_joint_vecs" / f"{by_action['stand']}.npy"))
    assert fw["mean_speed"] == pytest.approx(float(meta[by_action["walk"]]["mean_speed"]), rel=0.05)
    assert fw["against_share"] < 0.05 and fw["forward_speed"] > 0.5
    assert fw["smoothed_speed"] == pytest.approx(fw["mean_speed"], rel=0.05)  # clean data: no jitter
    assert bw["against_share"] > 0.95 and bw["forward_speed"] < -0.3
    assert st["mean_speed"] < 0.2 and st["moving_share"] < 0.2


def test_keyframe_task_and_diversity_with_tiny_models(data, planner):
    cases = ev.make_keyframe_cases(str(data), "test", num=2, seed=1)
    rows = ev.run_keyframe_task(planner, cases, seed=0)
    assert len(rows) == 2
    for r in rows:
        if r["planned"]:
            assert r["xy"].shape == (120, 2) and r["distances"].shape == (5,)
            assert 0.0 <= r["foot_skating"] <= 1.0 and 0.0 <= r["foot_skating_raw"] <= 1.0
    s = ev.summarize_keyframes(rows)
    assert s["samples"] == 2 and 0 <= s["loc_err_50"] <= 1 and 0 <= s["traj_err_20"] <= 1
    d = ev.keyframe_diversity(planner, cases[:1], rows[:1], repeats=1, seed=0)
    assert d["samples_per_input"] == 2
    assert d["inputs"] == 0 or (math.isfinite(d["diversity"]) and d["diversity"] >= 0)
    gt = ev.ground_truth_row(cases)
    assert 0 <= gt["foot_skating"] <= 1
    table = ev.keyframe_table([("x", s), ("gt", gt)])
    assert table.count("\n") == 3 and "| x | 2 |" in table and "Foot skating (raw)" in table


def test_text_steering_plans_without_goals(planner):
    res = ev.text_steering(planner, samples=2, duration=1.0, seed=0)
    assert set(res) == {ev.RUN, ev.SLOW, ev.BACK, "run_slow_ratio", "run_slow_ratio_smoothed"}
    for p in (ev.RUN, ev.SLOW, ev.BACK):
        assert res[p]["samples"] == 2 and res[p]["failed"] == 0
        assert math.isfinite(res[p]["mean_speed"]) and res[p]["mean_speed"] >= 0
    assert math.isfinite(res["run_slow_ratio"])
    assert "run / walk-slowly speed ratio" in ev.text_table(res)


def test_map_eval_and_bench_wrapper(planner):
    rep = ev.map_eval(planner, maps=[], procedural=1, pairs=2, candidates=1, duration=1.5, seed=0, printer=None)
    r = rep["procedural-0"]
    assert r["pairs"] == 2 and len(r["rows"]) == 2 and isinstance(r["pass"], bool)
    assert 0 <= r["reached_share"] <= 1 and r["collisions"] in (0, 1, 2)
    assert "| procedural-0 | 2 |" in ev.map_table(rep)
    import importlib.util
    spec = importlib.util.spec_from_file_location("planner_eval", Path(__file__).parents[1] / "bench" / "planner_eval.py")
    pe = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(pe)
    assert pe.evaluate is ev.evaluate_pairs and pe.procedural_map is ev.procedural_map


def test_model_from_training_state_matches_final_model(data, tmp_path):
    """The EMA export of last.pt equals the model file train.py writes at the end."""
    from gmd_ros.models.checkpoint import load_model
    from gmd_ros.train import TrainConfig, train

    cfg = TrainConfig.from_dict({
        "kind": "motion",
        "model": {"text_encoder": "hashing-16", "unet": {"widths": [16, 16], "emb_dim": 16, "time_mlp_dim": 32,
                                                          "groups": 4}, "projection": {"c": 10.0, "seed": 0}},
        "data": {"root": str(data), "window": 32, "min_len": 16},
        "train": {"steps": 2, "batch_size": 2}, "out": str(tmp_path / "run"), "save_every": 0, "progress": False})
    final = load_model(train(cfg))
    m, step = ev.model_from_training_state(str(tmp_path / "run" / "last.pt"))
    assert step == 2 and m.config.info["steps"] == 2
    assert torch.equal(m.mean, final.mean) and torch.equal(m.std, final.std)
    assert torch.equal(m.projection.A, final.projection.A)
    for (k, a), (k2, b) in zip(m.net.state_dict().items(), final.net.state_dict().items()):
        assert k == k2 and torch.equal(a, b), k
    via_file, st = ev.load_model_file(str(tmp_path / "run" / "last.pt"))
    assert st == 2 and all(torch.equal(a, b) for a, b in zip(via_file.state_dict().values(), m.state_dict().values()))
    _, st_final = ev.load_model_file(str(tmp_path / "run" / "model.safetensors"))
    assert st_final == 2
    x = torch.randn(1, 263, 32)
    t = torch.tensor([500])
    emb = m.encode_text(["a person walks"])
    assert torch.allclose(m.predict_x0(x, t, emb), final.predict_x0(x, t, emb))


def test_smoothness_report_on_matched_prompts(data, planner):
    from gmd_ros.motion.metrics import jitter
    from gmd_ros.motion.representation import features_to_joints
    lines = []
    res = ev.smoothness_report(planner, str(data), per_group=1, still_samples=1, printer=lines.append)
    assert {"walks", "stands", "prompt: a person stands still"} <= set(res)  # walk_backward is in no group
    walk = features_to_joints(ev.load_motion(str(data), "000000")[:ev.HORIZON])
    assert res["walks"]["data"]["jitter"] == pytest.approx(jitter(walk))
    assert res["stands"]["data"]["jitter"] < 0.5 * res["walks"]["data"]["jitter"]
    for r in res.values():
        for key in ("own", "delivered"):
            assert r[key]["n"] == 1 and math.isfinite(r[key]["jitter"]) and r[key]["jerk"] >= 0
            assert r[key]["stride"] >= 0
    from gmd_ros.motion.metrics import stride_amplitude
    assert res["walks"]["data"]["stride"] == pytest.approx(stride_amplitude(walk))
    assert res["stands"]["data"]["stride"] < res["walks"]["data"]["stride"]  # a walk swings its feet
    assert any(line.startswith("| walks |") for line in lines)


def line(a, b, n=40, bow=0.0):
    """(n, 3) root from ``a`` to ``b`` (map xy), bowing sideways by ``bow`` metres."""
    s = np.linspace(0, 1, n)[:, None]
    xy = (1 - s) * np.asarray(a) + s * np.asarray(b)
    xy[:, 1] += bow * np.sin(np.pi * s[:, 0])
    return np.concatenate([xy, np.zeros((n, 1))], 1).astype(np.float32)


class ScriptedPlanner:
    """Answers the k-th request (seed = seed0 + k) with the k-th scripted (status, root); the
    thing under test is the counting, so the plans are given, not sampled."""

    def __init__(self, script):
        self.script = script

    def plan(self, request, sdf=None):
        status, root = self.script[request.seed](request)
        return MotionResult(status, status.name, root=root, joints=np.zeros((len(root), 22, 3), np.float32))


def test_collisions_reach_and_ok_are_counted_as_defined(box_sdf):
    start, goal = Pose2D(-1.0, 0.0, 0.0), Pose2D(2.5, 0.0, 0.0)
    a, b = (start.x, start.y), (goal.x, goal.y)
    script = [
        lambda r: (Status.OK, line(a, b, bow=1.6)),                    # clear, reaches the goal
        lambda r: (Status.OK, line(a, b)),                             # straight through the box
        lambda r: (Status.OK, line(a, (2.5, 0.5), bow=1.6)),           # clear, ends 0.5 m off
        lambda r: (Status.NO_VALID_PLAN, np.zeros((0, 3), np.float32)),  # no trajectory at all
        lambda r: (Status.OK, line(a, (2.5, 0.15), bow=1.6)),          # 0.15 m off: within 0.2 m
    ]
    res = ev.evaluate_pairs(ScriptedPlanner(script), box_sdf, [(start, goal)] * 5, candidates=1,
                                  duration=2.0, seed=0, tol=0.2)
    rows = res["rows"]
    assert [r["collided"] for r in rows] == [False, True, False, False, False]
    assert [r["reached"] for r in rows] == [True, True, False, False, True]
    assert [r["status"] for r in rows] == ["OK", "OK", "OK", "NO_VALID_PLAN", "OK"]
    assert rows[2]["goal_error"] == pytest.approx(0.5, abs=1e-5)
    assert rows[3]["goal_error"] == float("inf") and np.isnan(rows[3]["min_clearance"])
    assert rows[1]["min_clearance"] < -0.5 and rows[0]["min_clearance"] > 0.1
    assert res["pairs"] == 5 and res["collisions"] == 1
    assert res["reached_share"] == pytest.approx(3 / 5) and res["ok_share"] == pytest.approx(4 / 5)
    assert res["median_goal_error"] == pytest.approx(0.15, abs=1e-5)  # of 0, 0, 0.15, 0.5, inf


def test_touching_the_inflated_obstacle_counts_as_a_collision(box_sdf):
    """The counting's threshold: a root point with inflated clearance <= 0 is a collision."""
    start, goal = Pose2D(-1.0, 0.75, 0.0), Pose2D(2.5, 0.75, 0.0)  # 0.25 m above the box: clearance 0
    script = [lambda r: (Status.OK, line((start.x, start.y), (goal.x, goal.y)))]
    res = ev.evaluate_pairs(ScriptedPlanner(script), box_sdf, [(start, goal)], 1, 2.0, 0)
    assert res["rows"][0]["min_clearance"] == pytest.approx(0.0, abs=0.03)
    shifted = [lambda r: (Status.OK, line((start.x, 0.9), (goal.x, 0.9)))]
    clear = ev.evaluate_pairs(ScriptedPlanner(shifted), box_sdf, [(start, goal)], 1, 2.0, 0)
    assert clear["collisions"] == 0 and clear["rows"][0]["min_clearance"] == pytest.approx(0.15, abs=0.03)
    inside = [lambda r: (Status.OK, line((start.x, 0.6), (goal.x, 0.6)))]
    assert ev.evaluate_pairs(ScriptedPlanner(inside), box_sdf, [(start, goal)], 1, 2.0, 0)["collisions"] == 1


def test_default_map_resolves_from_an_installed_package(tmp_path):
    """Outside a checkout the default map is the install's share/gmd_ros/maps copy."""
    site = tmp_path / "lib" / f"python{sys.version_info.major}.{sys.version_info.minor}" / "site-packages"
    site.mkdir(parents=True)
    os.symlink(os.path.join(TOP, "gmd_ros"), site / "gmd_ros")
    share = tmp_path / "share" / "gmd_ros" / "maps"
    share.mkdir(parents=True)
    (share / "tb3_sandbox.yaml").write_text("image: tb3_sandbox.pgm\n")
    env = {**os.environ, "PYTHONPATH": str(site)}
    out = subprocess.run([sys.executable, "-c", "import gmd_ros.evaluate as e; print(e.DEFAULT_MAP)"],
                         cwd=tmp_path, env=env, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(share / "tb3_sandbox.yaml")
    assert os.path.exists(ev.DEFAULT_MAP)  # and from this checkout its own copy
