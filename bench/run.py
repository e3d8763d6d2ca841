"""gmd_ros benchmark suite: latency, scaling, Table 3 ablation, memory, FLOPs.

    PYTHONPATH=. HF_HUB_OFFLINE=1 python bench/run.py            # full, <= 15 min on 2 cores
    PYTHONPATH=. HF_HUB_OFFLINE=1 python bench/run.py --quick    # about a minute

Measures, in one process and one run (so medians and ratios are comparable):

* latency per plan (median of >= 10 plans, split stage1 / stage2 / select / total) at the default
  fast settings (``config/planner.yaml``) and at the published schedule (1000 + 1000 DDPM steps,
  guidance every step; everything else unchanged), with the ratio, and the quality of both on the
  same requests: keyframe task (Avg. / Loc. / Traj. err, foot skating) and goal task on maps
  (collisions, goal reached).  The published schedule gets as many plans as its time budget
  allows (the output says how many); when none fit, its latency is *extrapolated* from the
  measured per-step costs and labelled so.
* scaling: latency against frames (60/120/196), steps (10/20/50/100 measured, 1000 extrapolated
  from the fitted per-step slope, plus the measured published point when there is one),
  candidates (1/4/16), and SDF conversion time against map size (100x100 .. 4000x4000 cells).
* the paper's Table 3 ablation on the keyframe task (held-out motions of ``data/synth``):
  single vs two stage, several tau, no p2p, dense propagation off, emphasis projection off (only
  with a motion model trained without projection: ``--noproj-model``; otherwise "n/a").
* peak RSS of a planning process (a child process, psutil sampled in a thread, and ru_maxrss).
* FLOPs per plan (torch.utils.flop_counter: matmul/conv/bmm only) against the float32 matmul rate
  measured in the same run (2048x2048 loop): the achieved fraction.
* when the default misses the 1 s target: a sweep over cheaper step/candidate settings with their
  quality, and the fastest setting whose quality stays at the default's level.

Writes ``bench/results/*.csv``, ``bench/results/latency.png``, ``bench/results/results.json`` and
``docs/benchmarks.md`` (``--quick`` writes to ``bench/results/quick/`` and leaves the doc alone
unless ``--doc`` is given).

Models: ``--model-dir`` (default: the embedded models/), or ``--trajectory-model`` /
``--motion-model`` files, or ``--random-weights`` (randomly initialised models of the default sizes
from config/train_*.yaml: latency, FLOPs and memory are valid, quality is not), or ``--tiny``
(tiny random models: a smoke test of this script).
"""
from __future__ import annotations

import argparse
import contextlib
import csv
import datetime as _dt
import json
import math
import os
import platform
import resource
import statistics
import subprocess
import sys
import threading
import time
from dataclasses import asdict, dataclass, field, fields, replace
from typing import Optional

from _paths import HERE, ROOT  # noqa: E402,F401 -- sys.path and HF_HUB_OFFLINE before the imports below
from machine import cpu_model  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from gmd_ros.maps import MapSettings  # noqa: E402
from gmd_ros.planner import Planner, PlannerSettings, load_settings  # noqa: E402
from gmd_ros.planning.settings import fixed_steps  # noqa: E402
from gmd_ros.types import MotionRequest, Pose2D  # noqa: E402

import keyframe_task as kt  # noqa: E402

PUBLISHED_GPU_SECONDS = 110.0   # GMD as published, per sample, data-centre GPU (paper / facts file)
TARGET_LATENCY = 1.0            # s per plan on 2 CPU cores
TARGET_SPEEDUP = 100.0          # against the published schedule
TARGET_LATENCY_ONE = 0.4        # s per plan with 1 candidate, a goal on a map
STAGES = ("stage1", "stage2", "select", "cleanup", "total", "cpu")  # cpu: process CPU time per plan, all threads
SEED = 1000                     # request i of a set is planned with seed SEED + i in every setting


def sampler_only(ov: dict) -> dict:
    """Settings overrides with ``keyframe_snap`` off: the sampler's own keyframe error (with the
    snap every row's is 0), as gmd_ros.evaluate measures its Table 3 rows."""
    return {"post.keyframe_snap": False, **ov}


# ------------------------------------------------------------------------------------ utilities
T_START = time.perf_counter()


def _busy_seconds():
    """(machine busy CPU-seconds, this process + its children's CPU-seconds)."""
    import psutil
    c = psutil.cpu_times()
    busy = sum(getattr(c, k, 0.0) for k in ("user", "nice", "system", "irq", "softirq", "steal"))
    t = os.times()
    return busy, t.user + t.system + t.children_user + t.children_system


BUSY_START = _busy_seconds()


def elapsed() -> float:
    return time.perf_counter() - T_START


def log(msg: str) -> None:
    print(f"[{elapsed():6.1f}s] {msg}", flush=True)


def median(xs):
    xs = [x for x in xs if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(statistics.median(xs)) if xs else float("nan")


def fmt(v, nd=3):
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        v = float(v)
        if math.isnan(v):
            return "n/a"
        if math.isinf(v):
            return "inf"
        a = abs(v)
        if a != 0 and (a >= 1e5 or a < 10 ** (-nd)):
            return f"{v:.3g}"
        return f"{v:.{nd}f}"
    return str(v)


def md_table(rows, cols, headers=None, nd=3) -> str:
    headers = headers or cols
    out = ["| " + " | ".join(headers) + " |", "|" + "|".join("---" for _ in cols) + "|"]
    for r in rows:
        out.append("| " + " | ".join(fmt(r.get(c), nd) for c in cols) + " |")
    return "\n".join(out)


def write_csv(path, rows, cols=None):
    if not rows:
        return
    cols = cols or list(dict.fromkeys(k for r in rows for k in r))
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (float(v) if isinstance(v, np.floating) else v) for k, v in r.items() if k in cols})


# ------------------------------------------------------------------------------------ machine
def machine_info(threads: int) -> dict:
    import psutil

    model = cpu_model()
    busy = psutil.cpu_percent(interval=1.0)
    others = []
    me = os.getpid()
    for p in psutil.process_iter(["pid", "cmdline", "cpu_percent"]):
        try:
            if p.info["pid"] == me:
                continue
            c = p.cpu_percent(interval=None)
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            continue
        others.append(p)
    time.sleep(0.5)
    heavy = []
    for p in others:
        try:
            c = p.cpu_percent(interval=None)
            if c > 20:
                cmd = " ".join(" ".join(p.cmdline()[:4]).split())[:80]
                heavy.append(f"{cmd} ({c:.0f}%)")
        except (psutil.NoSuchProcess, psutil.AccessDenied):
            pass
    return {
        "date": _dt.datetime.now().strftime("%Y-%m-%d %H:%M:%S"),
        "cpu": model,
        "cores (os.cpu_count)": os.cpu_count(),
        "cores usable (affinity)": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "torch": torch.__version__,
        "torch threads": torch.get_num_threads(),
        "torch interop threads": torch.get_num_interop_threads(),
        "numpy": np.__version__,
        "python": platform.python_version(),
        "memory GiB": round(psutil.virtual_memory().total / 2 ** 30, 1),
        "CPU busy before the run (%)": busy,
        "other busy processes": "; ".join(heavy) if heavy else "none",
        "load average (1 min)": os.getloadavg()[0],
    }


def matmul_rate(seconds: float = 2.0, n: int = 2048) -> dict:
    a = torch.randn(n, n)
    b = torch.randn(n, n)
    for _ in range(2):
        torch.mm(a, b)
    reps, t0 = 0, time.perf_counter()
    times = []
    while time.perf_counter() - t0 < seconds or reps < 3:
        t = time.perf_counter()
        torch.mm(a, b)
        times.append(time.perf_counter() - t)
        reps += 1
    flop = 2.0 * n ** 3
    return {"n": n, "reps": reps, "median_s": median(times), "gflops_median": flop / median(times) / 1e9,
            "gflops_best": flop / min(times) / 1e9}


