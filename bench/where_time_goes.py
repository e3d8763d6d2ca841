"""Where a plan's time goes at the node's defaults: per stage, time, denoiser evaluations, forward and
backward passes, FLOPs, the achieved rate against this CPU's matmul rate, and the time not in torch ops.

    . ./env.sh && python bench/where_time_goes.py [--pairs 6] [--repeats 2] [--threads 2]
                                                   [--candidates 4 1] [--json out.json]

The requests are bench/node_latency.py's (the map suite's short pairs on its maps, the node's default
request: 4 candidates, 6 s, goal heading, the inflated SDF).  Per candidate count:

* **time**: medians over ``--pairs`` x ``--repeats`` plans of ``Planner.plan`` (no instrumentation),
  split by the planner's own ``timings`` (stage1, stage2, select + clean-up + rotations) and the time
  of ``split_request`` (the route and the pieces); "other" is the rest of ``plan``.
* **evaluations**: denoiser calls (``GMDModel.predict_x0``) and the rows they ran (candidates x
  classifier-free halves x averaged copies), and the backward passes (``torch.autograd.grad``:
  through the denoiser for dense guidance, through the goal only for guidance w.r.t. x0).
* **FLOPs**: ``torch.utils.flop_counter.FlopCounterMode`` over one plan of each request, split into
  the denoiser's forwards, the guidance backward passes and everything else.
* **rate**: FLOPs / the stage's median time, against the matmul rate measured here (square float32
  ``torch.mm`` at the same thread count).
* **not in torch ops**: the stage's median time minus the self time of its ``aten::`` ops under
  ``torch.profiler`` (Python, the dispatcher and the profiler's own cost per op).

Timings are disturbed by the machine's load: the load average and the CPU are printed beside them.
"""
from __future__ import annotations

import argparse
import bisect
import contextlib
import json
import os
import statistics
import sys
import time
from dataclasses import replace

import _paths  # noqa: E402,F401 -- sys.path and HF_HUB_OFFLINE before the imports below

import torch  # noqa: E402
from torch.utils.flop_counter import FlopCounterMode  # noqa: E402

import node_latency  # noqa: E402
from machine import describe  # noqa: E402
from gmd_ros import planner as planner_module  # noqa: E402
from gmd_ros.diffusion import sampling  # noqa: E402
from gmd_ros.models.checkpoint import GMDModel  # noqa: E402
from gmd_ros.planner import Planner  # noqa: E402
from gmd_ros.planning import stages  # noqa: E402
from gmd_ros.planning.settings import default_config_path, load_settings  # noqa: E402

STAGES = ("route", "trajectory", "motion", "selection", "other")


def matmul_rate(threads: int, n: int = 1024, repeats: int = 15) -> float:
    """GFLOP/s of a square float32 ``torch.mm`` (n x n) at ``threads``: the median of ``repeats``."""
    torch.set_num_threads(threads)
    a, b = torch.randn(n, n), torch.randn(n, n)
    for _ in range(3):
        a @ b
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        a @ b
        ts.append(time.perf_counter() - t0)
    return 2 * n ** 3 / statistics.median(ts) / 1e9


