#!/usr/bin/env python3
"""Does the planned body move like a person?  The plan, the training data and the CMU clips, one code.

    python bench/body_plausibility.py [--seed 1] [--threads 2] [--quick] [--json out.json] [--trajectory FILE] [--motion FILE]
                                      [--config planner.yaml]

Figures of :mod:`gmd_ros.motion.plausibility` (peak yaw rate of the hip line, fastest joint, bone-
length spread, spine jitter; for plans also the hip line's heading against the published root yaw)
and its gait figures, on:

- the real CMU clips in ``data_real/cmu`` (walks, a jog, subject 3);
- the procedural training data (``gmd_ros.data.synth``, 4 motions per action);
- plans at the node's defaults (``config/planner.yaml``, 4 candidates) on requests drawn from
  ``--seed``: text-only prompts, goals whose goal yaw differs from the travel direction by 90-180
  degrees, starts facing away from the route, keyframe plans and long goals on the bundled
  warehouse map (several segments).  Model-alone = the joints decoded from the chosen candidate's
  features (before any post-process); delivered = the joints the node publishes.

Seed 0 is the tuning set; report figures on other seeds.
"""
from __future__ import annotations

import argparse
import glob
import json
import math
import os
import sys
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOP)
sys.path.insert(0, os.path.join(TOP, "bench"))

from gmd_ros import frames  # noqa: E402
from gmd_ros.motion import plausibility as P  # noqa: E402
from gmd_ros.types import Keyframe, MotionRequest, Pose2D  # noqa: E402
from machine import describe  # noqa: E402

TEXTS = ("a person walks forward", "a person jogs forward", "a person runs forward", "a person turns around",
         "a person walks in a circle", "a person sidesteps to the left", "a person walks backwards",
         "a person waves their right hand while standing")
WALK_TEXT = "a person walks"
LIMITS = {"peak_yaw_rate": 5.0, "bone_length_std": 0.005}


def requests(seed: int, quick: bool):
    """(kind, request, on_map) drawn from ``seed``."""
    rng = np.random.default_rng(seed)
    out = []
    texts = TEXTS[::2] if quick else TEXTS
    for k, t in enumerate(texts):
        out.append(("text", MotionRequest(text=t, duration=6.0, num_candidates=4, seed=seed * 100 + k), False))
    for k in range(2 if quick else 6):  # the goal yaw turned 90-180 degrees from the travel direction
        d, a = rng.uniform(2.0, 4.0), rng.uniform(-math.pi, math.pi)
        yaw = a + rng.choice([-1, 1]) * rng.uniform(math.pi / 2, math.pi)
        out.append(("goal_yaw", MotionRequest(text=WALK_TEXT, start=Pose2D(0, 0, 0),
                                              goal=Pose2D(d * math.cos(a), d * math.sin(a), float(frames.wrap_angle(yaw))),
                                              duration=6.0, num_candidates=4, seed=seed * 100 + 20 + k), False))
    for k in range(2 if quick else 4):  # the start faces 90-180 degrees away from the route
        d, a = rng.uniform(2.0, 4.0), rng.uniform(-math.pi, math.pi)
        start = float(frames.wrap_angle(a + rng.choice([-1, 1]) * rng.uniform(math.pi / 2, math.pi)))
        out.append(("start_yaw", MotionRequest(text=WALK_TEXT, start=Pose2D(0, 0, start),
                                               goal=Pose2D(d * math.cos(a), d * math.sin(a), a), use_goal_heading=False,
                                               duration=6.0, num_candidates=4, seed=seed * 100 + 40 + k), False))
    for k in range(1 if quick else 3):  # keyframes
        pts = np.cumsum(rng.uniform([0.8, -1.2], [1.6, 1.2], size=(3, 2)), axis=0)
        kfs = tuple(Keyframe(1.5 * (i + 1), float(p[0]), float(p[1])) for i, p in enumerate(pts))
        out.append(("keyframes", MotionRequest(text=WALK_TEXT, keyframes=kfs, duration=6.0, num_candidates=4,
                                               seed=seed * 100 + 60 + k), False))
    for k in range(1 if quick else 2):  # long goals on the warehouse map
        out.append(("long", None, (seed, k)))
    return out


def long_request(sdf, seed: int, k: int, rng) -> MotionRequest:
    """A start and goal >= 12 m apart on free cells of the map."""
    from gmd_ros.evaluate import sample_pairs
    start, goal = sample_pairs(sdf, 1, rng, clearance=0.3, dmin=12.0, dmax=25.0)[0]
    return MotionRequest(text=WALK_TEXT, start=start, goal=goal, duration=6.0, num_candidates=4,
                         seed=seed * 100 + 80 + k)


def cmu_rows():
    from gmd_ros.data.bvh_import import import_clip
    rows = []
    for amc in sorted(glob.glob(os.path.join(TOP, "data_real", "cmu", "*.amc"))):
        asf = os.path.join(os.path.dirname(amc), os.path.basename(amc).split("_")[0] + ".asf")
        rows.append((os.path.basename(amc)[:-4], import_clip(amc, asf=asf)))
    return rows


def data_rows(per_action: int):
    from gmd_ros.data import synth
    rows = []
    for a in synth.PROGRAM_BUILDERS:
        for i in range(per_action):
            j, _, _ = synth.generate_motion(1000 + i, i, action=a)
            rows.append((a, j))
    return rows


def _fmt(d: dict, keys) -> str:
    return "  ".join(f"{d.get(k, float('nan')):7.2f}" if k != "bone_length_std" else f"{100 * d.get(k, float('nan')):7.2f}"
                     for k in keys)