# ------------------------------------------------------------------------------------ models
def load_models(args):
    """(traj, motion, noproj_motion or None, provenance dict)."""
    from gmd_ros.models.checkpoint import build_model, load_model

    prov = {}
    noproj = None
    if args.tiny:
        from gmd_ros.models.tiny import tiny_motion_model, tiny_trajectory_model
        traj, motion = tiny_trajectory_model(), tiny_motion_model()
        noproj = tiny_motion_model(projection=False)
        prov["weights"] = "TINY RANDOM models (gmd_ros/models/tiny.py): smoke test only, no number here means anything"
        prov["kind"] = "tiny"
    elif args.random_weights:
        from gmd_ros.train import load_config
        mean = torch.from_numpy(np.load(os.path.join(args.data, "Mean.npy"))).float()
        std = torch.from_numpy(np.load(os.path.join(args.data, "Std.npy"))).float()
        torch.manual_seed(0)
        traj = build_model(load_config(os.path.join(ROOT, "config/train_trajectory.yaml")).model_config(), mean, std)
        motion = build_model(load_config(os.path.join(ROOT, "config/train_motion.yaml")).model_config(), mean, std)
        prov["weights"] = ("RANDOMLY INITIALISED models of the default sizes (config/train_*.yaml): latency, "
                           "FLOPs and memory are valid; every quality number is meaningless")
        prov["kind"] = "random"
    else:
        from gmd_ros.models.loading import ModelSettings, load_checked, model_dir
        d, names = model_dir(folder=args.model_dir), ModelSettings()
        tp = args.trajectory_model or os.path.join(d, names.trajectory_file)
        mp = args.motion_model or os.path.join(d, names.motion_file)
        for p in (tp, mp):
            if not os.path.isfile(p):
                raise SystemExit(f"model file {p} not found (train first, or use --random-weights / --tiny)")
        def _load(p, kind):
            if p.endswith(".pt"):  # a training state (intermediate checkpoint): EMA weights
                m, _ = __import__("gmd_ros.evaluate", fromlist=["x"]).model_from_training_state(p, args.data)
                return m
            return load_checked(p, kind)
        traj, motion = _load(tp, "trajectory"), _load(mp, "motion")
        for k, p, m in (("trajectory", tp, traj), ("motion", mp, motion)):
            st = os.stat(p)
            info = getattr(m.config, "info", {}) or {}
            prov[f"{k} model"] = (f"{os.path.relpath(p, ROOT) if p.startswith(ROOT) else p} "
                                  f"({st.st_size / 2 ** 20:.1f} MB, {m.num_parameters() / 1e6:.2f} M params, "
                                  f"written {_dt.datetime.fromtimestamp(st.st_mtime):%Y-%m-%d %H:%M}"
                                  + (f", info {json.dumps(info, sort_keys=True)[:200]}" if info else "") + ")")
        prov["weights"] = args.weights_label or "trained checkpoints"
        prov["kind"] = "trained"
    if args.noproj_model:
        noproj = load_model(args.noproj_model)
        if noproj.projection is not None:
            raise SystemExit(f"{args.noproj_model} was trained WITH emphasis projection")
        prov["no-projection motion model"] = args.noproj_model
    for k, m in (("trajectory", traj), ("motion", motion)):
        u = m.config.unet
        prov[f"{k} architecture"] = (f"widths {list(u.widths)}, emb {u.emb_dim}, time mlp {u.time_mlp_dim}, "
                                     f"text {m.config.text_encoder}, {m.num_parameters() / 1e6:.2f} M params")
    return traj, motion, noproj, prov


# ------------------------------------------------------------------------------------ planning runs
class Runner:
    """Builds planners for setting overrides and caches per-(settings, task, case) results, so the
    same plan is never run twice across sections (e.g. the ablation's default row is the latency
    section's default run on the same requests)."""

    def __init__(self, traj, motion, base, noproj=None):
        self.traj, self.motion, self.base, self.noproj = traj, motion, base, noproj
        self._planners = {}
        self.cache = {}

    @staticmethod
    def key(ov: dict):
        return tuple(sorted(ov.items()))

    def planner(self, ov: dict):
        k = self.key(ov)
        if k not in self._planners:
            ov2 = dict(ov)
            use_noproj = ov2.pop("_noproj", False)
            s = self.base.updated(ov2)
            motion = self.noproj if use_noproj else self.motion
            if use_noproj:
                s = s.updated({"ablation.emphasis_projection": False})
            self._planners[k] = Planner(self.traj if s.ablation.two_stage else None, motion, s)
        return self._planners[k]

    def keyframe(self, ov, cases, candidates=1, idx=None):
        """Case ``i`` of the full list always gets seed ``SEED + i``: pass a prefix of that list, or
        the cases with their indices ``idx`` in it."""
        p = self.planner(ov)
        rows = []
        for i, c in zip(idx if idx is not None else range(len(cases)), cases):
            ck = ("kf", self.key(ov), candidates, c.name, SEED + i)
            if ck not in self.cache:
                self.cache[ck] = kt.plan_keyframe_case(p, c, SEED + i, candidates)
            rows.append(self.cache[ck])
        return dict(rows=rows, summary=kt.summarize_keyframes(rows), cases=list(cases))

    def goal(self, ov, worlds, candidates=1):
        p = self.planner(ov)
        rows = []
        for w in worlds:
            for j, pair in enumerate(w.pairs):
                ck = ("goal", self.key(ov), candidates, w.name, j)
                if ck not in self.cache:
                    self.cache[ck] = kt.plan_goal_pair(p, w, pair, SEED + j, candidates)
                rows.append(self.cache[ck])
        return dict(rows=rows, summary=kt.summarize_goals(rows))

    def time_request(self, ov, req, sdf, reps):
        p = self.planner(ov)
        out = []
        for k in range(reps):
            c0 = time.process_time()
            r = p.plan(replace(req, seed=(req.seed or 0) + k), sdf=sdf)
            cpu = time.process_time() - c0
            out.append({s: float(r.timings.get(s, float("nan"))) for s in STAGES if s != "cpu"}
                       | {"cpu": cpu, "status": r.status.name})
        return out


def steps_label(rows) -> str:
    """The denoising steps the rows' plans ran per stage (a range where requests differ): "5-6+10"."""
    def span(key):
        n = sorted({int(r[key]) for r in timed(rows) if r.get(key)})
        return "?" if not n else str(n[0]) if n[0] == n[-1] else f"{n[0]}-{n[-1]}"
    return f"{span('steps1')}+{span('steps2')}"


def timed(rows):
    """Rows of plans that ran both stages' sampling (a request the planner rejects has no stage times)."""
    return [r for r in rows if isinstance(r.get("stage2"), float) and not math.isnan(r["stage2"])]


def stage_medians(rows) -> dict:
    rows = timed(rows)
    return {s: median([r.get(s) for r in rows]) for s in STAGES}


def goal_subset(worlds, n):
    """The first ``n`` pairs over the worlds, round-robin (same request objects)."""
    picked = {w.name: [] for w in worlds}
    k, idx = 0, [0] * len(worlds)
    while k < n and any(idx[i] < len(w.pairs) for i, w in enumerate(worlds)):
        for i, w in enumerate(worlds):
            if k < n and idx[i] < len(w.pairs):
                picked[w.name].append(w.pairs[idx[i]])
                idx[i] += 1
                k += 1
    return [kt.GoalWorld(w.name, w.sdf, picked[w.name]) for w in worlds if picked[w.name]]


# ------------------------------------------------------------------------------------ sections
def quality_row(label, kf=None, goal=None, extra=None):
    r = {"setting": label}
    if kf:
        s = kf["summary"]
        r.update(kf_plans=s["samples"], avg_err=s["avg_err"], loc_err_20=s["loc_err_20"], loc_err_50=s["loc_err_50"],
                 traj_err_20=s["traj_err_20"], traj_err_50=s["traj_err_50"], skating=s["foot_skating"],
                 gt_skating=kt.ev.ground_truth_row(kf["cases"])["foot_skating"],
                 retimed=s["retimed"], rejected=s["rejected"])
    if goal:
        s = goal["summary"]
        r.update(goal_plans=s["n"], collisions=s["collisions"], collision_share=s["collision_share"],
                 reached_20cm=s["reached_share"], goal_ok=s["ok_share"], median_goal_err=s["median_goal_error"])
    if extra:
        r.update(extra)
    return r


