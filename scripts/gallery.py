#!/usr/bin/env python3
"""Render a gallery of generated motions into docs/gallery/ (PNG top-down + GIF stick figure).

    python scripts/gallery.py [--models DIR | --runs DIR | --trajectory F --motion F | --tiny]
                              [--out docs/gallery] [--seed 0]

Every sample is one ``Planner.plan`` at the planner's default settings (``PlannerSettings()``)
on the chosen models (default: the embedded ``models/``; ``--runs`` takes the EMA weights of the
training states ``DIR/{trajectory,motion}/last.pt``; ``--trajectory`` / ``--motion`` name one model
file or ``last.pt`` each).  Writes ``NN_<slug>.png`` and
``NN_<slug>.gif`` per sample and a ``README.md`` that lists text, start, goal / keyframes,
duration, status and goal error of each, and which models made them.
"""
from __future__ import annotations

import argparse
import math
import os
import re
import sys
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOP)

from gmd_ros.evaluate import DEFAULT_MAP, load_planner, motion_direction_stats  # noqa: E402
from gmd_ros.maps import load_map, sdf_from_grid  # noqa: E402
from gmd_ros.motion.export import render_gif, render_png  # noqa: E402
from gmd_ros.types import Keyframe, MotionRequest, Pose2D  # noqa: E402

# (text, start, goal or None, keyframes, duration s, candidates, on the map)
SAMPLES = [
    ("a person walks forward", Pose2D(0, 0, 0), Pose2D(4.0, 0.0, 0.0), (), 4.0, 1, False),
    ("a person walks in a curve to the left", Pose2D(0, 0, 0), Pose2D(2.5, 2.5, math.pi / 2), (), 5.0, 1, False),
    ("a person jogs forward", Pose2D(0, 0, 0), Pose2D(5.0, 1.0, 0.0), (), 3.5, 1, False),
    ("a person walks in a zigzag", Pose2D(0, 0, 0), None,
     (Keyframe(1.5, 1.5, 0.8), Keyframe(3.0, 3.0, -0.4), Keyframe(4.5, 4.5, 0.8)), 5.0, 1, False),
    ("a person walks backwards", Pose2D(0, 0, 0), None, (), 5.0, 1, False),
    ("a person runs forward", Pose2D(0, 0, 0), None, (), 4.0, 1, False),
    ("a person waves their left hand while standing", Pose2D(0, 0, 0), None, (), 4.0, 1, False),
    ("a person walks", Pose2D(-2.0, -0.55, 0.0), Pose2D(2.0, 0.55, 0.0), (), 6.0, 4, True),
]


def slug(text: str) -> str:
    return re.sub(r"[^a-z0-9]+", "_", text.lower()).strip("_")[:40]


