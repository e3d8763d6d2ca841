"""Levers on a plan's cost, each on its own against the code before them, in one run.

    . ./env.sh && python bench/latency_levers.py [--pairs 8] [--repeats 2] [--threads 2]
                                                  [--candidates 4 1] [--levers after cfg600 ...]
                                                  [--text-seeds 1001 1002]
                                                  [--json out.json]

Every lever is a planner on the same models with one change to the settings, against ``before``:
the switches of stage 2's classifier-free guidance interval and stage 1's shared path off, which
gives the outputs of the code before them exactly (its golden file); ``after`` is the settings as
configured.  Per lever, on bench/node_latency.py's requests (the map suite's short pairs, the
node's default request: 6 s, a map), with each of ``--candidates``:

* **time**: every request planned by every lever in turn (the order rotated per request), each
  ``--repeats`` times; the median over requests of (lever time / ``before`` time of the same request);
* **count**: denoiser rows per plan (candidates x classifier-free halves x averaged copies, summed
  over the steps) and FLOPs (``FlopCounterMode``), medians over the first 3 requests, and their ratio to ``before``;
* **quality on the maps**: OK plans, frames with a joint in an obstacle cell (bench/map_suite.py's
  measure on the raw grid), the goal error, the delivered body's figures
  (``gmd_ros.motion.plausibility``: peak yaw rate, fastest joint, bone-length spread, spine
  jitter) and the foot skating;
* **text following**: the pass rate of ``gmd_ros.text_checks`` on the delivered joints of text-only
  requests (node defaults, one prompt per behaviour of bench/text_following/data_phrasing.txt,
  ``--text-seeds``), and the spine jitter of the "stand" prompt's plans.

Prints the machine and the load beside the times (only the ratios compare: the load changes).
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import statistics
import sys
from dataclasses import replace

import _paths  # noqa: E402,F401 -- sys.path and HF_HUB_OFFLINE before the imports below

import numpy as np  # noqa: E402
import torch  # noqa: E402

import node_latency  # noqa: E402
import text_following  # noqa: E402
import where_time_goes  # noqa: E402
from machine import describe  # noqa: E402
from gmd_ros.diffusion.sampling import X0Averaging  # noqa: E402
from gmd_ros.planner import Planner  # noqa: E402
from gmd_ros.planning.settings import default_config_path, load_settings  # noqa: E402
from gmd_ros.types import MotionRequest  # noqa: E402


def _attr(group: str, **values):
    def apply(settings):
        for k, v in values.items():
            setattr(getattr(settings, group), k, v)
        return settings
    return apply


def _before(settings):
    """The switches as they were before the CFG interval and the shared stage-1 path (the golden
    outputs of that code, exactly)."""
    settings.stage2.cfg_min_t, settings.stage1.shared_route = 0, False
    settings.stage2.steps, settings.stage1.route_steps = 7, 6  # that code's chains, whatever the defaults now
    settings.stage2.spacing, settings.stage2.averaging = "even", X0Averaging(copies=2, below_t=600)
    return settings


def _on_before(change):
    return lambda settings: change(_before(settings))


# name -> (what it changes, settings -> settings)
LEVERS = {
    "after": ("the settings as configured", lambda s: s),
    "before": ("stage 2 CFG at every step, a stage-1 path per candidate (the code before)", _before),
    "cfg600": ("before + stage 2: classifier-free guidance only at t >= 600 (conditional alone below)",
               _on_before(_attr("stage2", cfg_min_t=600))),
    "cfg400": ("before + stage 2: classifier-free guidance only at t >= 400", _on_before(_attr("stage2", cfg_min_t=400))),
    "shared1": ("before + stage 1: one path for all candidates of a route-led goal",
                _on_before(_attr("stage1", shared_route=True))),
    "avg_off": ("before + stage 2: no averaged x0 (one prediction per step)",
                _on_before(_attr("stage2", averaging=X0Averaging()))),
    "steps6": ("before + stage 2: 6 steps instead of 7", _on_before(_attr("stage2", steps=6))),
    "steps5": ("before + stage 2: 5 steps instead of 7", _on_before(_attr("stage2", steps=5))),
    "s2_7_even": ("after + stage 2: 7 evenly spaced steps (the chain before the dense-at-high-noise one)",
                  _attr("stage2", steps=7, spacing="even")),
    "s2_4_even": ("after + stage 2: 4 evenly spaced steps", _attr("stage2", steps=4, spacing="even")),
    "s2_4_rquad": ("after + stage 2: 4 steps dense at high noise", _attr("stage2", steps=4, spacing="rquad")),
    "s2_3_rquad": ("after + stage 2: 3 steps dense at high noise", _attr("stage2", steps=3, spacing="rquad")),
    "s2_avg_off": ("after + stage 2: no averaged x0", _attr("stage2", averaging=X0Averaging())),
    "s2_avg_t0": ("after + stage 2: the averaged x0 at t = 0 too", _attr("stage2", averaging=X0Averaging(copies=2, below_t=600))),
    "s1_4": ("after + stage 1: a goal its route leads at most 4 steps instead of 6", _attr("stage1", route_steps=4)),
}
BASE = "before"


def planners(names):
    first = Planner.from_default(settings=load_settings(default_config_path()))
    first.warmup(num_candidates=4)
    out = {}
    for n in names:
        s = LEVERS[n][1](load_settings(default_config_path()))
        out[n] = Planner(first.traj_model, first.motion_model, s)
    return out


def counted(planner, req, sdf) -> dict:
    probe = where_time_goes.Probe()
    with probe.active():
        flops = probe.total_flops_by_stage(lambda: planner.plan(req, sdf=sdf))
    rows = sum(v for (_, k), v in probe.counts.items() if k == "forward rows")
    return dict(rows=rows, gflop=sum(flops.values()) / 1e9)


def map_figures(results) -> dict:
    ok = [(r, q) for r, q in results if r.ok]
    def med(key):
        v = [r.costs[key] for r, _ in ok if key in r.costs]
        return float(np.median(v)) if v else float("nan")
    return dict(ok=len(ok), plans=len(results), body_hits=sum(q["body_hits"] for _, q in results),
                goal_error=float(np.median([q["goal_error"] for _, q in ok])) if ok else float("nan"),
                peak_yaw_rate=med("peak_yaw_rate"), fastest_joint=med("fastest_joint"),
                bone_length_std=med("bone_length_std"), spine_jitter_deg=med("spine_jitter_deg"),
                foot_skating=med("foot_skating"), foot_skating_raw=med("foot_skating_raw"))


def text_figures(planner, prompts, seeds) -> dict:
    rows = text_following.run_model(planner, prompts, seeds, 6.0, 4, log=lambda *_: None)
    ok = sum(r["ok"] for r in rows)
    model_ok = sum(r["model"]["ok"] for r in rows)
    stand = []
    for b, p in prompts:
        if b != "stand":
            continue
        for seed in seeds:
            r = planner.plan(MotionRequest(text=p, duration=6.0, num_candidates=4, seed=int(seed)))
            if r.ok:
                stand.append(r.costs.get("spine_jitter_deg", float("nan")))
    return dict(text_pass=ok, text_model_pass=model_ok, text_plans=len(rows),
                stand_spine_jitter_deg=float(np.median(stand)) if stand else float("nan"))


def timed(ps, names, reqs, cand: int, repeats: int):
    """lever -> request -> [seconds], every request planned by every lever in turn (the order rotated
    per request and repeat); and the first repeat's (result, map quality) per lever."""
    times = collections.defaultdict(lambda: collections.defaultdict(list))
    results = collections.defaultdict(list)
    for rep in range(repeats):
        for k, (name, grid, sdf, req) in enumerate(reqs):
            req = replace(req, num_candidates=cand)
            turn = (k + rep) % len(names)
            for n in names[turn:] + names[:turn]:
                dt, r = node_latency.timed_plan(ps[n], req, sdf)
                times[n][k].append(dt)
                if rep == 0:
                    results[n].append((r, node_latency.quality(r, grid, req.goal)))
    return times, results