def sdf_scaling(sizes, reps_small=3, reps_large=1):
    import planner_eval as pe
    from gmd_ros.maps import OccupancyGrid, SignedDistanceField

    rows = []
    for n in sizes:
        rng = np.random.default_rng(n)
        a = np.zeros((n, n), np.int8)
        a[:2], a[-2:], a[:, :2], a[:, -2:] = 100, 100, 100, 100
        # boxes covering ~10 % of the cells at every size
        for _ in range(max(4, n // 25)):
            cx, cy = rng.integers(0, n, 2)
            w, h = rng.integers(1, max(2, n // 20), 2)
            a[max(0, cy - h):cy + h, max(0, cx - w):cx + w] = 100
        g = OccupancyGrid.from_array(a, 0.05, Pose2D(0.0, 0.0, 0.0))
        ts = []
        for _ in range(reps_small if n <= 1000 else reps_large):
            t0 = time.perf_counter()
            SignedDistanceField.from_grid(g, inflation=0.25)
            ts.append(time.perf_counter() - t0)
        rows.append({"cells": f"{n}x{n}", "n_cells": n * n, "map_m": f"{n * 0.05:.0f}x{n * 0.05:.0f}",
                     "occupied_share": float((a >= 65).mean()), "reps": len(ts), "median_s": median(ts),
                     "ns_per_cell": median(ts) / (n * n) * 1e9})
        log(f"SDF {n}x{n}: {median(ts) * 1000:.1f} ms")
    return rows


def count_flops(planner, req, sdf=None) -> float:
    from torch.utils.flop_counter import FlopCounterMode

    fc = FlopCounterMode(display=False)
    with fc:
        planner.plan(req, sdf=sdf)
    return float(fc.get_total_flops())


# ------------------------------------------------------------------------------------ RSS child
def rss_child(spec: dict) -> None:
    """Runs in a fresh process: load the models, plan, report RSS (sampled) and ru_maxrss."""
    import psutil

    proc = psutil.Process()
    torch.set_num_threads(spec["threads"])
    out = {"rss_after_import_mb": proc.memory_info().rss / 2 ** 20}
    ns = argparse.Namespace(**spec["model_args"])
    traj, motion, _, _ = load_models(ns)
    settings = load_settings(spec["config"])
    planner = Planner(traj, motion, settings)
    out["rss_after_load_mb"] = proc.memory_info().rss / 2 ** 20
    peak = [0]
    stop = threading.Event()

    def sample():
        while not stop.is_set():
            peak[0] = max(peak[0], proc.memory_info().rss)
            time.sleep(0.002)

    rows = []
    for cfg in spec["configs"]:
        req = MotionRequest(text="a person walks forward", start=Pose2D(0, 0, 0), goal=Pose2D(2.0, 0.5, 0.0),
                            duration=cfg["frames"] / 20.0, num_candidates=cfg["candidates"], seed=0)
        planner.plan(replace(req, duration=3.0, num_candidates=1))  # warm (text encoder etc.)
        peak[0] = proc.memory_info().rss
        before = peak[0]
        stop.clear()
        th = threading.Thread(target=sample, daemon=True)
        th.start()
        t0 = time.perf_counter()
        r = planner.plan(req)
        dt = time.perf_counter() - t0
        stop.set()
        th.join()
        rows.append(dict(cfg, rss_before_plan_mb=before / 2 ** 20, peak_rss_during_plan_mb=peak[0] / 2 ** 20,
                         status=r.status.name, seconds=dt))
    out["configs"] = rows
    out["ru_maxrss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    print("RSSJSON " + json.dumps(out), flush=True)


def run_rss(args, configs) -> dict:
    spec = {"threads": args.threads, "config": args.config, "configs": configs,
            "model_args": {k: getattr(args, k) for k in ("tiny", "random_weights", "model_dir", "trajectory_model",
                                                         "motion_model", "noproj_model", "data", "weights_label")}}
    env = dict(os.environ, PYTHONPATH=ROOT + os.pathsep + os.environ.get("PYTHONPATH", ""))
    # through sh (which forks the child) so that ru_maxrss does not start at this process's RSS:
    # Linux keeps the pre-exec high-water mark across fork+exec of the direct child
    p = subprocess.run(["/bin/sh", "-c", '"$0" "$@"; exit $?', sys.executable, os.path.abspath(__file__),
                        "--_rss-child", json.dumps(spec)], capture_output=True, text=True, env=env, timeout=600)
    for ln in p.stdout.splitlines():
        if ln.startswith("RSSJSON "):
            return json.loads(ln[8:])
    raise RuntimeError(f"RSS child failed (rc {p.returncode}): {p.stderr[-2000:]}")


# ------------------------------------------------------------------------------------ plot
def plot(path, R):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(2, 3, figsize=(16, 9))
    # (0,0) default vs published, by stage (grouped, log scale)
    a = ax[0, 0]
    lat = R.latency
    groups = ["stage1", "stage2", "total"]
    width = 0.8 / max(1, len(lat))
    for j, r in enumerate(lat):
        xs_ = np.arange(len(groups)) + (j - (len(lat) - 1) / 2) * width
        vals = [r[g] for g in groups]
        bars = a.bar(xs_, vals, width, label=f"{r['setting']} - {r['kind']}"
                     + (f", {r['plans']} plans" if r["kind"] == "measured" else ""),
                     hatch="//" if r["kind"] != "measured" else None, alpha=0.6 if r["kind"] != "measured" else 1.0)
        for bx, v in zip(xs_, vals):
            a.text(bx, v, f"{v:.2f}", ha="center", va="bottom", fontsize=7)
    a.axhline(TARGET_LATENCY, color="r", ls="--", lw=1, label="1 s target")
    a.set_yscale("log"), a.set_xticks(np.arange(len(groups))), a.set_xticklabels(groups)
    top = max(max(r[g] for g in groups) for r in lat)
    a.set_ylim(top=top * 30)  # room for the legend above the bars
    a.set_ylabel("s per plan (median)"), a.set_title("default vs published schedule (hatched = extrapolated)")
    a.legend(fontsize=6, loc="upper left")
    # (0,1) steps
    a = ax[0, 1]
    st = [r for r in R.scaling_steps if r["kind"] == "measured"]
    if st:
        a.loglog([r["steps"] for r in st], [r["total"] for r in st], "o-", label="measured")
    ex = [r for r in R.scaling_steps if r["kind"] != "measured"]
    for r in ex:
        meas_ = r["kind"].startswith("measured")
        a.loglog([r["steps"]], [r["total"]], "D" if meas_ else "s", mfc=None if meas_ else "none", ms=9,
                 label=r["kind"])
    a.axhline(TARGET_LATENCY, color="r", ls="--", lw=1)
    a.set_xlabel("steps per stage (stage1 = stage2)"), a.set_ylabel("s per plan"), a.set_title("latency vs steps")
    a.legend(fontsize=7)
    # (0,2) frames
    a = ax[0, 2]
    fr_ = R.scaling_frames
    a.plot([r["frames"] for r in fr_], [r["total"] for r in fr_], "o-", label="total")
    a.plot([r["frames"] for r in fr_], [r["stage1"] for r in fr_], ".--", label="stage 1")
    a.plot([r["frames"] for r in fr_], [r["stage2"] for r in fr_], ".--", label="stage 2")
    a.axhline(TARGET_LATENCY, color="r", ls="--", lw=1)
    a.set_xlabel("frames (20 fps)"), a.set_ylabel("s per plan"), a.set_title("latency vs frames (default steps)")
    a.legend(fontsize=7)
    # (1,0) candidates
    a = ax[1, 0]
    c = R.scaling_candidates
    a.plot([r["candidates"] for r in c], [r["total"] for r in c], "o-")
    a.axhline(TARGET_LATENCY, color="r", ls="--", lw=1)
    a.set_xscale("log", base=2), a.set_xlabel("candidates (batch)"), a.set_ylabel("s per plan")
    a.set_title("latency vs candidates (default steps, 120 frames)")
    # (1,1) sdf
    a = ax[1, 1]
    sd = R.scaling_sdf
    a.loglog([r["n_cells"] for r in sd], [r["median_s"] for r in sd], "o-")
    a.set_xlabel("map cells"), a.set_ylabel("s"), a.set_title("SDF conversion (SignedDistanceField.from_grid)")
    # (1,2) sweep: latency vs keyframe error
    a = ax[1, 2]
    sw = R.sweep
    if sw:
        for r in sw:
            a.scatter(r["latency_median"], r["avg_err"], c="C1" if r["candidates"] > 1 else "C0")
            a.annotate(f"{r['steps_stage1']}/{r['steps_stage2']} x{r['candidates']}",
                       (r["latency_median"], r["avg_err"]), fontsize=7)
        a.axvline(TARGET_LATENCY, color="r", ls="--", lw=1)
        a.set_xscale("log"), a.set_xlabel("median s per plan"), a.set_ylabel("keyframe Avg. err (m)")
        a.set_title("cheaper settings: latency vs keyframe error")
    else:
        abl = R.ablation
        rows = [r for r in abl if isinstance(r.get("avg_err"), float) and not math.isnan(r["avg_err"])]
        a.barh([r["setting"] for r in rows], [r["avg_err"] for r in rows])
        a.set_xlabel("keyframe Avg. err (m)"), a.set_title("Table 3 ablation")
        a.tick_params(axis="y", labelsize=7)
    fig.suptitle(f"gmd_ros latency on {R.machine['cpu']} ({R.machine['torch threads']} threads) - "
                 f"{R.provenance['kind']} weights", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


# ------------------------------------------------------------------------------------ doc
def _doc_head(R) -> list:
    """Title, command, machine and models."""
    m = R.machine
    lines = [
        "# gmd_ros benchmarks",
        "",
        f"Generated by `bench/run.py` on {m['date']} - do not edit by hand; rerun the command instead.",
        "",
        "```",
        R.command,
        "```",
        "",
        "## Machine",
        "",
        md_table([{"key": k, "value": v} for k, v in m.items()], ["key", "value"]),
        "",
        "## Models",
        "",
        md_table([{"key": k, "value": v} for k, v in R.provenance.items()], ["key", "value"]),
        "",
    ]
    if R.provenance["kind"] != "trained":
        lines += [f"**{R.provenance['weights']}**", ""]
    return lines


def _doc_latency(R) -> list:
    """Targets, latency and quality."""
    return [
        "## Targets against the measured numbers",
        "",
        md_table(R.targets, ["target", "goal", "measured", "met", "note"]),
        "",
        "## Latency per plan: default fast settings vs the published schedule",
        "",
        "Seconds per plan (median), 120 frames, 1 candidate, same requests and seeds, same process. "
        "`kind` says whether a row was measured (with the number of plans) or extrapolated. stage1/stage2/"
        "select/cleanup (the foot clean-up)/total are the planner's wall-clock `MotionResult.timings`; `cpu` is the process CPU time "
        "of the plan summed over threads (close to total x threads when both threads compute; with 1 "
        "thread on a busy machine it approximates the uncontended latency).",
        "",
        md_table(R.latency, ["setting", "kind", "plans", "stage1", "stage2", "select", "cleanup", "total", "cpu", "ratio_vs_default"]),
        "",
        R.latency_note,
        "",
        "## Quality of the same requests",
        "",
        "Keyframe task: held-out `data/synth` test motions, 5 keyframes from the ground-truth root in the "
        "first 120 frames, caption as text, 1 candidate; Avg. err in metres, Loc./Traj. err as shares at "
        "20/50 cm; foot skating ratio (GT = the same motions' ground truth). Goal task: "
        "`bench/planner_eval.py` start/goal pairs (tb3_sandbox + a procedural map), 6 s, 1 candidate; "
        "collision = a root point with inflated SDF <= 0, reached = final root within 20 cm. Both tasks are "
        "`gmd_ros.evaluate`'s (a keyframe request the planner rejects counts as missing all keyframes; "
        "`retimed` = stretched to respect max_speed). The first row is what the user receives (the keyframe "
        "snap on); the two rows that compare the default with the published schedule have the snap off, so "
        "their keyframe errors are the sampler's own.",
        "",
        md_table(R.quality, ["setting", "kf_plans", "avg_err", "loc_err_20", "loc_err_50", "traj_err_20",
                                "traj_err_50", "skating", "gt_skating", "retimed", "rejected", "goal_plans", "collisions",
                                "reached_20cm", "median_goal_err"]),
        "",
    ] + ([
        "### The sampler's keyframe error, paired with the published stage 1",
        "",
        "The first keyframe requests of the task above (the same seeds), keyframe snap off, planned with the "
        "default and with the published 1000-step stage 1 (stage 2 at the default: it imputes stage 1's root "
        "at every step, so the keyframe error is stage 1's). `paired_diff` is the mean over requests of "
        "(default - published) Avg. err in metres, `se` its standard error; requests that either setting "
        "rejected are left out of the pairs.",
        "",
        md_table(R.published_kf, PUBLISHED_KF_COLUMNS),
        "",
    ] if R.published_kf else [])


def _doc_scaling(R) -> list:
    return [
        "## Scaling",
        "",
        "Default settings unless varied; goal request on a map (obstacle guidance on), 1 candidate, 120 frames.",
        "",
        "### Frames",
        "",
        md_table(R.scaling_frames, ["frames", "reps", "stage1", "stage2", "select", "cleanup", "total", "cpu"]),
        "",
        "### Steps (stage 1 = stage 2 = steps)",
        "",
        md_table(R.scaling_steps, ["steps", "kind", "reps", "stage1", "stage2", "total", "cpu", "per_step_ms"]),
        "",
        R.steps_note,
        "",
        "### Candidates (one batch)",
        "",
        md_table(R.scaling_candidates, ["candidates", "reps", "stage1", "stage2", "select", "cleanup", "total", "cpu", "per_candidate"]),
        "",
        "### torch threads",
        "",
        md_table(R.scaling_threads, ["threads", "reps", "stage1", "stage2", "select", "cleanup", "total", "cpu"]),
        "",
        "### SDF conversion (two-sided EDT, `SignedDistanceField.from_grid`)",
        "",
        md_table(R.scaling_sdf, ["cells", "map_m", "occupied_share", "reps", "median_s", "ns_per_cell"]),
        "",
    ]


def _doc_rest(R) -> list:
    """Ablation, memory, FLOPs, the sweep (when it ran), limitations and section times."""
    lines = [
        "## Table 3 ablation (keyframe task)",
        "",
        "Same requests and seeds for every row; 1 candidate; default steps. FID and R-precision need the "
        "HumanML3D evaluator networks and are not computed.",
        "",
        R.ablation_note,
        "",
        md_table(R.ablation, ["setting", "kf_plans", "avg_err", "loc_err_20", "loc_err_50", "traj_err_20",
                                 "traj_err_50", "skating", "diversity", "latency_median", "note"]),
        "",
        "## Peak memory (RSS) of a planning process",
        "",
        md_table(R.memory, ["what", "frames", "candidates", "mb"]),
        "",
        "## FLOPs and distance to the physical limit",
        "",
        md_table(R.flops, ["what", "value", "note"]),
        "",
    ]
    if R.sweep:
        lines += [
            "## Cheaper settings",
            "",
            "Run because a target is missed at the default (1 s per plan with the node's 4 candidates, or 100x "
            "against the published schedule); same requests and seeds as above, quality beside latency.",
            "",
            R.sweep_note,
            "",
            md_table(R.sweep, ["steps_stage1", "steps_stage2", "candidates", "latency_median", "stage1", "stage2",
                                  "avg_err", "loc_err_50", "traj_err_50", "skating", "collisions", "reached_20cm",
                                  "keeps_quality", "keeps_skating", "meets_1s", "speedup_vs_published"]),
            "",
            "**Measured options** (the recommendation is in the report / the lead's call):",
            "",
            "\n".join("- " + x for x in R.recommendation.split("; ")),
            "",
        ]
    lines += ["## Limitations", ""] + [f"- {x}" for x in R.limitations] + [""]
    lines += [f"Section times (s): {json.dumps({k: round(v, 1) for k, v in R.section_seconds.items()})}; "
              f"whole run {R.wall_seconds:.0f} s.", ""]
    return lines


def write_doc(path, R, args):
    """docs/benchmarks.md from the results."""
    lines = _doc_head(R) + _doc_latency(R) + _doc_scaling(R) + _doc_rest(R)
    with open(path, "w") as f:
        f.write("\n".join(lines))


def contention_note(share, threads):
    s = f"other processes used {100 * share:.0f}% of the machine's CPU during the run"
    if threads == 1:
        return (s + f" (autogroup scheduling: nice does not protect across sessions). This run used 1 torch "
                "thread, so it had a core to itself (wall ~= CPU time per plan); expect a modest inflation from "
                "shared caches / memory bandwidth. Rows with 2 threads are NOT representative (OpenMP threads wait "
                "for a core the other process holds)")
    return s + ": timings are inflated by that contention and are NOT representative"


def recommend(R, b1, b2):
    """Marks the sweep rows and writes ``R.sweep_note`` / ``R.recommendation``.

    ``keeps_quality`` (keyframe error and collisions at the default's level):
    Avg. err <= 1.1 x ref + 2 cm, Loc. err(50 cm) <= ref + 0.05, collisions <= ref, reached(20 cm)
    >= ref - 0.10; ``keeps_skating`` additionally foot skating <= ref + 0.02."""
    ref = next((r for r in R.sweep if r["steps_stage1"] == b1 and r["steps_stage2"] == b2 and r["candidates"] == 1),
               None)
    if ref is None:  # the time budget skipped the default's own row: nothing to compare against
        skipped = R.sweep_skipped
        R.sweep_note = ("The sweep did not run its reference row (the default, 1 candidate)"
                           + (f"; skipped for the time budget: {', '.join(skipped)}" if skipped else "")
                           + ". Rerun on an idle machine or with more budget.")
        R.recommendation = "none: the sweep has no reference row"
        return
    for r in R.sweep:
        r["keeps_quality"] = bool(r["avg_err"] <= ref["avg_err"] * 1.10 + 0.02
                                  and r["loc_err_50"] <= ref["loc_err_50"] + 0.05
                                  and r["collisions"] <= ref["collisions"]
                                  and r["reached_20cm"] >= ref["reached_20cm"] - 0.10)
        r["keeps_skating"] = bool(r["keeps_quality"] and r["skating"] <= ref["skating"] + 0.02)
        r["meets_1s"] = bool(r["total"] <= TARGET_LATENCY)
        r["speedup_vs_published"] = R.headline["published_s"] / r["total"] if R.headline else float("nan")
    skipped = R.sweep_skipped
    R.sweep_note = (f"Reference: the default {ref['setting']}. `keeps_quality` (keyframe error and collisions at the "
                       f"default's level): Avg. err <= 1.1 x ref + 2 cm, Loc. err(50 cm) <= ref + 0.05, collisions <= ref, "
                       f"reached(20 cm) >= ref - 0.10. `keeps_skating`: that and foot skating <= ref + 0.02. "
                       f"{ref['kf_plans']} keyframe (keyframe_snap off: the sampler's own error) + {ref['goal_plans']} goal "
                       f"requests per row, same requests and seeds; "
                       f"with so few requests one more miss moves a goal share by {1 / max(1, ref['goal_plans']):.2f}."
                       + (f" Skipped for the time budget: {', '.join(skipped)}." if skipped else ""))

    def desc(r):
        return (f"steps {r['steps_stage1']}/{r['steps_stage2']} x{r['candidates']}: {r['total']:.3f} s "
                f"(Avg. err {r['avg_err']:.3f} m, Loc50 {r['loc_err_50']:.2f}, skating {r['skating']:.3f}, collisions "
                f"{r['collisions']}/{r['goal_plans']}, reached {r['reached_20cm']:.2f})")

    parts = [f"reference (default) {desc(ref)}"]
    for key, what in (("keeps_quality", "keeping keyframe error + collisions"),
                      ("keeps_skating", "also keeping foot skating")):
        for cand, label in ((1, "1 candidate"), (4, "4 candidates (node default)")):
            ok = sorted([r for r in R.sweep if r[key] and r["candidates"] == cand], key=lambda r: r["total"])
            if ok:
                parts.append(f"fastest {what}, {label}: {desc(ok[0])}")
    R.recommendation = "; ".join(parts)


# ------------------------------------------------------------------------------------ results
@dataclass
class BenchResults:
    """Everything one run measured; ``results.json`` is :meth:`to_dict`, the doc and the plot read it."""
    command: str
    mode: str
    # machine and models
    machine: dict = field(default_factory=dict)
    provenance: dict = field(default_factory=dict)
    evaluator: str = ""
    # the default against the published schedule: latency rows, quality rows
    latency: list = field(default_factory=list)
    quality: list = field(default_factory=list)
    latency_note: str = ""
    published_kf: list = field(default_factory=list)  # the paired sampler keyframe error (one row)
    # scaling tables
    scaling_frames: list = field(default_factory=list)
    scaling_steps: list = field(default_factory=list)
    steps_note: str = ""
    scaling_candidates: list = field(default_factory=list)
    scaling_threads: list = field(default_factory=list)
    scaling_sdf: list = field(default_factory=list)
    memory: list = field(default_factory=list)
    # Table 3 ablation
    ablation: list = field(default_factory=list)
    ablation_note: str = ""
    # cheaper settings
    sweep: list = field(default_factory=list)
    sweep_skipped: list = field(default_factory=list)
    sweep_note: str = ""
    recommendation: str = ""
    # closing numbers
    matmul: list = field(default_factory=list)
    flops: list = field(default_factory=list)
    headline: dict = field(default_factory=dict)  # default_s, published_s, published_kind
    base_steps: list = field(default_factory=list)  # the default's (stage 1, stage 2) steps
    threads: Optional[int] = None
    targets: list = field(default_factory=list)
    limitations: list = field(default_factory=list)
    section_seconds: dict = field(default_factory=dict)
    wall_seconds: float = float("nan")

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "BenchResults":
        unknown = set(d) - {f.name for f in fields(cls)}
        if unknown:
            raise ValueError(f"results.json has keys this script does not know: {sorted(unknown)}")
        return cls(**d)


@dataclass
class Bench:
    """What the sections share: the arguments, the cached planner runs and the request sets."""
    args: argparse.Namespace
    quick: bool
    run: Runner
    base: PlannerSettings
    cases: list
    worlds: list
    noproj: object
    limitations: list = field(default_factory=list)


@dataclass
class DefaultRun:
    """The default settings on every request: the rows, stage medians and per-step costs (s)."""
    kf: dict
    goal: dict
    rows: list
    medians: dict
    c1: float
    c2: float


@contextlib.contextmanager
def section(times: dict, name: str):
    t = time.perf_counter()
    log(f"== {name}")
    yield
    times[name] = time.perf_counter() - t


def parse_args(argv=None) -> argparse.Namespace:
    ap = argparse.ArgumentParser(description="gmd_ros benchmark suite")
    ap.add_argument("--quick", action="store_true", help="about a minute: fewer requests/reps, published extrapolated")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--config", default=os.path.join(ROOT, "config", "planner.yaml"))
    ap.add_argument("--data", default=os.path.join(ROOT, "data", "synth"))
    ap.add_argument("--map", action="append", default=None)
    ap.add_argument("--model-dir", help="checkpoint folder (default: $GMD_ROS_MODELS, else the embedded models/)")
    ap.add_argument("--trajectory-model")
    ap.add_argument("--motion-model")
    ap.add_argument("--noproj-model", help="a motion model trained WITHOUT emphasis projection (ablation)")
    ap.add_argument("--weights-label", help="how to describe the loaded weights in the output")
    ap.add_argument("--random-weights", action="store_true")
    ap.add_argument("--tiny", action="store_true")
    ap.add_argument("--out", help="results folder (default bench/results, quick: bench/results/quick)")
    ap.add_argument("--doc", help="markdown to write (default docs/benchmarks.md; quick: none)")
    ap.add_argument("--published-budget", type=float, help="seconds for measured published-schedule plans")
    ap.add_argument("--published-kf", type=int,
                    help="keyframe requests for the paired sampler-error comparison with the published "
                         "1000-step stage 1 (default 12; quick: 0)")
    ap.add_argument("--sweep", choices=("auto", "on", "off"), default="auto")
    ap.add_argument("--kf", type=int, help="keyframe-task requests")
    ap.add_argument("--deadline", type=float, default=14.5 * 60, help="full mode: skip sweep rows past this (s)")
    ap.add_argument("--goals", type=int, help="goal-task requests")
    ap.add_argument("--_rss-child", dest="rss_child")
    ap.add_argument("--from-json", help="re-derive the recommendation, plot and doc from a results.json (no runs)")
    return ap.parse_args(argv)


def from_json(args) -> int:
    """Recommendation, plot and doc again from a written results.json (no planning)."""
    with open(args.from_json) as f:
        R = BenchResults.from_dict(json.load(f))
    out = os.path.dirname(os.path.abspath(args.from_json))
    share = R.machine.get("other processes' CPU during the run (% of all cores)", 0) / 100
    R.limitations = [x for x in R.limitations if not x.startswith("other processes used")]
    if share > 0.05:
        R.limitations.insert(0, contention_note(share, R.threads if R.threads is not None else R.machine["torch threads"]))
    if R.sweep:
        recommend(R, *R.base_steps)
        for r in R.sweep:
            r["speedup_vs_published"] = R.headline["published_s"] / r["total"]
        write_csv(os.path.join(out, "sweep.csv"), R.sweep)
    plot(os.path.join(out, "latency.png"), R)
    with open(args.from_json, "w") as f:
        json.dump(R.to_dict(), f, indent=1)
    if args.doc or out == os.path.join(HERE, "results"):
        write_doc(args.doc or os.path.join(ROOT, "docs", "benchmarks.md"), R, args)
    print("Recommendation:", R.recommendation)
    return 0


# ------------------------------------------------------------------------------------ the sections
def machine_section(args, q):
    """Machine description (a warning when it is already busy) and the starting matmul rate."""
    machine = machine_info(args.threads)
    for k, v in machine.items():
        print(f"  {k}: {v}")
    if machine["CPU busy before the run (%)"] > 25:
        msg = (f"the CPU was {machine['CPU busy before the run (%)']:.0f}% busy before the run "
               f"({machine['other busy processes']}): timings are NOT representative")
        log("WARNING: " + msg + " (the share used by other processes DURING the run is measured at the end)")
    mm0 = matmul_rate(1.0 if q else 3.0)
    log(f"matmul 2048^2 fp32: {mm0['gflops_median']:.1f} GFLOP/s median ({mm0['reps']} reps)")
    return machine, mm0


def load_section(args, q, R: BenchResults) -> Bench:
    """Models, settings, request sets, and one warm-up plan of each task (text encoder, allocator)."""
    traj, motion, noproj, prov = load_models(args)
    R.provenance = prov
    for k, v in prov.items():
        print(f"  {k}: {v}")
    base = load_settings(args.config)
    run = Runner(traj, motion, base, noproj)
    cases = kt.keyframe_cases(args.data, args.kf or (5 if q else 20))
    maps = args.map if args.map is not None else [kt.DEFAULT_MAP]
    worlds = kt.goal_cases(args.goals or (5 if q else 10), MapSettings().body_radius, seed=0, maps=maps)
    log(f"keyframe task: {len(cases)} held-out motions; "
        f"goal task: {sum(len(w.pairs) for w in worlds)} pairs on {[w.name for w in worlds]}")
    R.evaluator = "gmd_ros.evaluate (keyframe task, map pairs) via bench/keyframe_task.py"
    run.planner({}).plan(cases[0].request(0))
    w0 = worlds[0]
    run.planner({}).plan(MotionRequest(start=w0.pairs[0][0], goal=w0.pairs[0][1], duration=6.0, seed=0), sdf=w0.sdf)
    return Bench(args, q, run, base, cases, worlds, noproj)


def default_section(b: Bench) -> DefaultRun:
    kf_def = b.run.keyframe({}, b.cases)
    goal_def = b.run.goal({}, b.worlds)
    def_rows = kf_def["rows"] + goal_def["rows"]
    dm = stage_medians(def_rows)
    c1 = median([r["stage1"] / r["steps1"] for r in timed(def_rows) if r.get("steps1")])
    c2 = median([r["stage2"] / r["steps2"] for r in timed(def_rows) if r.get("steps2")])
    log(f"default ({steps_label(def_rows)} steps): median {dm['total']:.3f} s over {len(timed(def_rows))} plans "
        f"(stage1 {dm['stage1']:.3f}, stage2 {dm['stage2']:.3f}); per step {c1 * 1e3:.1f} / {c2 * 1e3:.1f} ms")
    return DefaultRun(kf_def, goal_def, def_rows, dm, c1, c2)


def _published_measured(b: Bench, d: DefaultRun, n_pub: int):
    """The published schedule on ``n_pub`` requests (half keyframe, half goal): its latency row,
    the quality rows of it and of the default on the same subset, and the (keyframe, goal) counts."""
    pub = fixed_steps(1000, 1000)
    n_k = (n_pub + 1) // 2
    n_g = n_pub - n_k
    ik = [i for i, r in enumerate(d.kf["rows"]) if r.get("planned")][:n_k]  # skip rejected requests
    n_k = len(ik)
    kf_pub = b.run.keyframe(sampler_only(pub), [b.cases[i] for i in ik], idx=ik)
    gsub = goal_subset(b.worlds, n_g) if n_g else []
    goal_pub = b.run.goal(pub, gsub) if n_g else None
    prow = kf_pub["rows"] + (goal_pub["rows"] if goal_pub else [])
    pm = stage_medians(prow)
    lat = {"setting": "published (1000+1000 steps)", "kind": "measured", "plans": len(timed(prow)), **pm,
           "ratio_vs_default": pm["total"] / d.medians["total"]}
    kf_sub = b.run.keyframe(sampler_only({}), [b.cases[i] for i in ik], idx=ik)
    goal_sub = b.run.goal({}, gsub) if n_g else None
    qual = [quality_row(f"default ({steps_label(kf_sub['rows'] + (goal_sub['rows'] if goal_sub else []))}), the published subset, keyframe snap off",
                        kf=kf_sub, goal=goal_sub),
            quality_row("published (1000+1000), the same subset, keyframe snap off", kf=kf_pub, goal=goal_pub)]
    return lat, qual, n_k, n_g


def published_section(b: Bench, d: DefaultRun, R: BenchResults) -> None:
    """Latency (and quality) of the default beside the published 1000 + 1000 step schedule:
    measured within ``--published-budget``, and always extrapolated from the per-step costs."""
    args, base, dm, c1, c2 = b.args, b.base, d.medians, d.c1, d.c2
    est = 1000 * c1 + 1000 * c2 + dm["select"] + (dm["cleanup"] if math.isfinite(dm["cleanup"]) else 0.0)
    budget = args.published_budget if args.published_budget is not None else (0.0 if b.quick else 300.0)
    n_pub = int(min(10, budget // (est * 1.1))) if est > 0 else 0
    log(f"published schedule: estimated {est:.1f} s per plan from the measured per-step costs; budget "
        f"{budget:.0f} s -> {n_pub} measured plan(s)")
    lat = [{"setting": f"default ({steps_label(d.rows)} steps)", "kind": "measured",
            "plans": len(timed(d.rows)), **dm, "ratio_vs_default": 1.0}]
    qual = [quality_row(f"default ({steps_label(d.rows)}), all requests", kf=d.kf, goal=d.goal)]
    if n_pub > 0:
        lat_pub, qual_pub, n_k, n_g = _published_measured(b, d, n_pub)
        lat.append(lat_pub)
        qual += qual_pub
        if n_pub < 10:
            b.limitations.append(f"the published schedule was measured on {n_pub} plans (not 10): "
                                 f"~{est:.0f} s each did not fit 10 times in the 15-minute budget")
    lat.append({"setting": "published (1000+1000 steps)", "kind": "extrapolated (per-step costs x 1000)",
                "plans": 0, "stage1": 1000 * c1, "stage2": 1000 * c2, "select": dm["select"],
                "cleanup": dm["cleanup"], "total": est,
                "cpu": float("nan"),
                "ratio_vs_default": est / dm["total"]})
    R.latency, R.quality = lat, qual
    meas = [r for r in lat if r["setting"].startswith("published") and r["kind"] == "measured"]
    R.latency_note = (
        f"The default's steps are those its plans ran, stage 1 + stage 2, counted from the planner's progress "
        f"reports (a range where requests differ: with stage1.step_caps a goal its route leads takes "
        f"at most 6, keyframes 5 above tau and 3 below it; a repair batch adds its own). "
        f"Per-step cost at the default: stage 1 {c1 * 1e3:.2f} ms, stage 2 {c2 * 1e3:.2f} ms (median over "
        f"plans of stage time / steps run). " + (f"The published schedule was MEASURED on {meas[0]['plans']} plans "
                         f"({n_k} keyframe + {n_g} goal requests); "
                         f"the extrapolated row is shown beside it as a check."
                         if meas else "The published schedule was NOT measured in this run: its row is an "
                         "extrapolation from the measured per-step costs."))
    if meas:
        b.limitations.append("quality of the published schedule is on the measured subset only")


def _scaling_request(b: Bench):
    w0 = b.worlds[-1]
    s0, g0 = w0.pairs[0]
    req0 = MotionRequest(text="a person walks forward", start=s0, goal=g0, duration=6.0, num_candidates=1, seed=7)
    return req0, w0.sdf


def _scaling_steps(b: Bench, R: BenchResults, req0, sdf, reps) -> None:
    """Latency against steps (measured), the 1000-step point from a linear fit, and the measured
    published run when there is one."""
    R.scaling_steps = []
    for n in ((10, 20, 50) if b.quick else (10, 20, 50, 100)):
        ts = b.run.time_request(fixed_steps(n, n), req0, sdf, reps if n < 100 else 2)
        m_ = stage_medians(ts)
        R.scaling_steps.append({"steps": n, "kind": "measured", "reps": len(ts), **m_,
                                "per_step_ms": (m_["stage1"] + m_["stage2"]) / (2 * n) * 1e3})
        log(f"steps {n}/{n}: {m_['total']:.3f} s")
    xs = np.array([r["steps"] for r in R.scaling_steps], float)
    fit = {}
    for st_ in ("stage1", "stage2", "total"):
        fit[st_] = np.polyfit(xs, [r[st_] for r in R.scaling_steps], 1)
    ex = {st_: float(np.polyval(fit[st_], 1000)) for st_ in fit}
    R.scaling_steps.append({"steps": 1000, "kind": "extrapolated (linear fit)", "reps": 0, **ex,
                            "select": float("nan"), "per_step_ms": (fit["stage1"][0] + fit["stage2"][0]) / 2 * 1e3})
    pm_ = [r for r in R.latency if r["setting"].startswith("published") and r["kind"] == "measured"]
    if pm_:
        R.scaling_steps.append({"steps": 1000, "kind": f"measured: the published-schedule run ({pm_[0]['plans']} plans)",
                                "reps": pm_[0]["plans"], **{k: pm_[0][k] for k in STAGES},
                                "per_step_ms": (pm_[0]["stage1"] + pm_[0]["stage2"]) / 2000 * 1e3})
    R.steps_note = (f"Linear fit over the measured points: total = {fit['total'][1]:.3f} s + "
                    f"{fit['total'][0] * 1e3:.2f} ms x steps; the 'extrapolated' 1000-step row is that fit, NOT a measurement"
                    + ("; the 'measured' 1000-step row is the published-schedule run (keyframe/goal requests)."
                       if pm_ else "."))


def _scaling_threads(b: Bench, R: BenchResults, req0, sdf, reps) -> None:
    """Latency against torch threads; a thread count other than ``--threads`` stops after 20 s."""
    R.scaling_threads = []
    for th in sorted({1, 2, b.args.threads}):
        torch.set_num_threads(th)
        ts, t_th = [], time.perf_counter()
        for k in range(reps):
            ts += b.run.time_request({}, replace(req0, seed=req0.seed + k), sdf, 1)
            if th != b.args.threads and time.perf_counter() - t_th > 20:
                break
        R.scaling_threads.append({"threads": th, "reps": len(ts), **stage_medians(ts)})
        log(f"threads {th}: {R.scaling_threads[-1]['total']:.3f} s ({len(ts)} plans)")
    torch.set_num_threads(b.args.threads)


def scaling_section(b: Bench, R: BenchResults) -> None:
    """Latency against frames, steps, candidates and threads on one goal request; SDF conversion
    time against map size."""
    req0, sdf = _scaling_request(b)
    reps = 1 if b.quick else 5
    R.scaling_frames = []
    for T in (60, 120, 196):
        ts = b.run.time_request({}, replace(req0, duration=T / 20.0), sdf, reps)
        R.scaling_frames.append({"frames": T, "reps": reps, **stage_medians(ts)})
        log(f"frames {T}: {R.scaling_frames[-1]['total']:.3f} s")
    _scaling_steps(b, R, req0, sdf, reps)
    R.scaling_candidates = []
    for c in ((1, 4) if b.quick else (1, 4, 16)):
        ts = b.run.time_request({}, replace(req0, num_candidates=c), sdf, reps if c < 16 else 2)
        m_ = stage_medians(ts)
        R.scaling_candidates.append({"candidates": c, "reps": len(ts), **m_, "per_candidate": m_["total"] / c})
        log(f"candidates {c}: {m_['total']:.3f} s")
    _scaling_threads(b, R, req0, sdf, reps)
    R.scaling_sdf = sdf_scaling((100, 500, 1000, 2000) if b.quick else (100, 250, 500, 1000, 2000, 4000))


def flops_section(b: Bench, d: DefaultRun):
    """``(rows, FLOPs of a default plan)``; full mode adds the per-step FLOPs (from plans with the
    steps doubled) and the published schedule's, extrapolated."""
    base = b.base
    p = b.run.planner({})
    i_fl = next((i for i, r in enumerate(d.kf["rows"]) if r.get("planned") and not r.get("retimed")), 0)
    req = b.cases[i_fl].request(SEED + i_fl)
    f_def = count_flops(p, req)
    fl = [{"what": "FLOPs per plan, default (1 candidate, 120 frames)", "value": f_def,
           "note": "torch.utils.flop_counter (matmul/conv/bmm; elementwise ops not counted)"}]
    if not b.quick:  # per-step FLOPs from evenly spaced chains of n and 2n steps
        n1, n2 = base.stage1.steps, base.stage2.steps
        f_n = count_flops(b.run.planner(fixed_steps(n1, n2)), req)
        k1 = (count_flops(b.run.planner(fixed_steps(2 * n1, n2)), req) - f_n) / n1
        k2 = (count_flops(b.run.planner(fixed_steps(n1, 2 * n2)), req) - f_n) / n2
        f_pub = f_n + (1000 - n1) * k1 + (1000 - n2) * k2
        fl += [{"what": "FLOPs per stage-1 step", "value": k1, "note": "difference of two counted plans"},
               {"what": "FLOPs per stage-2 step", "value": k2, "note": "difference of two counted plans"},
               {"what": "FLOPs per plan, published schedule (1000+1000)", "value": f_pub,
                "note": "extrapolated from the counted per-step FLOPs"}]
    log(f"FLOPs per default plan: {f_def / 1e9:.2f} GFLOP")
    return fl, f_def


def memory_section(b: Bench) -> list:
    cfgs = [{"frames": 120, "candidates": 1}] + ([] if b.quick else [{"frames": 120, "candidates": 4},
                                                                     {"frames": 196, "candidates": 16}])
    rss = run_rss(b.args, cfgs)
    rows = [{"what": "RSS after imports", "mb": rss["rss_after_import_mb"]},
            {"what": "RSS after loading both models", "mb": rss["rss_after_load_mb"]},
            {"what": "RSS after a warm-up plan (text encoder loaded)", "mb": rss["configs"][0]["rss_before_plan_mb"]}]
    for c in rss["configs"]:
        rows.append({"what": "peak RSS while planning (psutil, 2 ms)", "frames": c["frames"],
                     "candidates": c["candidates"], "mb": c["peak_rss_during_plan_mb"]})
    rows.append({"what": "ru_maxrss of the process (whole life)", "mb": rss["ru_maxrss_mb"]})
    log(f"peak RSS: {max(c['peak_rss_during_plan_mb'] for c in rss['configs']):.0f} MB")
    return rows


def ablation_section(b: Bench, R: BenchResults) -> None:
    """gmd_ros.evaluate's Table 3 switches on the keyframe task (quick: four rows, three requests)."""
    q, cases = b.quick, b.cases
    n_abl = len(cases)
    variants = list(kt.ev.ABLATIONS)
    n_div, div_rep = (3, 2) if not q else (0, 0)
    if q:
        variants = [v for v in variants if v[0] in ("two stage, tau=100 (default)", "two stage, tau=900",
                                                    "single stage, tau=100", "two stage, no dense guidance")]
        n_abl = min(3, len(cases))
    R.ablation = []
    R.ablation_note = (f"{n_abl} keyframe requests per row, keyframe_snap off (the sampler's own keyframe "
                       f"error, as gmd_ros.evaluate)" + (
        f"; trajectory diversity = RMS distance to the mean of {div_rep + 1} samples (other seeds) of the "
        f"first {n_div} requests (gmd_ros.evaluate.keyframe_diversity)" if n_div else "; diversity not computed"))
    for label, ov in variants:
        ov = sampler_only(ov)
        res = b.run.keyframe(ov, cases[:n_abl])
        extra = {"latency_median": res["summary"]["latency_median"], "note": ""}
        if n_div:
            dv = kt.ev.keyframe_diversity(b.run.planner(ov), cases[:n_div], res["rows"][:n_div], div_rep, SEED)
            extra["diversity"] = dv["diversity"]
        R.ablation.append(quality_row(label, kf=res, extra=extra))
        log(f"ablation {label}: avg err {res['summary']['avg_err']:.3f} m, loc50 {res['summary']['loc_err_50']:.2f}"
            + (f", diversity {extra['diversity']:.3f}" if n_div else ""))
    if b.noproj is not None:
        res = b.run.keyframe(sampler_only({"_noproj": True}), cases[:n_abl])
        R.ablation.append(quality_row("two stage, tau=100, emphasis projection OFF (x)", kf=res,
                                      extra={"latency_median": res["summary"]["latency_median"],
                                             "note": b.args.noproj_model or "tiny no-projection model"}))
    else:
        R.ablation.append({"setting": "emphasis projection off (x instead of x^proj)",
                           "note": "n/a: needs a motion model trained without projection"})


def _wants_sweep(b: Bench, R: BenchResults, default_total: float) -> bool:
    """``--sweep on``, or (auto, full mode) when a target is missed: 1 s at 1 or at the node's 4
    candidates, or 100x against the published schedule."""
    args, q = b.args, b.quick
    do_sweep = args.sweep == "on" or (args.sweep == "auto" and not q and default_total > TARGET_LATENCY)
    if args.sweep == "auto" and not q:
        c4 = [r for r in R.scaling_candidates if r["candidates"] == 4]
        pub_rows = [r for r in R.latency if r["setting"].startswith("published")]
        do_sweep = (do_sweep or bool(c4 and c4[0]["total"] > TARGET_LATENCY)
                    or bool(pub_rows and pub_rows[0]["total"] / default_total < TARGET_SPEEDUP))
    return do_sweep


def _sweep_plan(b: Bench):
    """The sweep's ((stage-1 steps, stage-2 steps), candidates) rows, the default first."""
    b1, b2 = b.base.stage1.steps, b.base.stage2.steps
    half = lambda n: max(1, n // 2)  # noqa: E731
    cheaper = list(dict.fromkeys([(max(1, b1 // 4), b2), (half(b1), b2), (half(b1), half(b2)),
                                  (max(1, b1 // 4), half(b2))]))
    plan_list = [((b1, b2), 1)] + [(sc, 1) for sc in cheaper]
    if not b.quick:
        plan_list += [((b1, b2), 4)] + [(sc, 4) for sc in cheaper]
    return plan_list


def sweep_section(b: Bench, d: DefaultRun, R: BenchResults) -> None:
    """Cheaper step / candidate settings with their quality, when a target is missed (rows that
    would pass ``--deadline`` are skipped), and the recommendation."""
    q, default_total = b.quick, d.medians["total"]
    R.sweep = []
    if not _wants_sweep(b, R, default_total):
        R.recommendation = (f"the default meets the 1 s target ({default_total:.3f} s): keep it"
                            if default_total <= TARGET_LATENCY else "sweep not run")
        return
    b1, b2 = b.base.stage1.steps, b.base.stage2.steps
    n_swk = min(len(b.cases), 3 if q else 20)
    n_swg = 3 if q else 10
    wsub = goal_subset(b.worlds, n_swg)
    cf = {r["candidates"]: r["total"] / R.scaling_candidates[0]["total"] for r in R.scaling_candidates}
    R.sweep_skipped = []
    for (s1, s2), c in _sweep_plan(b):
        ov = {} if (s1, s2) == (b1, b2) else fixed_steps(s1, s2)
        est_c = (n_swk + n_swg) * (s1 * d.c1 + s2 * d.c2) * cf.get(c, c)
        if not q and elapsed() + est_c > b.args.deadline:
            R.sweep_skipped.append(f"{s1}/{s2} x{c}")
            log(f"sweep {s1}/{s2} x{c}: skipped (estimated {est_c:.0f} s would pass the time budget)")
            continue
        kf = b.run.keyframe(sampler_only(ov), b.cases[:n_swk], candidates=c)
        gl = b.run.goal(ov, wsub, candidates=c)
        r = quality_row(f"{s1}/{s2} x{c}", kf=kf, goal=gl)
        r.update(steps_stage1=s1, steps_stage2=s2, candidates=c, **stage_medians(kf["rows"] + gl["rows"]))
        r["latency_median"] = r["total"]
        R.sweep.append(r)
        log(f"sweep {s1}/{s2} x{c}: {r['total']:.3f} s, avg err {r['avg_err']:.3f}, "
            f"collisions {r['collisions']}/{r['goal_plans']}, reached {r['reached_20cm']:.2f}")
    recommend(R, b1, b2)
    log("recommendation: " + R.recommendation)


# ------------------------------------------------------------------------------------ closing numbers
def flops_rows(b: Bench, d: DefaultRun, R: BenchResults, fl, f_def, mm0) -> None:
    """The FLOP rows against the matmul rate measured at the start and (now) at the end."""
    mm1 = matmul_rate(1.0 if b.quick else 2.0)
    R.matmul = [dict(mm0, when="start"), dict(mm1, when="end")]
    rate = (mm0["gflops_median"] + mm1["gflops_median"]) / 2 * 1e9
    total = d.medians["total"]
    ach = f_def / total
    R.flops = fl + [
        {"what": "matmul rate, 2048x2048 fp32 (GFLOP/s), start / end", "value": f"{mm0['gflops_median']:.1f} / {mm1['gflops_median']:.1f}",
         "note": f"torch.mm loop, {b.args.threads} threads, same run"},
        {"what": "achieved rate at the default (GFLOP/s)", "value": ach / 1e9,
         "note": f"counted FLOPs / median plan latency {total:.3f} s"},
        {"what": "achieved fraction of the matmul rate", "value": ach / rate, "note": "1.0 = matmul speed"},
        {"what": "lower bound on a plan at the matmul rate (s)", "value": f_def / rate,
         "note": "counted FLOPs / matmul rate"},
    ]


PUBLISHED_STAGE1 = {k: v for k, v in fixed_steps(1000, 1).items() if k.startswith("stage1.")}


def published_keyframe_section(b: Bench, d: DefaultRun, R: BenchResults) -> None:
    """The sampler's own keyframe error (snap off) of the default and of the published 1000-step
    stage 1, paired on the same ``--published-kf`` keyframe requests and seeds.  Stage 2 stays at
    the default: it imputes stage 1's root at every step, so the keyframe error is stage 1's, and a
    plan costs ~20 s instead of ~40 s, which buys 4x the requests of the full published rows."""
    n = b.args.published_kf if b.args.published_kf is not None else (0 if b.quick else 12)
    ik = [i for i, r in enumerate(d.kf["rows"]) if r.get("planned")][:n]
    if not ik:
        return
    cases = [b.cases[i] for i in ik]
    ours = b.run.keyframe(sampler_only({}), cases, idx=ik)["rows"]
    theirs = b.run.keyframe(sampler_only(PUBLISHED_STAGE1), cases, idx=ik)["rows"]
    both = [(a, p) for a, p in zip(ours, theirs) if a.get("planned") and p.get("planned")]
    err = np.array([[a["distances"].mean(), p["distances"].mean()] for a, p in both]).reshape(-1, 2)
    diff = err[:, 0] - err[:, 1]
    se = float(diff.std(ddof=1) / math.sqrt(len(diff))) if len(diff) > 1 else float("nan")
    mean = err.mean(0) if both else np.full(2, np.nan)
    R.published_kf = [{
        "requests": len(ik), "paired": len(both),
        "default_rejected": sum(not r.get("planned") for r in ours),
        "published_rejected": sum(not r.get("planned") for r in theirs),
        "default_avg_err": float(mean[0]), "published_avg_err": float(mean[1]),
        "paired_diff": float(diff.mean()) if both else float("nan"), "se": se}]
    r = R.published_kf[0]
    log(f"sampler keyframe error, paired on {r['paired']} requests: default {r['default_avg_err']:.4f} m, "
        f"published stage 1 {r['published_avg_err']:.4f} m, difference {r['paired_diff']:+.4f} +- {se:.4f}")


def targets(b: Bench, d: DefaultRun, R: BenchResults) -> None:
    """The headline numbers and the targets table."""
    args, dm = b.args, d.medians
    pub_meas = [r for r in R.latency if r["setting"].startswith("published") and r["kind"] == "measured"]
    pub_t = pub_meas[0]["total"] if pub_meas else R.latency[-1]["total"]
    pub_kind = "measured" if pub_meas else "extrapolated"
    R.headline = {"default_s": dm["total"], "published_s": pub_t, "published_kind": pub_kind}
    R.base_steps = [b.base.stage1.steps, b.base.stage2.steps]
    R.threads = args.threads
    for r in R.sweep:
        r["speedup_vs_published"] = pub_t / r["total"]
    R.targets = [
        {"target": f"latency per plan, default settings, {args.threads} threads on {R.machine['cores usable (affinity)']} cores", "goal": f"<= {TARGET_LATENCY:.1f} s",
         "measured": f"{dm['total']:.3f} s", "met": dm["total"] <= TARGET_LATENCY,
         "note": f"median of {len(timed(d.rows))} plans, 1 candidate, 120 frames"},
        {"target": "speed-up vs the published schedule on this machine", "goal": f">= {TARGET_SPEEDUP:.0f}x",
         "measured": f"{pub_t / dm['total']:.0f}x", "met": pub_t / dm["total"] >= TARGET_SPEEDUP,
         "note": f"published {pub_t:.1f} s ({pub_kind}) / default {dm['total']:.3f} s"},
        {"target": "speed-up vs published GMD on a data-centre GPU (110 s, paper)", "goal": f">= {TARGET_SPEEDUP:.0f}x",
         "measured": f"{PUBLISHED_GPU_SECONDS / dm['total']:.0f}x",
         "met": "n/a",  # another machine and other model sizes: no like-for-like comparison
         "note": "different hardware and model sizes: context only, not a target that can be met"},
    ]
    g1 = timed(d.goal["rows"])
    if g1:
        g_med = median([r["total"] for r in g1])
        R.targets.append({"target": "latency, 1 candidate, a goal on a map", "goal": f"<= {TARGET_LATENCY_ONE:.1f} s",
                          "measured": f"{g_med:.3f} s", "met": g_med <= TARGET_LATENCY_ONE,
                          "note": f"the goal task's {len(g1)} plans above (different pairs and maps)"})
    if R.published_kf and R.published_kf[0]["paired"] > 1:
        k = R.published_kf[0]
        R.targets.append({"target": "sampler's keyframe error vs the published stage 1 (paired)",
                          "goal": "no worse beyond noise: difference <= 2 s.e.",
                          "measured": f"{k['paired_diff']:+.4f} +- {k['se']:.4f} m",
                          "met": k["paired_diff"] <= 2 * k["se"],
                          "note": f"{k['paired']} keyframe requests: default {k['default_avg_err']:.4f} m, "
                                  f"published {k['published_avg_err']:.4f} m (snap off)"})
    c4 = [r for r in R.scaling_candidates if r["candidates"] == 4]
    if c4:
        R.targets.append({"target": "latency, node default (4 candidates)", "goal": f"<= {TARGET_LATENCY:.1f} s",
                          "measured": f"{c4[0]['total']:.3f} s", "met": c4[0]["total"] <= TARGET_LATENCY,
                          "note": f"scaling section, median of {c4[0]['reps']}"})


def limitations(b: Bench, R: BenchResults) -> None:
    """The limitations list, with the other processes' CPU share measured over the whole run."""
    lim = b.limitations + [
        "2 CPU cores, one process; latencies are wall-clock medians (perf_counter) of Planner.plan, "
        "text encoding included (LRU-cached per caption)",
        "quality is measured on the procedural data/synth set (not HumanML3D) with few requests "
        f"({len(b.cases)} keyframe, {sum(len(w.pairs) for w in b.worlds)} goal): differences of a few percent are noise",
        "FLOPs count only matmul/conv/bmm (torch's FLOP counter); the 2048^2 matmul rate is an empirical "
        "ceiling, not the chip's theoretical peak",
        "FID and R-precision of Table 3 are not computed (they need the HumanML3D evaluator networks); "
        "diversity (full mode only) is over few inputs",
        "the published schedule keeps our other settings (guidance clip, text encoder, model sizes): it is the same "
        "planner with 1000+1000 steps, not the published implementation",
    ]
    if R.provenance["kind"] != "trained":
        lim.insert(0, R.provenance["weights"])
    R.limitations = lim
    R.wall_seconds = elapsed()
    b1, m1 = _busy_seconds()
    other = max(0.0, (b1 - BUSY_START[0]) - (m1 - BUSY_START[1]))
    share = other / max(1e-9, elapsed() * (os.cpu_count() or 1))
    R.machine["other processes' CPU during the run (% of all cores)"] = round(100 * share, 1)
    log(f"other processes used {other:.0f} CPU-s during the run ({100 * share:.1f}% of the machine)")
    if share > 0.05:
        lim.insert(0, contention_note(share, b.args.threads))


# ------------------------------------------------------------------------------------ print + write
PUBLISHED_KF_COLUMNS = ["requests", "paired", "default_rejected", "published_rejected", "default_avg_err",
                        "published_avg_err", "paired_diff", "se"]
PRINTED = [
    ("Latency per plan (s)", "latency", ["setting", "kind", "plans", "stage1", "stage2", "select", "cleanup", "total", "cpu", "ratio_vs_default"]),
    ("Quality", "quality", ["setting", "kf_plans", "avg_err", "loc_err_20", "loc_err_50", "traj_err_20", "traj_err_50",
                            "skating", "gt_skating", "goal_plans", "collisions", "reached_20cm"]),
    ("Sampler keyframe error, paired with the published stage 1", "published_kf", PUBLISHED_KF_COLUMNS),
    ("Scaling: frames", "scaling_frames", ["frames", "reps", "stage1", "stage2", "total"]),
    ("Scaling: steps", "scaling_steps", ["steps", "kind", "reps", "stage1", "stage2", "total", "per_step_ms"]),
    ("Scaling: candidates", "scaling_candidates", ["candidates", "reps", "stage1", "stage2", "total", "per_candidate"]),
    ("Scaling: threads", "scaling_threads", ["threads", "reps", "stage1", "stage2", "total"]),
    ("Scaling: SDF", "scaling_sdf", ["cells", "reps", "median_s", "ns_per_cell"]),
    ("Table 3 ablation", "ablation", ["setting", "kf_plans", "avg_err", "loc_err_20", "loc_err_50", "traj_err_50",
                                      "skating", "latency_median", "note"]),
    ("Memory (MB)", "memory", ["what", "frames", "candidates", "mb"]),
    ("FLOPs", "flops", ["what", "value", "note"]),
    ("Targets", "targets", ["target", "goal", "measured", "met", "note"]),
    ("Cheaper settings", "sweep", ["setting", "latency_median", "avg_err", "loc_err_50", "traj_err_50", "skating",
                                   "collisions", "reached_20cm", "keeps_quality", "keeps_skating", "meets_1s"]),
]
CSV_TABLES = ("latency", "quality", "published_kf", "scaling_frames", "scaling_steps", "scaling_candidates", "scaling_threads",
              "scaling_sdf", "ablation", "memory", "flops", "sweep", "targets", "matmul")


def print_results(R: BenchResults) -> None:
    print()
    for title, key, cols in PRINTED:
        if getattr(R, key):
            print(f"## {title}\n{md_table(getattr(R, key), cols)}\n")
    print(R.latency_note)
    print(R.steps_note)
    print("Recommendation:", R.recommendation)


def write_results(b: Bench, R: BenchResults, out: str, doc: Optional[str]) -> None:
    """CSV tables, every cached plan (plans.csv), the plot, results.json and the doc."""
    for key in CSV_TABLES:
        if getattr(R, key):
            write_csv(os.path.join(out, f"{key}.csv"), getattr(R, key))
    write_csv(os.path.join(out, "machine.csv"), [{"key": k, "value": v} for k, v in R.machine.items()])
    plan_rows = []
    for k, v in b.run.cache.items():
        plan_rows.append({"task": k[0], "settings": json.dumps(dict(k[1])), "candidates": k[2], "case": k[3],
                          **{s: v.get(s) for s in STAGES}, "status": v.get("status")})
    write_csv(os.path.join(out, "plans.csv"), plan_rows)
    plot(os.path.join(out, "latency.png"), R)
    with open(os.path.join(out, "results.json"), "w") as f:
        json.dump(R.to_dict(), f, indent=1, default=lambda o: o.tolist() if hasattr(o, "tolist") else str(o))
    if doc:
        write_doc(doc, R, b.args)
        log(f"wrote {doc}")
    log(f"wrote {out}/*.csv, latency.png, results.json; whole run {elapsed():.0f} s")


# ------------------------------------------------------------------------------------ main
def main(argv=None):
    args = parse_args(argv)
    if args.rss_child:
        return rss_child(json.loads(args.rss_child))
    if args.from_json:
        return from_json(args)
    torch.set_num_threads(args.threads)
    q = args.quick
    out = args.out or os.path.join(HERE, "results", "quick" if q else "")
    os.makedirs(out, exist_ok=True)
    doc = args.doc if args.doc else (None if q else os.path.join(ROOT, "docs", "benchmarks.md"))
    R = BenchResults(command="PYTHONPATH=. HF_HUB_OFFLINE=1 python bench/run.py "
                     + " ".join(sys.argv[1:] if argv is None else argv), mode="quick" if q else "full")
    sec = R.section_seconds
    with section(sec, "machine"):
        R.machine, mm0 = machine_section(args, q)
    with section(sec, "load"):
        b = load_section(args, q, R)
    with section(sec, "default"):
        d = default_section(b)
    with section(sec, "published"):
        published_section(b, d, R)
    with section(sec, "published_kf"):
        published_keyframe_section(b, d, R)
    with section(sec, "scaling"):
        scaling_section(b, R)
    with section(sec, "flops"):
        fl, f_def = flops_section(b, d)
    with section(sec, "memory"):
        R.memory = memory_section(b)
    with section(sec, "ablation"):
        ablation_section(b, R)
    with section(sec, "sweep"):
        sweep_section(b, d, R)
    flops_rows(b, d, R, fl, f_def, mm0)
    targets(b, d, R)
    limitations(b, R)
    print_results(R)
    write_results(b, R, out, doc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