def plan_rows(seed: int, quick: bool, threads: int, trajectory=None, motion=None, config=None):
    import torch
    from gmd_ros.maps import MapSettings, load_map, sdf_from_grid
    from gmd_ros.motion.representation import features_to_joints
    from gmd_ros.planner import Planner, load_settings

    torch.set_num_threads(threads)
    settings = load_settings(config or os.path.join(TOP, "config", "planner.yaml"))
    planner = Planner.from_files(trajectory, motion, settings) if trajectory or motion else Planner.from_default(settings)
    planner.warmup()
    grid = load_map(os.path.join(TOP, "bench", "maps", "warehouse.yaml"))
    sdf = sdf_from_grid(grid, MapSettings(body_radius=0.25))
    rng = np.random.default_rng(seed + 12345)
    rows = []
    for kind, req, on_map in requests(seed, quick):
        if kind == "long":
            req = long_request(sdf, *on_map, rng)
        t0 = time.perf_counter()
        res = planner.plan(req, sdf if kind == "long" else None)
        dt = time.perf_counter() - t0
        if not res.ok:
            rows.append((kind, req.text, None, None, {"status": res.status.name, "message": res.message}))
            continue
        delivered = frames.ros_to_hml(np.asarray(res.joints, np.float64))
        segmented = "segments" in res.message
        alone = None if segmented else np.asarray(features_to_joints(res.features, absolute=True), np.float64)
        off = P.body_root_offset(delivered, res.root[:, 2])
        extra = {"seconds": dt, "frames": len(delivered), "body_root_p90_deg": float(np.degrees(np.percentile(off, 90))),
                 "segmented": segmented, "costs": {k: v for k, v in res.costs.items() if k in P.FIGURE_NAMES}}
        rows.append((kind, req.text, alone, delivered, extra))
    return rows


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--quick", action="store_true", help="fewer requests and data motions")
    ap.add_argument("--json", default=None, help="write every figure to this file")
    ap.add_argument("--trajectory", help="trajectory model file (default: the shipped one)")
    ap.add_argument("--motion", help="motion model file (default: the shipped one)")
    ap.add_argument("--config", help="planner YAML (default: config/planner.yaml)")
    a = ap.parse_args(argv)
    keys = P.FIGURE_NAMES
    gkeys = P.GAIT_NAMES
    head = "yaw/s  joint m/s  bone cm  spine deg"
    ghead = "speed  cadence  stride  pelvis  arm_ph  ank_rise  knee_min"
    report = {"cmu": [], "data": [], "plans": []}
    print(f"# {describe()}, load average {os.getloadavg()[0]:.2f} (plan seconds depend on both)")
    print(f"{'source':34s} {head}   | {ghead}")
    for name, j in cmu_rows():
        f, g = P.figures(j), P.gait_figures(j)
        report["cmu"].append({"name": name, **f, **g})
        print(f"cmu {name:30s} {_fmt(f, keys)} | {_fmt(g, gkeys)}")
    for name, j in data_rows(2 if a.quick else 4):
        f, g = P.figures(j), P.gait_figures(j)
        report["data"].append({"name": name, **f, **g})
    for act in dict.fromkeys(r["name"] for r in report["data"]):
        rs = [r for r in report["data"] if r["name"] == act]
        mx = {k: max(r[k] for r in rs) for k in keys}
        med = {k: float(np.nanmedian([r[k] for r in rs])) for k in gkeys}
        print(f"data {act:29s} {_fmt(mx, keys)} | {_fmt(med, gkeys)}")
    worst = {"alone": {k: 0.0 for k in keys}, "delivered": {k: 0.0 for k in keys}}
    walk_fast, run_fast, p90s, failed = 0.0, 0.0, [], 0
    for kind, text, alone, delivered, extra in plan_rows(a.seed, a.quick, a.threads, a.trajectory, a.motion, a.config):
        if delivered is None:
            failed += 1
            print(f"plan {kind:10s} {text[:22]:22s} FAILED {extra['status']}: {extra['message']}")
            report["plans"].append({"kind": kind, "text": text, **extra})
            continue
        fa = P.figures(alone) if alone is not None else {}
        fd, gd = P.figures(delivered), P.gait_figures(delivered)
        for k in keys:
            worst["delivered"][k] = max(worst["delivered"][k], fd[k])
            if fa:
                worst["alone"][k] = max(worst["alone"][k], fa[k])
        running = "run" in text or "jog" in text
        if running:
            run_fast = max(run_fast, fd["fastest_joint"])
        else:
            walk_fast = max(walk_fast, fd["fastest_joint"])
        p90s.append(extra["body_root_p90_deg"])
        report["plans"].append({"kind": kind, "text": text, "alone": fa, "delivered": {**fd, **gd}, **extra})
        tag = f"plan {kind:10s} {text[:22]:22s}"
        print(f"{tag} {_fmt(fd, keys)} | {_fmt(gd, gkeys)}  body-root p90 {extra['body_root_p90_deg']:5.1f} deg"
              f"  {extra['seconds']:.2f} s{'  (segments)' if extra['segmented'] else ''}")
        if fa:
            print(f"{'   model alone':34s} {_fmt(fa, keys)}")
    print()
    print(f"worst model-alone: {_fmt(worst['alone'], keys)}")
    print(f"worst delivered:   {_fmt(worst['delivered'], keys)}")
    print(f"fastest joint: walking plans {walk_fast:.1f} m/s, runs/jogs {run_fast:.1f} m/s; "
          f"body-root p90 over plans: max {max(p90s) if p90s else float('nan'):.1f} deg; failed plans {failed}")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(report, f, indent=1, default=float)
    return 0


if __name__ == "__main__":
    sys.exit(main())
