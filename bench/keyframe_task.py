"""The benchmark's request sets, on top of ``gmd_ros.evaluate`` (the evaluator).

Nothing is re-implemented here: the keyframe task (``make_keyframe_cases``, ``run_keyframe_task``,
``summarize_keyframes``, ``ground_truth_row``, ``keyframe_diversity``) and the goal task on maps
(``procedural_map``, ``sample_pairs``, ``evaluate_pairs``) are ``gmd_ros.evaluate``'s.  This module
only adds what a benchmark needs beside them:

* a planner proxy that keeps every ``MotionResult.timings`` (stage1 / stage2 / select / total) and
  can override the number of candidates (the evaluator's keyframe requests ask for one);
* per-case entry points, so a benchmark can cache plans and reuse them across tables.

Keyframe task (as ``gmd_ros.evaluate`` documents it): held-out ``test.txt`` motions, 5 keyframes at
distinct random frames of the ground-truth root in the first 120 frames, start pose from frame 0,
one caption, 6 s request, no map.  Goal task: free start/goal pairs (1-4 m apart) on maps,
collision = a root point with inflated SDF <= 0, reached = final root within 20 cm of the goal.
"""
from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass, replace

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from gmd_ros import evaluate as ev  # noqa: E402
from gmd_ros.maps import SignedDistanceField, load_map  # noqa: E402

STAGES = ("stage1", "stage2", "select", "total")  # + "cpu": process CPU time of the plan (all threads)
DEFAULT_MAP = ev.DEFAULT_MAP


class TimingProxy:
    """Duck-types ``Planner.plan`` for the evaluator; records timings and the denoising steps each
    stage ran (``steps1``/``steps2``, counted from the planner's progress reports), may override
    candidates."""

    def __init__(self, planner, candidates=None):
        self.planner, self.candidates = planner, candidates
        self.settings = planner.settings
        self.timings = []

    def plan(self, req, sdf=None, **kw):
        if self.candidates is not None:
            req = replace(req, num_candidates=int(self.candidates))
        steps = {"trajectory": 0, "motion": 0}
        outer = kw.pop("progress", None)

        def progress(fraction, stage):  # one report per denoising step
            steps[stage] += 1
            if outer is not None:
                outer(fraction, stage)

        c0 = time.process_time()
        r = self.planner.plan(req, sdf=sdf, progress=progress, **kw)
        cpu = time.process_time() - c0
        self.timings.append({k: float(r.timings.get(k, float("nan"))) for k in STAGES}
                            | {"cpu": cpu, "steps1": steps["trajectory"], "steps2": steps["motion"]})
        return r


def keyframe_cases(data_root: str, n: int, seed: int = 0):
    return ev.make_keyframe_cases(data_root, "test", n, seed)


def plan_keyframe_case(planner, case, seed: int, candidates: int = 1) -> dict:
    """One evaluator row (``gmd_ros.evaluate._plan_row`` via ``run_keyframe_task``) + timings."""
    proxy = TimingProxy(planner, None if candidates == 1 else candidates)
    row = ev.run_keyframe_task(proxy, [case], seed=seed)[0]
    row.update(proxy.timings[0])
    return row


def summarize_keyframes(rows) -> dict:
    s = ev.summarize_keyframes(rows)
    t = [r["total"] for r in rows if np.isfinite(r.get("stage2", np.nan))]  # rejected requests: no plan time
    s["latency_median"] = float(np.median(t)) if t else float("nan")
    return s


@dataclass
class GoalWorld:
    name: str
    sdf: object
    pairs: list


def goal_cases(n_pairs: int, body_radius: float, seed: int = 0, maps=None) -> list:
    """The given map yamls + one procedural map (``gmd_ros.evaluate``), ``n_pairs`` pairs split
    evenly over them, drawn with one rng (as ``map_eval``)."""
    worlds = []
    for m in (maps if maps is not None else [DEFAULT_MAP]):
        if os.path.isfile(m):
            worlds.append((os.path.basename(m), load_map(m)))
    worlds.append((f"procedural-{seed}", ev.procedural_map(seed)))
    rng = np.random.default_rng(seed)
    per = [n_pairs // len(worlds) + (1 if k < n_pairs % len(worlds) else 0) for k in range(len(worlds))]
    out = []
    for (name, grid), k in zip(worlds, per):
        if k > 0:
            sdf = SignedDistanceField.from_grid(grid, inflation=body_radius)
            out.append(GoalWorld(name, sdf, ev.sample_pairs(sdf, k, rng)))
    return out


def plan_goal_pair(planner, world: GoalWorld, pair, seed: int, candidates: int = 1,
                   duration: float = 6.0) -> dict:
    proxy = TimingProxy(planner)
    res = ev.evaluate_pairs(proxy, world.sdf, [pair], candidates, duration, seed)
    row = dict(res["rows"][0], world=world.name)
    row.update(proxy.timings[0])
    return row


def summarize_goals(rows) -> dict:
    if not rows:
        return {}
    n = len(rows)
    return dict(n=n, collisions=int(sum(r["collided"] for r in rows)),
                collision_share=float(sum(r["collided"] for r in rows) / n),
                reached_share=float(sum(r["reached"] for r in rows) / n),
                ok_share=float(sum(r["status"] == "OK" for r in rows) / n),
                median_goal_error=float(np.median([r["goal_error"] for r in rows])),
                latency_median=float(np.median([r["total"] for r in rows if np.isfinite(r.get("stage2", np.nan))]
                                               or [np.nan])))
