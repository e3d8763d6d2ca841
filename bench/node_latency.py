"""Latency at the node's defaults, beside the published schedule and the first request, in one run.

    PYTHONPATH=. HF_HUB_OFFLINE=1 python bench/node_latency.py [--pairs 12] [--threads 1 2]
                                  [--published 2] [--doc docs/node_latency.md]

What the node does with a goal on a map: the map suite's short start/goal pairs (bench/map_suite.py:
2-6 m, 0.4 m from obstacles) on tb3_sandbox and the suite's maps in turn, those whose route is walked
in the requested 6 s (120 frames, one piece); ``config/planner.yaml``; the node's default request
(``default_text``, 4 candidates, goal heading); the inflated SDF the node builds.  Per thread count: median and p90 of the whole ``Planner.plan`` (repairs
included) with 4 candidates and with 1.  Then, on the first ``--published`` of those requests with 1
candidate, the published schedule (1000 + 1000 steps, everything else equal) with the default on
the same requests: seconds, ratio, status, goal error, collisions on the raw grid.  Then ``--long``
of the suite's long pairs (10-30 m, several 6 s segments; the most threads): seconds per 6 s of
motion.  Last, in a fresh process: the start-up (loading the models and ``Planner.warmup()``, as
the node does before it says ready) and the first request after it over the median of the next
four.  Prints markdown; ``--doc`` also writes it.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import time
from dataclasses import replace

import numpy as np

from _paths import HERE, ROOT  # noqa: E402,F401 -- sys.path and HF_HUB_OFFLINE before the imports below

import torch  # noqa: E402

import map_suite  # noqa: E402
from machine import describe  # noqa: E402
from gmd_ros.maps import SignedDistanceField  # noqa: E402
from gmd_ros.planner import Planner  # noqa: E402
from gmd_ros.planning.long_goals import split_request  # noqa: E402
from gmd_ros.planning.settings import default_config_path, fixed_steps, load_settings  # noqa: E402
from gmd_ros.types import MotionRequest, PlanningError, Status  # noqa: E402

TEXT = "a person walks forward"
BODY_RADIUS = 0.25
PUBLISHED = fixed_steps(1000, 1000)


def requests(planner: Planner, n: int, seed: int = 0):
    """``n`` (map name, grid, sdf, request) over the suite's maps in turn: the node's default request
    on pairs whose route the planner walks in the requested 6 s (120 frames, one piece)."""
    worlds = list(map_suite.suite_maps(os.path.join(HERE, "maps"), 0, 0))
    worlds.sort(key=lambda w: w[0] != "tb3_sandbox")  # the TurtleBot3 sandbox first
    sdfs = {name: SignedDistanceField.from_grid(grid, inflation=BODY_RADIUS) for name, grid in worlds}
    fitting = {}
    for k, (name, grid) in enumerate(worlds):
        fitting[name] = []
        for a, b in map_suite.draw_pairs(grid, 4 * n, 2.0, 6.0, seed=seed + 17 * k):
            req = MotionRequest(text=TEXT, start=a, goal=b, duration=6.0, num_candidates=4, use_goal_heading=True)
            try:
                pieces = split_request(req, planner.settings.limits, planner.reach, sdfs[name])
            except PlanningError:  # no route
                continue
            if len(pieces) == 1 and pieces[0].request.num_frames == req.num_frames:
                fitting[name].append(req)
    out = []
    for k in range(n):
        name, grid = worlds[k % len(worlds)]
        out.append((name, grid, sdfs[name], replace(fitting[name][k // len(worlds)], seed=k)))
    return out


def timed_plan(planner: Planner, req: MotionRequest, sdf):
    t0 = time.perf_counter()
    r = planner.plan(req, sdf=sdf)
    return time.perf_counter() - t0, r


def quality(r, grid, goal) -> dict:
    """Status, goal error and frames with a joint in an obstacle cell, as the map suite measures them."""
    row = map_suite.measure(map_suite.Row("", "", Status(r.status).name, 0.0, True), r, grid,
                            SignedDistanceField.from_grid(grid), goal, BODY_RADIUS)
    return dict(status=row.status, goal_error=row.goal_error, body_hits=row.body_hits)


def pct(v, q):
    return float(np.percentile(v, q)) if len(v) else float("nan")


def latency_rows(planner: Planner, reqs, threads) -> list:
    rows = []
    for th in threads:
        torch.set_num_threads(th)
        for cand in (4, 1):
            ts, ok = [], 0
            for _, _, sdf, req in reqs:
                dt, r = timed_plan(planner, replace(req, num_candidates=cand), sdf)
                ts.append(dt)
                ok += r.ok
            rows.append(dict(threads=th, candidates=cand, plans=len(ts), ok=ok,
                             median=statistics.median(ts), p90=pct(ts, 90)))
            print(f"  threads {th} candidates {cand}: median {rows[-1]['median']:.3f} s p90 "
                  f"{rows[-1]['p90']:.3f} s ({ok}/{len(ts)} OK)", flush=True)
    return rows


def published_rows(planner: Planner, published: Planner, reqs, threads: int) -> list:
    torch.set_num_threads(threads)
    rows = []
    for name, grid, sdf, req in reqs:
        one = replace(req, num_candidates=1)
        for label, p in (("default", planner), ("published 1000+1000", published)):
            dt, r = timed_plan(p, one, sdf)
            rows.append(dict(map=name, setting=label, seconds=dt, **quality(r, grid, req.goal)))
            print(f"  {name} {label}: {dt:.2f} s {rows[-1]['status']}", flush=True)
    return rows


def long_rows(planner: Planner, n: int, threads: int, seed: int = 0) -> list:
    """``n`` long pairs (10-30 m) over the suite's maps in turn, the node's default request: seconds
    per 6 s (120 frames) of the motion delivered."""
    torch.set_num_threads(threads)
    worlds = list(map_suite.suite_maps(os.path.join(HERE, "maps"), 0, 0))
    drawn = [[(name, grid, p) for p in map_suite.draw_pairs(grid, n, 10.0, 30.0, seed=seed + 31 * k)]
             for k, (name, grid) in enumerate(worlds)]  # a map too small for such pairs has none
    in_turn = [x for i in range(n) for per_map in drawn if i < len(per_map) for x in per_map[i:i + 1]][:n]
    sdfs = {name: SignedDistanceField.from_grid(grid, inflation=BODY_RADIUS) for name, grid in worlds}
    rows = []
    for k, (name, grid, (a, b)) in enumerate(in_turn):
        sdf = sdfs[name]
        req = MotionRequest(text=TEXT, start=a, goal=b, duration=6.0, num_candidates=4, use_goal_heading=True, seed=k)
        dt, r = timed_plan(planner, req, sdf)
        frames = len(r.root) if r.ok else 0
        rows.append(dict(map=name, seconds=dt, ok=r.ok, frames=frames,
                         per_segment=dt / max(frames / 120.0, 1.0) if r.ok else float("nan")))
        print(f"  long {name}: {dt:.2f} s for {frames} frames ({Status(r.status).name})", flush=True)
    return rows


CHILD = r"""
import json, statistics, sys, time
t0 = time.perf_counter()
sys.path[:0] = [{root!r}, {here!r}]
import torch
torch.set_num_threads({threads})
import node_latency as nl
from gmd_ros.planner import Planner
from gmd_ros.planning.settings import default_config_path, load_settings
planner = Planner.from_default(settings=load_settings(default_config_path()))
t1 = time.perf_counter()
planner.warmup(num_candidates=4)
t2 = time.perf_counter()
reqs = nl.requests(planner, 5)
ts = [nl.timed_plan(planner, req, sdf)[0] for _, _, sdf, req in reqs]
print(json.dumps(dict(first=ts[0], steady=statistics.median(ts[1:]), startup=t2 - t0, warmup=t2 - t1)))
"""


def first_request(threads: int) -> dict:
    code = CHILD.format(root=ROOT, here=HERE, threads=threads)
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600)
    if out.returncode != 0:
        raise RuntimeError(f"first-request child failed: {out.stderr[-2000:]}")
    d = json.loads(out.stdout.strip().splitlines()[-1])
    d["ratio"] = d["first"] / d["steady"]
    return d


def markdown(machine: str, lat, pub, first, threads, long=()) -> str:
    lines = [f"# Latency at the node's defaults ({machine})", "",
             "`PYTHONPATH=. HF_HUB_OFFLINE=1 python bench/node_latency.py` (bench/node_latency.py says what "
             "it runs).", "", "| threads | candidates | plans | OK | median (s) | p90 (s) |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['threads']} | {r['candidates']} | {r['plans']} | {r['ok']} | {r['median']:.3f} | {r['p90']:.3f} |"
              for r in lat]
    d = [r for r in pub if r["setting"] == "default"]
    p = [r for r in pub if r["setting"] != "default"]
    if p:
        ratio = statistics.median(r["seconds"] for r in p) / statistics.median(r["seconds"] for r in d)
        lines += ["", f"Published schedule (1000 + 1000 steps), 1 candidate, {threads} threads, the same requests:", "",
                  "| map | setting | seconds | status | goal error (m) | frames with a joint in an obstacle |",
                  "|---|---|---|---|---|---|"]
        lines += [f"| {r['map']} | {r['setting']} | {r['seconds']:.2f} | {r['status']} | {r['goal_error']:.3f} | "
                  f"{r['body_hits']} |" for r in pub]
        lines += ["", f"Published / default (medians): **{ratio:.0f}x**."]
    if long:
        per = [r["per_segment"] for r in long if r["ok"]]
        lines += ["", f"Long pairs (10-30 m), 4 candidates, {threads} threads: {sum(r['ok'] for r in long)} of "
                  f"{len(long)} OK; seconds per 6 s of motion median **{pct(per, 50):.3f}**, p90 **{pct(per, 90):.3f}** "
                  f"(whole requests median {pct([r['seconds'] for r in long], 50):.2f} s)."]
    lines += ["", f"Start-up in a fresh process ({threads} threads; the imports, the models and `Planner.warmup()`): "
              f"**{first['startup']:.2f} s** (the warm-up {first['warmup']:.2f} s).",
              "", f"First request after `Planner.warmup()` in a fresh process ({threads} threads): "
              f"{first['first']:.3f} s against a steady {first['steady']:.3f} s: **{first['ratio']:.2f}x**."]
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=12)
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--published", type=int, default=2, help="requests planned with the published schedule")
    ap.add_argument("--long", type=int, default=6, help="long multi-segment requests timed")
    ap.add_argument("--doc", help="also write the markdown here")
    args = ap.parse_args(argv)
    settings = load_settings(default_config_path())
    planner = Planner.from_default(settings=settings)
    planner.warmup(num_candidates=4)
    reqs = requests(planner, args.pairs)
    load = os.getloadavg()[0]
    print(f"load average before the run: {load:.2f}", flush=True)
    lat = latency_rows(planner, reqs, args.threads)
    best = max(args.threads)
    pub = []
    if args.published:
        published = Planner(planner.traj_model, planner.motion_model, settings.updated(PUBLISHED))
        pub = published_rows(planner, published, reqs[:args.published], best)
    long = long_rows(planner, args.long, best) if args.long else []
    first = first_request(best)
    machine = (f"{describe()}, torch {torch.__version__}, "
               f"load average {load:.2f} before and {os.getloadavg()[0]:.2f} after")
    doc = markdown(machine, lat, pub, first, best, long)
    print(doc)
    if args.doc:
        with open(args.doc, "w") as f:
            f.write(doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