def fmt_pose(p) -> str:
    return "-" if p is None else f"({p.x:.2f}, {p.y:.2f}, yaw {p.yaw:.2f})"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--models")
    ap.add_argument("--runs")
    ap.add_argument("--trajectory", help="trajectory model file or training state last.pt")
    ap.add_argument("--motion", help="motion model file or training state last.pt")
    ap.add_argument("--tiny", action="store_true", help="random tiny models (smoke test)")
    ap.add_argument("--data", default=os.path.join(TOP, "data", "synth"), help="data root for --runs (Mean/Std)")
    ap.add_argument("--out", default=os.path.join(TOP, "docs", "gallery"))
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--gif-size", type=int, default=240)
    ap.add_argument("--gif-stride", type=int, default=2, help="every n-th frame (2: 10 fps)")
    ap.add_argument("--only", type=int, nargs="*", help="sample indices to render (default all)")
    ap.add_argument("--threads", type=int, help="torch CPU threads")
    a = ap.parse_args(argv)
    if a.threads:
        import torch
        torch.set_num_threads(a.threads)
    planner, desc = load_planner(a.models, a.runs, a.tiny, data_root=a.data, trajectory=a.trajectory,
                                 motion=a.motion)
    os.makedirs(a.out, exist_ok=True)
    grid = load_map(DEFAULT_MAP)
    sdf = sdf_from_grid(grid)
    lines = []
    for k, (text, start, goal, kfs, dur, cand, on_map) in enumerate(SAMPLES):
        if a.only and k not in a.only:
            continue
        req = MotionRequest(text=text, start=start, goal=goal, keyframes=kfs, duration=dur,
                            num_candidates=cand, seed=a.seed + k)
        t0 = time.perf_counter()
        r = planner.plan(req, sdf=sdf if on_map else None)
        dt = time.perf_counter() - t0
        base = f"{k:02d}_{slug(text)}"
        print(f"{base}: {r.status.name} {r.message} ({dt:.1f} s)", flush=True)
        kf_txt = "; ".join(f"t={q.t:g} s ({q.x:g}, {q.y:g})" for q in kfs) or "-"
        if not r.joints.shape[0]:
            lines.append(f"| {k} | {text} | {fmt_pose(start)} | {fmt_pose(goal)} | {kf_txt} | {dur:g} "
                         f"| {r.status.name}: {r.message} | - | - | - | - | - |")
            continue
        title = f"{text}  [{r.status.name}]"
        goal_xy = (goal.x, goal.y) if goal is not None else None
        extent = None
        if on_map:
            lo = np.minimum(r.root[:, :2].min(0), [start.x, start.y]) - 1.5
            hi = np.maximum(r.root[:, :2].max(0), [start.x, start.y]) + 1.5
            extent = (lo[0], hi[0], lo[1], hi[1])
        render_png(os.path.join(a.out, base + ".png"), r.joints, sdf=sdf if on_map else None, extent=extent,
                   title=title, goal_xy=goal_xy, n_poses=6)
        render_gif(os.path.join(a.out, base + ".gif"), r.joints, size=a.gif_size, stride=a.gif_stride)
        st = motion_direction_stats(r.features) if r.features.shape[0] == r.root.shape[0] else {}
        err = r.costs.get("goal_error")
        lines.append(f"| {k} | {text} | {fmt_pose(start)} | {fmt_pose(goal)} | {kf_txt} | {r.root.shape[0] / 20:g} "
                     f"| {r.status.name} | {'-' if err is None or not (goal or kfs) else f'{err:.3f}'} "
                     f"| {st.get('mean_speed', float('nan')):.2f} "
                     f"| {r.costs['foot_skating']:.3f} ({r.costs['foot_skating_raw']:.3f}) "
                     f"| {100 * r.costs['foot_support']:.0f} % "
                     f"| [png]({base}.png) [gif]({base}.gif) |")
    steps = ", ".join(f"{k}: {os.path.relpath(v, TOP) if isinstance(v, str) and os.path.isabs(v) else v}"
                      for k, v in desc.items())
    readme = [
        "# Gallery of generated motions",
        "",
        "Each sample is one `Planner.plan` at the planner's default settings (`PlannerSettings()`: "
        f"{planner.settings.stage1.steps} + {planner.settings.stage2.steps}",
        f"respaced steps, CFG {planner.settings.stage1.cfg:g}), rendered with `gmd_ros.motion.export` (PNG: top-down root path and",
        "poses plus a side view; GIF: stick figure at 10 fps). Map frame, metres; yaw in radians.",
        "The last sample plans on `maps/tb3_sandbox.yaml` (obstacles inflated by the body radius, best of 4",
        "candidates); the others have no map. Samples without a goal are text-only requests.",
        "Foot skating is the delivered motion's (after the stance/swing foot clean-up), in brackets the",
        "model's own joints'; \"a foot on the floor\" is the share of frames in which a toe stands on the",
        "floor (below 5 cm, slower than 0.5 m/s).",
        "",
        f"Models: {steps}.",
        "",
        f"Made with: `python scripts/gallery.py {' '.join(argv if argv is not None else sys.argv[1:])}`",
        "",
        "| # | text | start (x, y, yaw) | goal (x, y, yaw) | keyframes | duration (s) | status | goal err (m) "
        "| mean root speed (m/s) | foot skating (raw) | a foot on the floor | files |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ] + lines + [""]
    with open(os.path.join(a.out, "README.md"), "w") as f:
        f.write("\n".join(readme))
    return 0


if __name__ == "__main__":
    sys.exit(main())