class Probe:
    """Counts, while active, the denoiser calls and rows per model kind and the backward passes, and
    (with a FlopCounterMode) the FLOPs inside each."""

    def __init__(self):
        self.flops = None  # a FlopCounterMode, or None
        self.stage = "other"
        self.counts = {}
        self.listeners = []  # called with the new stage before each switch

    def switch(self, stage: str) -> None:
        for f in self.listeners:
            f(stage)
        self.stage = stage

    def _add(self, key, n=1):
        k = (self.stage, key)
        self.counts[k] = self.counts.get(k, 0) + n

    def _flops(self):
        return self.flops.get_total_flops() if self.flops is not None else 0

    @contextlib.contextmanager
    def active(self):
        orig_predict, orig_grad = GMDModel.predict_x0, torch.autograd.grad
        orig_runs = stages.TrajectoryStage.run, stages.MotionStage.run
        orig_select, orig_result, orig_split = planner_module.select, planner_module.to_result, planner_module.split_request
        probe = self

        def predict_x0(model, x_t, *a, **kw):
            f0 = probe._flops()
            out = orig_predict(model, x_t, *a, **kw)
            probe._add("forward calls")
            text_emb = a[1] if len(a) > 1 else kw.get("text_emb")
            guidance = a[2] if len(a) > 2 else kw.get("guidance", 2.5)
            halves = 1 if text_emb is None or guidance is None or guidance == 1.0 else 2
            probe._add("forward rows", x_t.shape[0] * halves)
            probe._add("forward flops", probe._flops() - f0)
            return out

        def grad(outputs, inputs, *a, **kw):
            f0 = probe._flops()
            out = orig_grad(outputs, inputs, *a, **kw)
            probe._add("backward passes")
            probe._add("backward flops", probe._flops() - f0)
            return out

        def staged(name, fn):
            def run(*a, **kw):
                before = probe.stage
                probe.switch(name)
                try:
                    return fn(*a, **kw)
                finally:
                    probe.switch(before)
            return run

        GMDModel.predict_x0 = predict_x0
        sampling.torch.autograd.grad = grad
        stages.TrajectoryStage.run = staged("trajectory", orig_runs[0])
        stages.MotionStage.run = staged("motion", orig_runs[1])
        planner_module.select = staged("selection", orig_select)
        planner_module.to_result = staged("selection", orig_result)
        planner_module.split_request = staged("route", orig_split)
        try:
            yield self
        finally:
            GMDModel.predict_x0 = orig_predict
            sampling.torch.autograd.grad = orig_grad
            stages.TrajectoryStage.run, stages.MotionStage.run = orig_runs
            planner_module.select, planner_module.to_result = orig_select, orig_result
            planner_module.split_request = orig_split

    def total_flops_by_stage(self, plan):
        """Run ``plan()`` under a FlopCounterMode with the stage's FLOPs recorded at each switch."""
        per = {}
        mode = FlopCounterMode(display=False)
        self.flops = mode
        last = [0, "other"]

        def book(stage=None):
            now = mode.get_total_flops()
            per[last[1]] = per.get(last[1], 0) + now - last[0]
            last[0] = now
            if stage is not None:
                last[1] = stage

        self.listeners.append(book)
        try:
            with mode:
                plan()
            book()
        finally:
            self.listeners.remove(book)
            self.flops = None
        return per


def stage_times(result, route_s: float) -> dict:
    t = result.timings
    sel = t.get("select", 0.0) + t.get("cleanup", 0.0) + t.get("rotations", 0.0)
    known = t.get("stage1", 0.0) + t.get("stage2", 0.0) + sel + route_s
    return dict(route=route_s, trajectory=t.get("stage1", 0.0), motion=t.get("stage2", 0.0), selection=sel,
                other=max(0.0, t.get("total", 0.0) - known), total=t.get("total", 0.0))


def timed_plans(planner, reqs, cand: int, repeats: int) -> list:
    """Per plan: the stage times (the route timed around ``split_request``)."""
    rows = []
    orig_split = planner_module.split_request
    spent = [0.0]

    def split(*a, **kw):
        t0 = time.perf_counter()
        try:
            return orig_split(*a, **kw)
        finally:
            spent[0] += time.perf_counter() - t0

    planner_module.split_request = split
    try:
        for _ in range(repeats):
            for _, _, sdf, req in reqs:
                spent[0] = 0.0
                r = planner.plan(replace(req, num_candidates=cand), sdf=sdf)
                rows.append(dict(stage_times(r, spent[0]), ok=r.ok))
    finally:
        planner_module.split_request = orig_split
    return rows


def _mark(stage: str) -> None:
    """A zero-length profiler event named after the stage about to run: its start on the profiler's clock."""
    with torch.profiler.record_function("stage:" + stage):
        pass


def op_time_by_stage(planner, reqs, cand: int) -> tuple:
    """(median per-plan self time of the aten ops per stage, median per-plan profiled wall time per stage) (s)."""
    probe = Probe()
    probe.listeners.append(_mark)
    per_plan = []
    with probe.active():
        for _, _, sdf, req in reqs:
            with torch.profiler.profile(activities=[torch.profiler.ProfilerActivity.CPU]) as prof:
                _mark("other")
                planner.plan(replace(req, num_candidates=cand), sdf=sdf)
                _mark("other")
            per_plan.append(_attribute(prof))
    ops = {s: statistics.median(p[0].get(s, 0.0) for p in per_plan) for s in STAGES}
    wall = {s: statistics.median(p[1].get(s, 0.0) for p in per_plan) for s in STAGES}
    return ops, wall


