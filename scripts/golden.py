"""Golden outputs of the planner: 21 fixed-seed requests -> root, joints, status, costs.

``record`` writes them to an ``.npz``; ``compare`` plans the same requests again and reports the
largest absolute difference per case (and any status that changed).  ``--models tiny`` uses the
tiny deterministic models of :mod:`gmd_ros.models.tiny` (what ``test/system/test_golden.py`` checks
against ``test/data/golden_tiny.npz``); ``--models shipped`` the checkpoints in ``models/`` at the
node's default settings.

    python scripts/golden.py record  --models shipped --out /tmp/golden_shipped.npz
    python scripts/golden.py compare --models shipped --out /tmp/golden_shipped.npz
"""
from __future__ import annotations

import argparse
import math
import os
import sys
from dataclasses import dataclass, field

import numpy as np

os.environ.setdefault("ONEDNN_MAX_CPU_ISA", "AVX2")  # before torch: the kernels test/conftest.py pins
import torch  # noqa: E402

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if TOP not in sys.path:
    sys.path.insert(0, TOP)

from gmd_ros.maps import OccupancyGrid, SignedDistanceField  # noqa: E402
from gmd_ros.planner import Planner, load_settings  # noqa: E402
from gmd_ros.types import Keyframe, MotionRequest, Pose2D  # noqa: E402

TINY_FILE = os.path.join(TOP, "test", "data", "golden_tiny.npz")


@dataclass
class Case:
    name: str
    request: MotionRequest
    use_map: bool = False
    settings: dict = field(default_factory=dict)  # load_settings overrides (grouped)
    model: str = "default"  # "noproj": a motion model trained without the emphasis projection; "body":
    # (tiny) a motion model whose joints stay where a body has them, planned with the whole-body check


def _req(**kw) -> MotionRequest:
    base = dict(text="a person walks forward", start=Pose2D(0.0, 0.0, 0.0), duration=3.0,
                num_candidates=2, seed=11)
    base.update(kw)
    return MotionRequest(**base)


CASES = [
    Case("goal", _req(goal=Pose2D(2.0, 0.5, 0.0))),
    Case("goal_heading", _req(goal=Pose2D(1.5, -1.0, 1.2), start=Pose2D(-1.0, 0.5, 0.4), seed=3)),
    Case("goal_no_heading", _req(goal=Pose2D(1.5, 1.0, 2.0), use_goal_heading=False, seed=4)),
    Case("keyframes", _req(keyframes=(Keyframe(1.0, 0.8, 0.2), Keyframe(2.0, 1.5, -0.3)),
                           goal=Pose2D(2.2, 0.0, 0.0), seed=5)),
    Case("keyframe_yaw", _req(keyframes=(Keyframe(1.5, 1.0, 1.0, yaw=1.5),), goal=Pose2D(0.5, 2.0, 3.0),
                              seed=6)),
    Case("keyframes_no_goal", _req(keyframes=(Keyframe(1.0, 0.5, 0.5), Keyframe(2.5, 1.0, 1.5)), seed=7)),
    Case("text_only", _req(text="a person waves", duration=2.0, seed=8)),
    Case("empty_text_goal", _req(text="", goal=Pose2D(-1.0, 1.0, 0.0), seed=9)),
    Case("goal_map", _req(start=Pose2D(-0.5, 0.0, 0.0), goal=Pose2D(3.0, 0.3, 0.0), duration=4.0, seed=10),
         use_map=True),
    Case("keyframes_map", _req(start=Pose2D(0.0, -1.5, 0.0), keyframes=(Keyframe(2.0, 2.0, -1.3),),
                               goal=Pose2D(2.8, 0.9, 1.0), duration=4.0, seed=12), use_map=True),
    Case("start_occupied", _req(start=Pose2D(1.5, 0.0, 0.0), goal=Pose2D(3.0, 0.0, 0.0)), use_map=True),
    Case("long_goal_extend", _req(goal=Pose2D(3.0, 1.0, 0.0), duration=1.0, seed=13)),
    Case("long_goal_segments", _req(goal=Pose2D(9.0, 2.0, 0.0), duration=3.0, seed=14)),
    Case("candidates_6", _req(goal=Pose2D(1.0, -1.5, -1.0), num_candidates=6, seed=15)),
    Case("single_stage", _req(keyframes=(Keyframe(1.0, 0.7, 0.0),), goal=Pose2D(1.8, 0.4, 0.0), seed=16),
         settings={"ablation": {"two_stage": False}}),
    Case("no_p2p_no_dense", _req(goal=Pose2D(2.0, -0.5, 0.0), seed=17),
         settings={"ablation": {"p2p_imputation": False},
                   "stage1": {"guidance": {"dense": False}}, "stage2": {"guidance": {"dense": False}}}),
    Case("no_snap", _req(keyframes=(Keyframe(1.0, 0.6, 0.3),), goal=Pose2D(2.0, 0.0, 0.0), seed=19),
         settings={"post": {"keyframe_snap": False}}),
    Case("no_projection", _req(goal=Pose2D(1.0, 1.0, 0.0), seed=20),
         settings={"ablation": {"emphasis_projection": False}}, model="noproj"),
    Case("few_steps_map", _req(start=Pose2D(-0.5, 1.0, 0.0), goal=Pose2D(2.6, -0.9, 0.0), duration=4.0,
                               num_candidates=3, seed=21), use_map=True,
         settings={"stage1": {"steps": 5}, "stage2": {"steps": 4}}),
    Case("goal_map_body", _req(start=Pose2D(-0.5, 0.0, 0.0), goal=Pose2D(3.0, 0.3, 0.0), duration=4.0, seed=22),
         use_map=True, model="body"),
    Case("keyframes_map_body", _req(start=Pose2D(0.0, -1.5, 0.0), keyframes=(Keyframe(2.0, 2.0, -1.3),),
                                    goal=Pose2D(2.8, 0.9, 1.0), duration=4.0, seed=23), use_map=True, model="body"),
]
assert len(CASES) == 21


