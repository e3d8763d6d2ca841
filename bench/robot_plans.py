#!/usr/bin/env python3
"""Make (or load) the 20 shipped-model plans that bench/retarget_speed.py and the robot checks use.

    python bench/robot_plans.py --out /tmp/gmd_robot_plans.npz [--threads 1] [--seed 0]

Each plan is one ``Planner.from_default().plan(request, sdf)`` on the shipped map (walks, a run,
turns, backwards, waves; 120 frames unless a request says otherwise).  The file holds
``joints_<k>`` (T, 22, 3) map frame, ``root_<k>`` (T, 3) and ``texts``; it lives outside git.
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOP)

from gmd_ros.types import Keyframe, MotionRequest, Pose2D  # noqa: E402

# (text, start, goal or None, keyframes, duration s, on the map)
REQUESTS = [
    ("a person walks forward", Pose2D(0, 0, 0), Pose2D(4.0, 0.0, 0.0), (), 6.0, False),
    ("a person walks forward slowly", Pose2D(0, 0, 0), Pose2D(3.0, 0.0, 0.0), (), 6.0, False),
    ("a person walks", Pose2D(-2.0, -0.55, 0.0), Pose2D(2.0, 0.55, 0.0), (), 6.0, True),
    ("a person walks", Pose2D(1.0, -1.7, math.pi), Pose2D(-1.0, -1.8, math.pi), (), 6.0, True),
    ("a person walks", Pose2D(-1.0, -1.8, 0.0), Pose2D(1.0, -1.7, 0.0), (Keyframe(3.0, 0.0, -1.7),), 6.0, True),
    ("a person walks forward", Pose2D(0, 0, 0), Pose2D(3.0, 2.0, 0.5), (), 6.0, False),
    ("a person runs forward", Pose2D(0, 0, 0), None, (), 6.0, False),
    ("a person jogs forward", Pose2D(0, 0, 0), Pose2D(6.0, 1.0, 0.0), (), 6.0, False),
    ("a person walks in a curve to the left", Pose2D(0, 0, 0), Pose2D(2.5, 2.5, math.pi / 2), (), 6.0, False),
    ("a person walks in a curve to the right", Pose2D(0, 0, 0), Pose2D(2.5, -2.5, -math.pi / 2), (), 6.0, False),
    ("a person turns around", Pose2D(0, 0, 0), Pose2D(0.3, 0.0, math.pi), (), 6.0, False),
    ("a person turns left", Pose2D(0, 0, 0), Pose2D(1.0, 1.0, math.pi / 2), (), 6.0, False),
    ("a person walks in a zigzag", Pose2D(0, 0, 0), None,
     (Keyframe(1.5, 1.5, 0.8), Keyframe(3.0, 3.0, -0.4), Keyframe(4.5, 4.5, 0.8)), 6.0, False),
    ("a person walks backwards", Pose2D(0, 0, 0), None, (), 6.0, False),
    ("a person walks backwards slowly", Pose2D(0, 0, 0), Pose2D(-2.0, 0.0, 0.0), (), 6.0, False),
    ("a person waves their left hand while standing", Pose2D(0, 0, 0), None, (), 6.0, False),
    ("a person waves with the right hand", Pose2D(0, 0, 0), None, (), 6.0, False),
    ("a person walks forward and waves", Pose2D(0, 0, 0), Pose2D(3.0, 0.0, 0.0), (), 6.0, False),
    ("a person walks", Pose2D(0.0, -1.8, 0.0), Pose2D(1.5, 0.5, 1.57), (), 6.0, True),
    ("a person jogs", Pose2D(-2.0, -0.55, 0.0), Pose2D(2.0, 0.55, 0.0), (), 4.0, True),
    # spares: used only while fewer than 20 of the above plan
    ("a person walks to the left", Pose2D(0, 0, 0), Pose2D(1.0, 3.0, 1.2), (), 6.0, False),
    ("a person walks forward quickly", Pose2D(0, 0, 0), Pose2D(5.0, 0.0, 0.0), (), 6.0, False),
]
NUM_PLANS = 20


def make_plans(out: str, seed: int = 0) -> None:
    from gmd_ros.evaluate import DEFAULT_MAP
    from gmd_ros.maps import MapSettings, SignedDistanceField, load_map
    from gmd_ros.planner import Planner

    planner = Planner.from_default()
    sdf = SignedDistanceField.from_grid(load_map(DEFAULT_MAP), inflation=MapSettings().body_radius)
    data, texts, on_maps = {}, [], []
    for k, (text, start, goal, kfs, dur, on_map) in enumerate(REQUESTS):
        if len(texts) == NUM_PLANS:
            break
        t0 = time.perf_counter()
        res = planner.plan(MotionRequest(text=text, start=start, goal=goal, keyframes=kfs, duration=dur,
                                         num_candidates=4, seed=1000 * seed + k), sdf=sdf if on_map else None)
        print(f"{k:2d} {res.status.name} {time.perf_counter() - t0:5.1f}s {res.joints.shape} {text}", flush=True)
        if not res.ok:
            print(f"   skipped: {res.message}", flush=True)
            continue
        n = len(texts)
        data[f"joints_{n}"] = res.joints.astype(np.float32)
        data[f"root_{n}"] = res.root.astype(np.float32)
        texts.append(text)
        on_maps.append(on_map)
    np.savez_compressed(out, texts=np.array(texts), on_map=np.array(on_maps), **data)


def load_plans(path: str) -> list[dict]:
    """[{text, joints (T,22,3), root (T,3), on_map}] from a file written by :func:`make_plans`."""
    with np.load(path, allow_pickle=False) as z:
        return [{"text": str(t), "joints": z[f"joints_{k}"].astype(np.float64), "root": z[f"root_{k}"],
                 "on_map": bool(z["on_map"][k])} for k, t in enumerate(z["texts"])]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default="/tmp/gmd_robot_plans.npz")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--seed", type=int, default=0, help="request k is sampled with seed 1000 * seed + k")
    a = ap.parse_args(argv)
    import torch
    torch.set_num_threads(a.threads)
    make_plans(a.out, a.seed)
    print("wrote", a.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
