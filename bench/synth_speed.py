"""Benchmark and statistics of the procedural motion set.

    python bench/synth_speed.py [--num 400] [--workers 2]      # generation rate (motions/s)
    python bench/synth_speed.py --stats data/synth             # quality stats of a written set
"""
import argparse
import csv
import os
import sys
import tempfile
import time
from collections import Counter

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from gmd_ros.data import synth  # noqa: E402


def bench(num, workers):
    with tempfile.TemporaryDirectory() as d:
        t = time.time()
        synth.write_dataset(d, num, seed=123, workers=workers, progress=False)
        dt = time.time() - t
    rate = num / dt
    print(f"{num} motions in {dt:.1f} s on {workers} worker(s): {rate:.1f} motions/s; "
          f"20000 motions would take {20000 / rate / 60:.1f} min")


def stats(root):
    from gmd_ros.motion import metrics
    rows = list(csv.DictReader(open(os.path.join(root, "meta.csv"))))
    ref = np.linalg.norm(synth.rest_offsets()[1:], axis=-1)
    skate_frames, frames, min_h, bl_dev = 0.0, 0, np.inf, 0.0
    worst = []
    speeds = []
    for r in rows:
        j = np.load(os.path.join(root, "new_joints", r["name"] + ".npy"))
        sk = metrics.foot_skating_ratio(j)
        n = len(j) - 1
        skate_frames += sk * n
        frames += n
        min_h = min(min_h, float(j[..., 1].min()))
        bl_dev = max(bl_dev, float(np.abs(synth.bone_lengths(j) - ref).max()))
        worst.append((sk, r["name"], r["action"]))
        sp = np.linalg.norm(np.diff(j[:, 0, [0, 2]], axis=0), axis=-1) * synth.FPS
        speeds.append(sp)
    sp = np.concatenate(speeds)
    print(f"motions: {len(rows)}, frames: {frames + len(rows)}, hours: {(frames + len(rows)) / synth.FPS / 3600:.2f}")
    print(f"foot skating ratio (frame-weighted): {skate_frames / frames:.4f}; "
          f"clip mean {np.mean([w[0] for w in worst]):.4f}; worst {sorted(worst)[-1]}")
    print(f"min joint height: {min_h * 100:.2f} cm (floor y=0 after canonicalisation)")
    print(f"max bone length deviation from the skeleton: {bl_dev * 1000:.3f} mm")
    print("counts per action:")
    for a, c in sorted(Counter(r["action"] for r in rows).items(), key=lambda x: -x[1]):
        print(f"  {a:14s} {c}")
    print("counts per upper-body style:", dict(Counter(r["style"] for r in rows)))
    edges = [0, 0.1, 0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0, 10]
    h, _ = np.histogram(sp, bins=edges)
    print("root speed histogram (frames, m/s):")
    for a, b, c in zip(edges[:-1], edges[1:], h):
        print(f"  {a:4.1f}-{b:4.1f}: {c:8d} ({100 * c / h.sum():5.1f} %)")
    ends = np.array([[float(r["end_x"]), float(r["end_z"])] for r in rows])
    ang = np.degrees(np.arctan2(ends[:, 0], ends[:, 1]))
    dist = np.linalg.norm(ends, axis=1)
    hb, _ = np.histogram(ang[dist > 1.0], bins=8, range=(-180, 180))
    print("end-point direction (deg from start heading, +x=left, clips ending >1 m away), 8 bins from -180:", hb.tolist())
    print(f"end-point distance: median {np.median(dist):.2f} m, 95% {np.percentile(dist, 95):.2f} m, max {dist.max():.2f} m")


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--num", type=int, default=400)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--stats", default=None)
    a = ap.parse_args()
    if a.stats:
        stats(a.stats)
    else:
        bench(a.num, a.workers)