def ratios(times, n: str) -> tuple:
    """(median over requests of lever n's median seconds, median over requests of n / BASE)."""
    med = {k: statistics.median(v) for k, v in times[n].items()}
    base = {k: statistics.median(v) for k, v in times[BASE].items()}
    return statistics.median(med.values()), statistics.median(med[k] / base[k] for k in med)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--candidates", type=int, nargs="+", default=[4, 1], help="timed; the quality from the first")
    ap.add_argument("--levers", nargs="+", default=["after", "cfg600", "shared1"])
    ap.add_argument("--text-seeds", type=int, nargs="*", default=[1001, 1002])
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    torch.set_num_threads(args.threads)
    names = [BASE] + [n for n in args.levers if n != BASE]
    ps = planners(names)
    reqs = node_latency.requests(ps[BASE], args.pairs)
    for n in names:  # each planner's first plans build its chains and the kernels of its shapes
        for cand in args.candidates:
            ps[n].plan(replace(reqs[0][3], num_candidates=cand), sdf=reqs[0][2])
    load0 = os.getloadavg()[0]
    timing, results = {}, None
    for cand in args.candidates:
        timing[cand], res = timed(ps, names, reqs, cand, args.repeats)
        results = results or res
    load1 = os.getloadavg()[0]
    counts = {n: [counted(ps[n], replace(req, num_candidates=args.candidates[0]), sdf) for _, _, sdf, req in reqs[:3]]
              for n in names}
    prompts, seen = [], set()
    for b, p in text_following.read_prompts(text_following.DATA_PHRASING):
        if b not in seen:
            seen.add(b)
            prompts.append((b, p))
    text = {n: text_figures(ps[n], prompts, args.text_seeds) for n in names} if args.text_seeds else {}
    out = {}
    for n in names:
        c = {key: statistics.median(x[key] for x in counts[n]) for key in ("rows", "gflop")}
        cb = {key: statistics.median(x[key] for x in counts[BASE]) for key in ("rows", "gflop")}
        t = {cand: ratios(timing[cand], n) for cand in args.candidates}
        out[n] = dict(change=LEVERS[n][0], seconds={c_: v[0] for c_, v in t.items()},
                      time_ratio={c_: v[1] for c_, v in t.items()},
                      rows=c["rows"], rows_ratio=c["rows"] / cb["rows"], gflop=c["gflop"],
                      gflop_ratio=c["gflop"] / cb["gflop"], **map_figures(results[n]), **text.get(n, {}))
    machine = (f"{describe()}, torch {torch.__version__}, {args.threads} threads, load average {load0:.2f} "
               f"before / {load1:.2f} after the timed plans")
    cands = args.candidates
    print(f"# Levers, one run ({machine}); {len(reqs)} requests x {args.repeats} repeats, interleaved; "
          f"6 s, a map; quality with {cands[0]} candidates")
    print()
    print("| lever | change | " + " | ".join(f"{c_} cand.: median s, / {BASE}" for c_ in cands) +
          f" | rows (/ {BASE}) | GFLOP (/ {BASE}) | OK | joint-in-obstacle frames | goal error m | peak yaw rate | "
          "fastest joint | bone std | spine jitter deg | skating | text pass (model alone) | stand jitter deg |")
    print("|" + "---|" * (15 + len(cands)))
    for n, d in out.items():
        tcols = " | ".join(f"{d['seconds'][c_]:.3f}, {d['time_ratio'][c_]:.2f}" for c_ in cands)
        print(f"| {n} | {d['change']} | {tcols} | {d['rows']:.0f} ({d['rows_ratio']:.2f}) | "
              f"{d['gflop']:.1f} ({d['gflop_ratio']:.2f}) | {d['ok']}/{d['plans']} | "
              f"{d['body_hits']} | {d['goal_error']:.3f} | {d['peak_yaw_rate']:.2f} | {d['fastest_joint']:.2f} | "
              f"{d['bone_length_std']:.4f} | {d['spine_jitter_deg']:.2f} | {d['foot_skating']:.3f} | "
              f"{d.get('text_pass', 0)}/{d.get('text_plans', 0)} ({d.get('text_model_pass', 0)}) | "
              f"{d.get('stand_spine_jitter_deg', float('nan')):.2f} |")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(machine=machine, levers=out), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
