"""Planner quality gate: random free start/goal pairs on maps -> collisions and goal accuracy.

    python bench/planner_eval.py [--map ../shared/maps/tb3_sandbox.yaml] [--procedural 2] \
        [--pairs 100] [--candidates 4] [--model-dir models/] [--tiny] [--json out.json]

Issue 5's gate (with the trained default models): 0 collisions and >= 95 % of goals reached
within 20 cm on tb3_sandbox and on procedural maps.  A pair is drawn with start and goal in free
space with clearance (inflated SDF > 0.1 m), 1-4 m apart, random yaws; the planner runs with its
default settings (config/planner.yaml).  Collision = any root point with inflated SDF <= 0.
``--tiny`` uses random tiny models (a smoke test of this script, not a quality measure).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time

import numpy as np
import torch

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

from gmd_ros.maps import OccupancyGrid, SignedDistanceField, load_map  # noqa: E402
from gmd_ros.planner import Planner, load_settings  # noqa: E402
from gmd_ros.types import MotionRequest, Pose2D, Status  # noqa: E402


def procedural_map(seed: int, size_m: float = 12.0, res: float = 0.05) -> OccupancyGrid:
    """Walls around a room with random boxes and cylinders."""
    rng = np.random.default_rng(seed)
    n = int(size_m / res)
    a = np.zeros((n, n), np.int8)
    a[:4], a[-4:], a[:, :4], a[:, -4:] = 100, 100, 100, 100
    yy, xx = np.mgrid[0:n, 0:n]
    for _ in range(rng.integers(6, 12)):
        cx, cy = rng.uniform(1.5, size_m - 1.5, 2) / res
        if rng.random() < 0.5:
            w, h = rng.uniform(0.3, 1.5, 2) / res / 2
            a[(abs(xx - cx) < w) & (abs(yy - cy) < h)] = 100
        else:
            r = rng.uniform(0.2, 0.7) / res
            a[(xx - cx) ** 2 + (yy - cy) ** 2 < r * r] = 100
    return OccupancyGrid.from_array(a, res, Pose2D(-size_m / 2, -size_m / 2, 0.0))


def sample_pairs(sdf: SignedDistanceField, n: int, rng, clearance=0.1, dmin=1.0, dmax=4.0):
    free = np.argwhere(sdf.values > clearance)  # (row j, col i)
    if len(free) == 0:
        raise SystemExit("map has no free cells with clearance")
    o = sdf.origin

    def cell_to_map(j, i):
        u, v = (i + 0.5) * sdf.resolution, (j + 0.5) * sdf.resolution
        c, s = math.cos(o.yaw), math.sin(o.yaw)
        return o.x + c * u - s * v, o.y + s * u + c * v

    pairs = []
    tries = 0
    while len(pairs) < n and tries < 100000:
        tries += 1
        a = cell_to_map(*free[rng.integers(len(free))])
        b = cell_to_map(*free[rng.integers(len(free))])
        if dmin <= math.dist(a, b) <= dmax:
            pairs.append((Pose2D(*a, rng.uniform(-math.pi, math.pi)), Pose2D(*b, rng.uniform(-math.pi, math.pi))))
    return pairs


def evaluate(planner: Planner, sdf, pairs, candidates: int, duration: float, seed: int, tol: float = 0.2):
    rows = []
    for k, (s, g) in enumerate(pairs):
        req = MotionRequest(text="a person walks", start=s, goal=g, duration=duration,
                            num_candidates=candidates, seed=seed + k)
        t0 = time.perf_counter()
        r = planner.plan(req, sdf=sdf)
        dt = time.perf_counter() - t0
        if r.root.shape[0]:
            err = float(np.linalg.norm(r.root[-1, :2] - [g.x, g.y]))
            with torch.no_grad():
                clear = float(sdf(torch.tensor(r.root[:, :2])).min())
        else:
            err, clear = float("inf"), float("nan")
        rows.append(dict(status=Status(r.status).name, goal_error=err, min_clearance=clear,
                         collided=bool(r.root.shape[0] and clear <= 0), reached=err <= tol, seconds=dt))
    n = len(rows)
    return dict(pairs=n,
                collisions=sum(r["collided"] for r in rows),
                reached_share=sum(r["reached"] for r in rows) / max(n, 1),
                ok_share=sum(r["status"] == "OK" for r in rows) / max(n, 1),
                median_goal_error=float(np.median([r["goal_error"] for r in rows])) if rows else None,
                mean_seconds=float(np.mean([r["seconds"] for r in rows])) if rows else None,
                rows=rows)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--map", action="append", default=None, help="map_server yaml (repeatable)")
    ap.add_argument("--procedural", type=int, default=2, help="number of procedural maps")
    ap.add_argument("--pairs", type=int, default=100)
    ap.add_argument("--candidates", type=int, default=4)
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--config", default=os.path.join(ROOT, "config", "planner.yaml"))
    ap.add_argument("--model-dir")
    ap.add_argument("--device")
    ap.add_argument("--tiny", action="store_true", help="random tiny models (smoke test)")
    ap.add_argument("--steps", nargs=2, type=int)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    ov = {}
    if args.device:
        ov["device"] = args.device
    if args.steps:
        ov.update(steps_stage1=args.steps[0], steps_stage2=args.steps[1])
    settings = load_settings(args.config, **ov)
    if args.tiny:
        sys.path.insert(0, os.path.join(ROOT, "test"))
        from tiny_models import tiny_motion_model, tiny_trajectory_model
        planner = Planner(tiny_trajectory_model(), tiny_motion_model(), settings)
    else:
        planner = Planner.from_default(settings, model_dir=args.model_dir)
    maps = args.map if args.map is not None else [os.path.join(ROOT, "..", "shared", "maps", "tb3_sandbox.yaml")]
    worlds = [(os.path.basename(m), load_map(m)) for m in maps]
    worlds += [(f"procedural-{k}", procedural_map(args.seed + k)) for k in range(args.procedural)]
    rng = np.random.default_rng(args.seed)
    report = {}
    for name, grid in worlds:
        sdf = SignedDistanceField.from_grid(grid, inflation=settings.body_radius)
        res = evaluate(planner, sdf, sample_pairs(sdf, args.pairs, rng), args.candidates, args.duration, args.seed)
        gate = res["collisions"] == 0 and res["reached_share"] >= 0.95
        print(f"{name}: {res['pairs']} pairs, collisions {res['collisions']}, reached<=20cm "
              f"{100 * res['reached_share']:.1f}%, OK {100 * res['ok_share']:.1f}%, "
              f"median err {res['median_goal_error']:.3f} m, {res['mean_seconds']:.2f} s/plan -> "
              f"{'PASS' if gate else 'FAIL'}")
        res["pass"] = gate
        report[name] = res
    if args.json:
        with open(args.json, "w") as f:
            json.dump(report, f, indent=2)
    return 0 if all(r["pass"] for r in report.values()) else 1


if __name__ == "__main__":
    sys.exit(main())