def golden_map():
    """15 x 15 m (origin (-7.5, -7.5)), walls on the border and a 1 x 1.2 m box at x 1..2, y -0.6..0.6."""
    a = np.zeros((300, 300), np.int8)
    a[:3], a[-3:], a[:, :3], a[:, -3:] = 100, 100, 100, 100
    a[138:162, 170:190] = 100
    return SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05, Pose2D(-7.5, -7.5, 0.0)), inflation=0.25)


def model_source(kind: str):
    """``model_source(kind)(variant, settings) -> Planner``."""
    if kind == "tiny":
        from gmd_ros.models.tiny import tiny_motion_model, tiny_trajectory_model

        def make(variant, settings):
            if variant == "body":
                return Planner(tiny_trajectory_model(0), tiny_motion_model(1, body=True), settings)
            # the other tiny models put joints anywhere: on a map their plans are checked at the root only
            settings = settings.updated({"selection.whole_body": False})
            return Planner(tiny_trajectory_model(0), tiny_motion_model(1, projection=variant != "noproj"), settings)
        return make
    if kind == "shipped":
        def make(variant, settings):
            if variant not in ("default", "body"):
                return None
            return Planner.from_default(settings)
        return make
    raise ValueError(f"unknown model source {kind!r} (tiny|shipped)")


def run_cases(kind: str, cases=CASES) -> dict:
    """``{case name: {"status", "root", "joints", "cost_keys", "cost_values"}}`` (cases the model
    source cannot run, the no-projection ablation with the shipped models, are left out)."""
    make = model_source(kind)
    sdf = golden_map()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    out = {}
    try:
        for case in cases:
            planner = make(case.model, load_settings(None, **case.settings))
            if planner is None:
                continue
            r = planner.plan(case.request, sdf=sdf if case.use_map else None)
            keys = sorted(r.costs)
            out[case.name] = {"status": int(r.status), "root": r.root, "joints": r.joints,
                              "cost_keys": np.array(keys, dtype=str),
                              "cost_values": np.array([r.costs[k] for k in keys], np.float64)}
    finally:
        torch.set_num_threads(threads)
    return out


def save(path: str, results: dict) -> None:
    flat = {f"{name}/{k}": np.asarray(v) for name, res in results.items() for k, v in res.items()}
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    np.savez_compressed(path, **flat)


def load(path: str) -> dict:
    out: dict = {}
    with np.load(path) as z:
        for key in z.files:
            name, k = key.split("/", 1)
            out.setdefault(name, {})[k] = z[key]
    return out


def _max_abs(a, b) -> float:
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    if a.shape != b.shape:
        return math.inf
    if a.size == 0:
        return 0.0
    same = a == b  # also equal infinities, whose difference would be NaN
    d = np.abs(np.where(same, 0.0, a) - np.where(same, 0.0, b))
    return float(np.nanmax(d)) if np.isfinite(d).all() else math.inf


def compare(before: dict, after: dict) -> list:
    """One row per case: (name, status before, status after, max abs diff of root/joints/costs)."""
    rows = []
    for name, b in before.items():
        a = after.get(name)
        if a is None:
            rows.append((name, int(b["status"]), None, math.inf))
            continue
        diff = max(_max_abs(b["root"], a["root"]), _max_abs(b["joints"], a["joints"]))
        if list(b["cost_keys"]) != list(a["cost_keys"]):
            diff = math.inf
        else:
            diff = max(diff, _max_abs(b["cost_values"], a["cost_values"]))
        rows.append((name, int(b["status"]), int(a["status"]), diff))
    return rows


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("mode", choices=["record", "compare"])
    p.add_argument("--models", choices=["tiny", "shipped"], default="tiny")
    p.add_argument("--out", help=f"the .npz (default for --models tiny: {TINY_FILE})")
    args = p.parse_args(argv)
    path = args.out or (TINY_FILE if args.models == "tiny" else None)
    if path is None:
        p.error("--out is required with --models shipped")
    results = run_cases(args.models)
    if args.mode == "record":
        save(path, results)
        for name, r in results.items():
            print(f"{name:20s} status {r['status']:2d}  frames {len(r['root'])}")
        print(f"recorded {len(results)} cases -> {path}")
        return 0
    rows = compare(load(path), results)
    worst = 0.0
    changed = 0
    for name, sb, sa, d in rows:
        worst = max(worst, d)
        changed += sb != sa
        print(f"{name:20s} status {sb} -> {sa}  max abs diff {d:.3g}")
    print(f"{len(rows)} cases: max abs diff {worst:.3g}, {changed} status changes")
    return 0 if worst <= 1e-6 and not changed else 1


if __name__ == "__main__":
    sys.exit(main())