def _attribute(prof) -> tuple:
    """Self time of every aten op (s) by the stage marked last before its start, and each stage's wall time."""
    events = list(prof.events())
    marks = sorted((e.time_range.start, e.name[len("stage:"):]) for e in events if e.name.startswith("stage:"))
    walls = {}
    for (t0, s), (t1, _) in zip(marks, marks[1:]):
        walls[s] = walls.get(s, 0.0) + (t1 - t0) / 1e6
    starts = [m[0] for m in marks]
    ops = {}
    for e in events:
        if not e.name.startswith("aten::"):
            continue
        k = max(0, bisect.bisect_right(starts, e.time_range.start) - 1)
        s = marks[k][1]
        ops[s] = ops.get(s, 0.0) + e.self_cpu_time_total / 1e6
    return ops, walls


def counts_and_flops(planner, reqs, cand: int) -> dict:
    """Per stage, medians over the requests of one plan each: denoiser calls and rows, backward passes,
    forward/backward/other FLOPs."""
    per = []
    for _, _, sdf, req in reqs:
        probe = Probe()
        with probe.active():
            flops = probe.total_flops_by_stage(lambda: planner.plan(replace(req, num_candidates=cand), sdf=sdf))
        row = {}
        for s in STAGES:
            c = {k: v for (st, k), v in probe.counts.items() if st == s}
            fwd, bwd = c.get("forward flops", 0), c.get("backward flops", 0)
            row[s] = dict(calls=c.get("forward calls", 0), rows=c.get("forward rows", 0),
                          backward=c.get("backward passes", 0), flops=flops.get(s, 0),
                          forward_flops=fwd, backward_flops=bwd, other_flops=flops.get(s, 0) - fwd - bwd)
        per.append(row)
    return {s: {k: statistics.median(p[s][k] for p in per) for k in per[0][s]} for s in STAGES}


def profile(planner, reqs, cand: int, repeats: int, rate: float) -> dict:
    times = timed_plans(planner, reqs, cand, repeats)
    med = {s: statistics.median(r[s] for r in times) for s in STAGES + ("total",)}
    counts = counts_and_flops(planner, reqs, cand)
    ops, prof_wall = op_time_by_stage(planner, reqs, cand)
    out = dict(candidates=cand, plans=len(times), ok=sum(r["ok"] for r in times), median_total=med["total"],
               p90_total=sorted(r["total"] for r in times)[int(0.9 * (len(times) - 1))], stages={})
    for s in STAGES:
        c = counts[s]
        gflops = c["flops"] / 1e9
        out["stages"][s] = dict(seconds=med[s], **c, gflop=gflops,
                                gflops_per_s=gflops / med[s] if med[s] > 0 else 0.0,
                                share_of_matmul=(gflops / med[s] / rate) if med[s] > 0 else 0.0,
                                op_seconds=ops[s], profiled_seconds=prof_wall[s],
                                not_in_ops=max(0.0, prof_wall[s] - ops[s]))
    return out


def markdown(prof: dict, rate: float, machine: str) -> str:
    lines = [f"{prof['candidates']} candidate(s): median {prof['median_total']:.3f} s, p90 {prof['p90_total']:.3f} s "
             f"({prof['ok']}/{prof['plans']} OK); {machine}; matmul {rate:.0f} GFLOP/s", "",
             "| stage | median s | denoiser calls | rows | backward passes | GFLOP | of which forward / backward / other "
             "| GFLOP/s | of matmul | op self s (profiled) | profiled s | not in ops s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for s, d in prof["stages"].items():
        lines.append(f"| {s} | {d['seconds']:.3f} | {d['calls']:.0f} | {d['rows']:.0f} | {d['backward']:.0f} | "
                     f"{d['gflop']:.2f} | {d['forward_flops'] / 1e9:.2f} / {d['backward_flops'] / 1e9:.2f} / "
                     f"{d['other_flops'] / 1e9:.2f} | {d['gflops_per_s']:.0f} | {100 * d['share_of_matmul']:.0f} % | "
                     f"{d['op_seconds']:.3f} | {d['profiled_seconds']:.3f} | {d['not_in_ops']:.3f} |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=6)
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--candidates", type=int, nargs="+", default=[4, 1])
    ap.add_argument("--json", help="also write the figures here")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    planner = Planner.from_default(settings=load_settings(default_config_path()))
    planner.warmup(num_candidates=4)
    reqs = node_latency.requests(planner, args.pairs)
    load0 = os.getloadavg()[0]
    rate = matmul_rate(args.threads)
    profs = [profile(planner, reqs, c, args.repeats, rate) for c in args.candidates]
    machine = (f"{describe()}, torch {torch.__version__}, {args.threads} threads, "
               f"load average {load0:.2f} before / {os.getloadavg()[0]:.2f} after")
    for p in profs:
        print(markdown(p, rate, machine))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(machine=machine, matmul_gflops=rate, profiles=profs), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
