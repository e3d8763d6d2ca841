"""Evaluate the planner and its models on the held-out split.

    python -m gmd_ros.evaluate [--models DIR | --runs DIR] [--data data/synth] [--num N] [--quick]
                               [--ablations] [--json out.json]

Three parts, all through :meth:`gmd_ros.planner.Planner.plan` at the planner's **default
settings** (``PlannerSettings()``; ``--config`` reads another YAML):

1. **Keyframe task** (the paper's Table 3, the metrics that need no HumanML3D evaluator), as
   published (``gmd-implementation-facts.md``, "Evaluation as published"): for each held-out
   motion (``<data>/test.txt``), 5 keyframes at distinct random frames in ``1 .. min(L, 120) - 1``
   of its ground-truth root trajectory (frame 0 is the start itself), the start pose from its
   first frame (root position and heading -> map-frame :class:`Pose2D` via ``gmd_ros.frames``;
   for canonical data the origin facing map +x), one of its captions, a 6 s (120-frame) request,
   one candidate, no map.  Metrics (``gmd_ros.motion.metrics``):

   - foot skating ratio of the delivered joints (``MotionResult.joints``, after the planner's foot
     clean-up when ``PlannerSettings.post.foot_cleanup``; HumanML3D frame, y up) and, as "raw", of the
     model's own output (``MotionResult.features`` -> joints, before any clean-up);
   - support: the share of frames in which at least one foot stands on the floor (toe below 5 cm,
     slower than 0.5 m/s; ``metrics.foot_contact_shares``), delivered and raw, beside the data's:
     a clean-up could remove skating by lifting the feet, and this shows whether it did;
   - Traj. err (share of samples with any keyframe farther than 20 / 50 cm), Loc. err (share of
     keyframes farther than it), Avg. err (mean keyframe distance, metres), measured at the
     *requested* keyframe frames on the root ground trajectory;
   - trajectory diversity: RMS distance of repeated samples (same inputs, other seeds) to their
     mean trajectory over the 120 frames, averaged over a subset of the inputs.

   The planner limits the walking speed (``max_speed``): a request whose keyframes need more time
   is *retimed* (duration and keyframe times stretched, ``long_goals="extend"``) or rejected.  Such
   samples are counted and reported as their own rows; the "all" row holds every returned plan and
   counts a rejected request as missing all its keyframes (Traj./Loc. err) with no distance.
   A ground-truth row gives the data's own foot skating ratio.
   ``--ablations`` adds Table 3's switches (single/two stage, tau, no p2p, no dense guidance).

2. **Maps**: collision rate and goal reach (within 20 cm) for random free start/goal pairs on
   ``maps/tb3_sandbox.yaml`` and procedural maps.  The core (:func:`procedural_map`,
   :func:`sample_pairs`, :func:`evaluate_pairs`) lives here; ``bench/planner_eval.py`` is a thin
   command-line wrapper around it.

3. **Text steering**: text-only requests (no goal, no keyframes: ``Planner.plan`` supports them
   as they are; only the start is imputed), 20 samples per prompt, 6 s each.  Mean root speed of
   "a person runs forward" vs "a person walks forward slowly" (gate: ratio >= 2), and for
   "a person walks backwards" the share of moving frames (root speed > 0.2 m/s) whose velocity
   points against the facing direction (heading from the features via
   ``representation.heading_to_yaw``), plus the mean signed forward speed.

Models: ``--models DIR`` (trajectory.safetensors + motion.safetensors; default the embedded
``models/``), or ``--runs DIR`` to evaluate the EMA weights of the training states
``DIR/trajectory/last.pt`` and ``DIR/motion/last.pt`` (an intermediate checkpoint while training
runs; :func:`model_from_training_state`; ``--export DIR`` also writes them as safetensors), or
``--trajectory FILE`` / ``--motion FILE`` for one model each (a model file or a ``last.pt``), or
``--tiny`` (random tiny models: a smoke test of this tool, not a measurement).
"""
from __future__ import annotations

import argparse
import csv
import json
import math
import os
import sys
import time
from dataclasses import dataclass, field
from typing import Callable, Optional, Sequence

import numpy as np
import torch

from . import frames
from .maps import OccupancyGrid, SignedDistanceField, least_clearance, load_map, sdf_from_grid
from .models.loading import model_dir
from .motion import metrics as M
from .motion.representation import features_to_joints, heading_to_yaw, root_from_features
from .plan_checks import goal_error
from .planner import Planner, PlannerSettings, load_settings
from .planning.settings import flatten
from .models.loading import share_file
from .types import FPS, Keyframe, MotionRequest, Pose2D, Status

__all__ = [
    "model_from_training_state", "load_planner", "KeyframeCase", "make_keyframe_cases",
    "run_keyframe_task", "summarize_keyframes", "keyframe_diversity", "ground_truth_row",
    "procedural_map", "sample_pairs", "evaluate_pairs", "map_eval", "text_steering",
    "motion_direction_stats", "smoothness_report", "ABLATIONS", "main",
]

HORIZON = 120          # frames: the published keyframe evaluation uses the first 6 s
NUM_KEYFRAMES = 5
THRESHOLDS = (0.2, 0.5)
RUN, SLOW, BACK = "a person runs forward", "a person walks forward slowly", "a person walks backwards"
MOVING_SPEED = 0.2     # m/s: frames slower than this do not count for the direction share


def default_map() -> str:
    """``maps/tb3_sandbox.yaml`` of the checkout, or of the ament install (``share/gmd_ros/maps``)."""
    path = share_file(os.path.join("maps", "tb3_sandbox.yaml"))
    if not os.path.isfile(path):
        raise FileNotFoundError(f"the default map {path} is missing (neither the checkout nor the install has it)")
    return path


def __getattr__(name: str):
    # DEFAULT_MAP is found when first read (a missing map is an error there, not at import)
    if name == "DEFAULT_MAP":
        return default_map()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ============================================================================ models
def model_from_training_state(path: str, data_root: Optional[str] = None, weights: str = "ema"):
    """A :class:`GMDModel` from a training state ``last.pt`` (``gmd_ros.train``) without touching
    the run: the config JSON, the data set's Mean/Std and the EMA weights (``weights="net"`` for the
    raw ones), built the way ``train.py`` builds its final model.  Returns ``(model, step)``."""
    from .data.humanml3d import HumanML3DDataset, stored_variant
    from .models.checkpoint import GMDModel
    from .models.projection import EmphasisProjection
    from .models.unet import TemporalUNet
    from .train import TrainConfig

    st = torch.load(path, map_location="cpu", weights_only=True)
    cfg = TrainConfig.from_dict(json.loads(st["config"]))
    step = int(st["step"])
    mcfg = cfg.model_config()
    projection = EmphasisProjection(**mcfg.projection) if mcfg.projection else None
    root = data_root or cfg.data.root
    if stored_variant(root) == "absolute":  # what HumanML3DDataset reads in that case
        mean = np.load(os.path.join(root, "Mean.npy"))
        std = np.load(os.path.join(root, "Std.npy"))
    else:
        ds = HumanML3DDataset(root, "train", cfg.data.window, cfg.data.min_len, absolute=True)
        mean, std = ds.mean, ds.std
    mcfg.info = {"data": str(cfg.data.root), "window": cfg.data.window, "kind": cfg.kind,
                 "steps": step, "source": os.path.abspath(path), "weights": weights}
    net = TemporalUNet(mcfg.unet)
    net.load_state_dict(st[weights])
    model = GMDModel(mcfg, torch.as_tensor(mean), torch.as_tensor(std), projection, net=net)
    return model.eval(), step


def _model_steps(model) -> Optional[int]:
    if model is None:  # the single-stage ablation loads no trajectory model
        return None
    info = getattr(model.config, "info", None) or {}
    s = info.get("steps")
    return int(s) if s is not None else None


def load_model_file(path: str, data_root: Optional[str] = None):
    """``(model, steps)`` from a model file (``.safetensors`` / gmd_ros torch file) or a training
    state ``last.pt`` (its EMA weights, :func:`model_from_training_state`)."""
    from .models.checkpoint import load_model

    if path.endswith(".pt"):
        try:
            st = torch.load(path, map_location="cpu", weights_only=True)
        except Exception:
            st = None
        if isinstance(st, dict) and "ema" in st and "config" in st:
            return model_from_training_state(path, data_root)
    m = load_model(path)
    return m, _model_steps(m)


def _tiny_planner(settings: PlannerSettings) -> Planner:
    """A planner over the tiny random models of :mod:`gmd_ros.models.tiny`."""
    from .models.tiny import tiny_motion_model, tiny_trajectory_model
    return Planner(tiny_trajectory_model(), tiny_motion_model(), settings)


def load_planner(models: Optional[str] = None, runs: Optional[str] = None, tiny: bool = False,
                 settings: Optional[PlannerSettings] = None, data_root: Optional[str] = None,
                 export: Optional[str] = None, trajectory: Optional[str] = None, motion: Optional[str] = None):
    """``(planner, description)`` from a model folder, training runs, or tiny random models.

    ``trajectory`` / ``motion`` name one model file each (a model file or a training state
    ``last.pt``) and take precedence over ``models`` / ``runs`` for that model."""
    s = settings or PlannerSettings()
    if tiny:
        return _tiny_planner(s), {"models": "tiny random (smoke test)"}
    if runs or trajectory or motion:
        d = model_dir(s.models, models)
        tp = trajectory or (os.path.join(runs, "trajectory", "last.pt") if runs
                            else os.path.join(d, s.models.trajectory_file))
        mp = motion or (os.path.join(runs, "motion", "last.pt") if runs else os.path.join(d, s.models.motion_file))
        traj, st1 = load_model_file(tp, data_root)
        mot, st2 = load_model_file(mp, data_root)
        if export:
            from .models.checkpoint import save_model
            save_model(os.path.join(export, "trajectory.safetensors"), traj)
            save_model(os.path.join(export, "motion.safetensors"), mot)
        desc = {"trajectory": os.path.abspath(tp), "trajectory_steps": st1,
                "motion": os.path.abspath(mp), "motion_steps": st2}
        for k, p in (("trajectory", tp), ("motion", mp)):
            if p.endswith(".pt"):
                desc[k] += " (EMA of a training state: intermediate checkpoint)"
        return Planner(traj, mot, s), desc
    p = Planner.from_default(s, model_dir=models)
    d = model_dir(s.models, models)
    return p, {"models": os.path.abspath(d), "trajectory_steps": _model_steps(p.traj_model),
               "motion_steps": _model_steps(p.motion_model)}


# ============================================================================ held-out data
def _read_meta(root: str) -> dict:
    p = os.path.join(root, "meta.csv")
    if not os.path.isfile(p):
        return {}
    with open(p, newline="") as fh:
        return {r["name"]: r for r in csv.DictReader(fh)}


def load_motion(root: str, name: str) -> np.ndarray:
    """Absolute-root ``(L, 263)`` features of one motion (converted if stored relative)."""
    from .data.humanml3d import stored_variant
    from .motion.representation import relative_to_absolute

    f = np.load(os.path.join(root, "new_joint_vecs", name + ".npy")).astype(np.float64)
    if stored_variant(root) != "absolute":
        f = np.asarray(relative_to_absolute(f))
    return f


def select_motions(root: str, split: str = "test", num: Optional[int] = None, seed: int = 0,
                   min_len: int = NUM_KEYFRAMES + 2) -> list:
    """Names of ``num`` motions of ``split`` in a seeded random order (all when ``num`` is None)."""
    from .data.humanml3d import read_split, read_texts

    names = read_split(root, split)
    order = np.random.default_rng(seed).permutation(len(names))
    out = []
    for i in order:
        n = names[int(i)]
        fp = os.path.join(root, "new_joint_vecs", n + ".npy")
        tp = os.path.join(root, "texts", n + ".txt")
        if not (os.path.isfile(fp) and os.path.isfile(tp)) or not read_texts(tp):
            continue
        if np.load(fp, mmap_mode="r").shape[0] < min_len:
            continue
        out.append(n)
        if num is not None and len(out) >= num:
            break
    return out


@dataclass
class KeyframeCase:
    """One keyframe-task input: map-frame start and keyframes (``frames`` at 20 fps), text."""

    name: str
    text: str
    start: Pose2D
    frames: np.ndarray        # (K,) int
    targets: np.ndarray       # (K, 2) map-frame x, y
    action: str = ""
    gt_xy: np.ndarray = field(default=None, repr=False)   # (min(L, HORIZON), 2) map frame
    gt_joints: np.ndarray = field(default=None, repr=False)  # HumanML3D frame, y up

    def request(self, seed: int, duration: float = HORIZON / FPS) -> MotionRequest:
        kfs = tuple(Keyframe(t=float(f) / FPS, x=float(x), y=float(y))
                    for f, (x, y) in zip(self.frames, self.targets))
        return MotionRequest(text=self.text, start=self.start, keyframes=kfs, duration=duration,
                             num_candidates=1, seed=int(seed))


def make_keyframe_cases(root: str, split: str = "test", num: int = 50, seed: int = 0,
                        n_keyframes: int = NUM_KEYFRAMES, horizon: int = HORIZON) -> list:
    """Keyframe-task inputs from held-out motions (see the module doc)."""
    from .data.humanml3d import read_texts

    meta = _read_meta(root)
    rng = np.random.default_rng(np.random.SeedSequence([int(seed), 10]))
    cases = []
    for name in select_motions(root, split, num, seed, min_len=n_keyframes + 2):
        f = load_motion(root, name)
        L = min(f.shape[0], horizon)
        r, xz, _ = root_from_features(f[:L])
        frames_k = np.sort(rng.choice(np.arange(1, L), size=n_keyframes, replace=False)).astype(np.int64)
        ident = Pose2D()
        sxy = frames.canonical_to_map(xz[0], ident)
        syaw = float(frames.yaw_canonical_to_map(float(heading_to_yaw(r[0])), ident))
        start = Pose2D(float(sxy[0]), float(sxy[1]), syaw)
        gt_xy = frames.canonical_to_map(np.asarray(xz, np.float64), ident)
        caps = [c for c, _, _ in read_texts(os.path.join(root, "texts", name + ".txt"))]
        text = caps[int(rng.integers(len(caps)))]
        cases.append(KeyframeCase(name, text, start, frames_k, gt_xy[frames_k], meta.get(name, {}).get("action", ""),
                                  gt_xy, np.asarray(features_to_joints(f[:L]))))
    return cases


# ============================================================================ keyframe task
def _plan_row(case: KeyframeCase, result, seconds: float, horizon: int = HORIZON) -> dict:
    row = dict(name=case.name, action=case.action, text=case.text, status=Status(result.status).name,
               frames=int(result.root.shape[0]), seconds=seconds)
    if result.root.shape[0] == 0:
        row.update(planned=False, retimed=False)
        return row
    T = result.root.shape[0]
    row["planned"] = True
    row["retimed"] = T != horizon
    xy = result.root[:, :2].astype(np.float64)
    if T < horizon:  # cannot happen for 6 s requests; keep the shapes safe
        xy = np.concatenate([xy, np.repeat(xy[-1:], horizon - T, 0)])
    row["xy"] = xy[:horizon]
    row["distances"] = np.linalg.norm(row["xy"][case.frames] - case.targets, axis=-1)
    # delivered motion: the result's map-frame joints (after the planner's foot clean-up when
    # settings.post.foot_cleanup), z up -> y up (skating is invariant to the planar pose of the start)
    delivered = frames.ros_to_hml(np.asarray(result.joints, np.float64))
    row["foot_skating"] = float(M.foot_skating_ratio(delivered))
    row["foot_support"] = M.foot_contact_shares(delivered)["support"]
    feats = result.features
    if feats.shape[0] == T:  # raw model output (one segment: features in the start's canonical frame)
        raw = features_to_joints(np.asarray(feats, np.float64))
        row["foot_skating_raw"] = float(M.foot_skating_ratio(raw))
        row["foot_support_raw"] = M.foot_contact_shares(raw)["support"]
    else:
        row["foot_skating_raw"] = row["foot_support_raw"] = float("nan")
    return row


def run_keyframe_task(planner: Planner, cases: Sequence[KeyframeCase], seed: int = 0,
                      progress: Optional[Callable[[int, int], None]] = None) -> list:
    """Plan every case once (seed ``seed + index``); per-sample rows (see :func:`summarize_keyframes`)."""
    rows = []
    for k, c in enumerate(cases):
        t0 = time.perf_counter()
        r = planner.plan(c.request(seed + k))
        row = _plan_row(c, r, time.perf_counter() - t0)
        row["message"] = r.message
        rows.append(row)
        if progress is not None:
            progress(k + 1, len(cases))
    return rows


def summarize_keyframes(rows: Sequence[dict], thresholds: Sequence[float] = THRESHOLDS,
                        n_keyframes: int = NUM_KEYFRAMES) -> dict:
    """Table 3 metrics over ``rows``; a request without a plan misses all its keyframes."""
    n = len(rows)
    planned = [r for r in rows if r["planned"]]
    out = dict(samples=n, planned=len(planned), rejected=n - len(planned),
               retimed=sum(r["retimed"] for r in planned), ok=sum(r["status"] == "OK" for r in rows))
    if not n:
        return out
    d = np.array([r["distances"] for r in planned], np.float64).reshape(len(planned), -1) if planned \
        else np.zeros((0, n_keyframes))
    miss = n - len(planned)
    for th in thresholds:
        far = d > th
        out[f"traj_err_{int(round(th * 100))}"] = (int(far.any(1).sum()) + miss) / n
        out[f"loc_err_{int(round(th * 100))}"] = (int(far.sum()) + miss * n_keyframes) / (n * n_keyframes)
    out["avg_err"] = float(d.mean()) if d.size else float("nan")
    out["foot_skating"] = float(np.mean([r["foot_skating"] for r in planned])) if planned else float("nan")
    for key in ("foot_skating_raw", "foot_support", "foot_support_raw"):
        vals = [r.get(key, float("nan")) for r in planned]
        out[key] = float(np.nanmean(vals)) if planned and not np.all(np.isnan(vals)) else float("nan")
    out["seconds_per_plan"] = float(np.mean([r["seconds"] for r in rows]))
    return out


def keyframe_diversity(planner: Planner, cases: Sequence[KeyframeCase], first_rows: Sequence[dict],
                       repeats: int = 3, seed: int = 0) -> dict:
    """Trajectory diversity: each case planned ``repeats`` more times (other seeds, same inputs)
    beside its row in ``first_rows``; mean over cases of the RMS distance to the mean trajectory."""
    vals = []
    for k, (c, row) in enumerate(zip(cases, first_rows)):
        samples = [row["xy"]] if row.get("planned") else []
        for j in range(repeats):
            r = planner.plan(c.request(seed + 100003 * (j + 1) + k))
            rr = _plan_row(c, r, 0.0)
            if rr["planned"]:
                samples.append(rr["xy"])
        if len(samples) >= 2:
            vals.append(M.trajectory_diversity(np.stack(samples)))
    return dict(diversity=float(np.mean(vals)) if vals else float("nan"), inputs=len(vals),
                samples_per_input=repeats + 1)


def ground_truth_row(cases: Sequence[KeyframeCase]) -> dict:
    """The held-out motions themselves (first 120 frames): foot skating; keyframe errors are 0."""
    fs = [M.foot_skating_ratio(c.gt_joints) for c in cases]
    sup = [M.foot_contact_shares(c.gt_joints)["support"] for c in cases]
    return dict(samples=len(cases), foot_skating=float(np.mean(fs)) if fs else float("nan"),
                foot_support=float(np.mean(sup)) if sup else float("nan"))


# Table 3's conditioning rows (paper Sec. 6.4) as PlannerSettings switches; the default is
# "two stage, tau = 100".  Emphasis projection cannot be switched off for a model trained with it.
ABLATIONS = [
    ("single stage, tau=0", {"ablation.two_stage": False, "imputation.tau": 0}),
    ("single stage, tau=100", {"ablation.two_stage": False, "imputation.tau": 100}),
    ("two stage, tau=100 (default)", {}),
    ("two stage, tau=300", {"imputation.tau": 300}),
    ("two stage, tau=500", {"imputation.tau": 500}),
    ("two stage, tau=700", {"imputation.tau": 700}),
    ("two stage, tau=900", {"imputation.tau": 900}),
    ("two stage, no p2p", {"ablation.p2p_imputation": False}),
    ("two stage, no dense guidance", {"stage1.guidance.dense": False, "stage2.guidance.dense": False}),
]


# ============================================================================ maps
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
    """``n`` (start, goal) poses in free space (inflated SDF > clearance), dmin..dmax apart, random yaws."""
    free = np.argwhere(sdf.values > clearance)  # (row j, col i)
    if len(free) == 0:
        raise ValueError("map has no free cells with clearance")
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


def evaluate_pairs(planner: Planner, sdf, pairs, candidates: int, duration: float, seed: int,
                   tol: float = 0.2, text: str = "a person walks") -> dict:
    """Plan each pair on ``sdf``: collisions (a root point with inflated SDF <= 0), goal reach (<= tol)."""
    rows = []
    for k, (s, g) in enumerate(pairs):
        req = MotionRequest(text=text, start=s, goal=g, duration=duration,
                            num_candidates=candidates, seed=seed + k)
        t0 = time.perf_counter()
        r = planner.plan(req, sdf=sdf)
        dt = time.perf_counter() - t0
        if r.root.shape[0]:
            err = goal_error(r.root, g)
            with torch.no_grad():
                clear = float(least_clearance(sdf, torch.tensor(r.root[:, :2])))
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


def map_eval(planner: Planner, maps: Optional[Sequence[str]] = None, procedural: int = 2, pairs: int = 100,
             candidates: int = 4, duration: float = 6.0, seed: int = 0, printer=print) -> dict:
    """Collisions and goal reach on map files (default: :func:`default_map`) and ``procedural``
    procedural maps (one rng for all)."""
    maps = [default_map()] if maps is None else maps
    worlds = [(os.path.basename(m), load_map(m)) for m in maps]
    worlds += [(f"procedural-{k}", procedural_map(seed + k)) for k in range(procedural)]
    rng = np.random.default_rng(seed)
    report = {}
    for name, grid in worlds:
        sdf = sdf_from_grid(grid)
        res = evaluate_pairs(planner, sdf, sample_pairs(sdf, pairs, rng), candidates, duration, seed)
        res["pass"] = res["collisions"] == 0 and res["reached_share"] >= 0.95
        if printer is not None:
            printer(f"{name}: {res['pairs']} pairs, collisions {res['collisions']}, reached<=20cm "
                    f"{100 * res['reached_share']:.1f}%, OK {100 * res['ok_share']:.1f}%, "
                    f"median err {res['median_goal_error']:.3f} m, {res['mean_seconds']:.2f} s/plan -> "
                    f"{'PASS' if res['pass'] else 'FAIL'}")
        report[name] = res
    return report


# ============================================================================ text steering
def motion_direction_stats(features: np.ndarray, moving_speed: float = MOVING_SPEED) -> dict:
    """Root speed and motion direction vs facing of ``(T, 263)`` absolute-root features.

    Velocity ``v_t = (xz_{t+1} - xz_t) * fps``; facing from the heading of frame t
    (``heading_to_yaw``: local ROS yaw, facing ``(cos, sin)`` in the start's planar frame).
    ``against_share``: share of moving frames (|v| > moving_speed) with ``v . facing < 0``.
    ``smoothed_speed``: mean speed of the root after a 5-frame moving average (frame-to-frame
    jitter of the root adds to ``mean_speed`` but not to it).
    """
    r, xz, _ = root_from_features(np.asarray(features, np.float64))
    v = frames.ground_hml_to_ros(np.diff(xz, axis=0)) * FPS        # (T-1, 2) local ROS
    yaw = np.asarray(heading_to_yaw(r[:-1]), np.float64)
    fwd = np.stack([np.cos(yaw), np.sin(yaw)], -1)
    speed = np.linalg.norm(v, axis=-1)
    along = (v * fwd).sum(-1)
    moving = speed > moving_speed
    from scipy.ndimage import uniform_filter1d
    xz_s = uniform_filter1d(np.asarray(xz, np.float64), size=5, axis=0, mode="nearest")
    smoothed = np.linalg.norm(np.diff(xz_s, axis=0), axis=-1) * FPS
    return dict(mean_speed=float(speed.mean()), smoothed_speed=float(smoothed.mean()),
                forward_speed=float(along.mean()),
                moving_share=float(moving.mean()),
                against_share=float((along[moving] < 0).mean()) if moving.any() else float("nan"))


def text_steering(planner: Planner, prompts: Sequence[str] = (RUN, SLOW, BACK), samples: int = 20,
                  duration: float = 6.0, seed: int = 0) -> dict:
    """Text-only plans (no goal, no keyframes), ``samples`` seeds per prompt; per-prompt means."""
    out = {}
    for p in prompts:
        stats, fails = [], 0
        for k in range(samples):
            r = planner.plan(MotionRequest(text=p, start=Pose2D(), duration=duration, num_candidates=1,
                                           seed=seed + k))
            if r.features.shape[0] < 2:
                fails += 1
                continue
            stats.append(motion_direction_stats(r.features))
        agg = {k: float(np.nanmean([s[k] for s in stats])) if stats else float("nan")
               for k in ("mean_speed", "smoothed_speed", "forward_speed", "moving_share", "against_share")}
        agg.update(samples=len(stats), failed=fails,
                   speed_sd=float(np.std([s["mean_speed"] for s in stats])) if stats else float("nan"))
        out[p] = agg
    if RUN in out and SLOW in out:
        out["run_slow_ratio"] = out[RUN]["mean_speed"] / max(out[SLOW]["mean_speed"], 1e-9)
        out["run_slow_ratio_smoothed"] = out[RUN]["smoothed_speed"] / max(out[SLOW]["smoothed_speed"], 1e-9)
    return out


def smoothness_report(planner: Planner, root: str, split: str = "test", per_group: int = 5, seed: int = 0,
                      still_samples: int = 5, printer: Callable[[str], None] = print) -> dict:
    """Jitter (cm, ``metrics.jitter``), mean joint jerk (m/s^3) and stride amplitude (m,
    ``metrics.stride_amplitude``: how far the toes swing about the pelvis) of the data, the
    model's own joints (``MotionResult.features`` decoded, before any clean-up) and the delivered
    joints (``MotionResult.joints``), on matched prompts: per action group (walks, runs, turns, stands),
    ``per_group`` held-out motions of ``split`` (``meta.csv`` actions), each planned text-only for
    6 s with its own first caption (seed ``seed + k``) beside its first 120 frames; plus the prompt
    "a person stands still" (``still_samples`` seeds). Prints a table; returns the numbers."""
    from .data.humanml3d import read_texts

    groups = {"walks": ("walk", "walk_style"), "runs": ("run", "jog"),
              "turns": ("walk_turn", "run_turn", "arc", "turn_in_place"), "stands": ("stand",)}
    meta = _read_meta(root)
    names = select_motions(root, split, None, seed, min_len=HORIZON // 2)

    def stats(joint_list):
        return dict(jitter=float(np.mean([M.jitter(j) for j in joint_list])),
                    jerk=float(np.mean([M.mean_jerk(j) for j in joint_list])),
                    stride=float(np.mean([M.stride_amplitude(j) for j in joint_list])), n=len(joint_list))

    def plan(text, k):
        r = planner.plan(MotionRequest(text=text, start=Pose2D(), duration=HORIZON / FPS, seed=seed + k))
        if r.features.shape[0] < 4:
            return None
        return features_to_joints(np.asarray(r.features, np.float64)), np.asarray(r.joints, np.float64)

    out, k = {}, 0
    for g, actions in groups.items():
        picked = [n for n in names if meta.get(n, {}).get("action") in actions][:per_group]
        data, own, dlv = [], [], []
        for n in picked:
            data.append(features_to_joints(load_motion(root, n)[:HORIZON]))
            res = plan(read_texts(os.path.join(root, "texts", n + ".txt"))[0][0], k)
            k += 1
            if res is not None:
                own.append(res[0])
                dlv.append(res[1])
        if picked:
            out[g] = {"data": stats(data), "own": stats(own) if own else None,
                      "delivered": stats(dlv) if dlv else None}
    still = [r for r in (plan("a person stands still", 1000 + i) for i in range(still_samples)) if r]
    if still:
        out["prompt: a person stands still"] = {"data": None, "own": stats([r[0] for r in still]),
                                                "delivered": stats([r[1] for r in still])}
    printer(f"\n## Smoothness (text-only 6 s plans with the captions of {per_group} held-out motions per "
            f"group; jitter = RMS of joints minus their Gaussian-smoothed copy, sigma 2 frames, cm)\n")
    printer("| group | data jitter | model's own jitter | delivered jitter | delivered / data | "
            "data jerk | own jerk | delivered jerk | data stride (m) | own stride (m) |")
    printer("|---|---|---|---|---|---|---|---|---|---|")
    for g, r in out.items():
        cell = lambda s, key, f="{:.2f}": f.format(s[key]) if s else "-"  # noqa: E731
        ratio = f"{r['delivered']['jitter'] / r['data']['jitter']:.2f}x" if r["data"] and r["delivered"] else "-"
        printer(f"| {g} | {cell(r['data'], 'jitter')} | {cell(r['own'], 'jitter')} | "
                f"{cell(r['delivered'], 'jitter')} | {ratio} | {cell(r['data'], 'jerk', '{:.0f}')} | "
                f"{cell(r['own'], 'jerk', '{:.0f}')} | {cell(r['delivered'], 'jerk', '{:.0f}')} | "
                f"{cell(r['data'], 'stride', '{:.3f}')} | {cell(r['own'], 'stride', '{:.3f}')} |")
    return out


# ============================================================================ printing
def _pct(x):
    return "   -  " if x is None or (isinstance(x, float) and math.isnan(x)) else f"{100 * x:5.1f}%"


def _num(x, f="{:.3f}"):
    return "  -  " if x is None or (isinstance(x, float) and math.isnan(x)) else f.format(x)


def keyframe_table(rows: Sequence[tuple]) -> str:
    """Markdown table of ``(label, summary)`` rows."""
    head = ("| rows | n | plans (retimed / rejected) | Foot skating | Foot skating (raw) | Support (raw) "
            "| Traj. err 20 cm | Traj. err 50 cm | Loc. err 20 cm | Loc. err 50 cm | Avg. err (m) | Diversity (m) "
            "| s/plan |")
    lines = [head, "|" + "---|" * 13]
    for label, s in rows:
        plans = f"{s.get('planned', '-')} ({s.get('retimed', '-')} / {s.get('rejected', '-')})" \
            if "planned" in s else "-"
        lines.append(f"| {label} | {s.get('samples', '-')} | {plans} | {_num(s.get('foot_skating'))} "
                     f"| {_num(s.get('foot_skating_raw'))} "
                     f"| {_pct(s.get('foot_support'))} ({_pct(s.get('foot_support_raw'))}) "
                     f"| {_pct(s.get('traj_err_20'))} | {_pct(s.get('traj_err_50'))} "
                     f"| {_pct(s.get('loc_err_20'))} | {_pct(s.get('loc_err_50'))} "
                     f"| {_num(s.get('avg_err'))} | {_num(s.get('diversity'))} "
                     f"| {_num(s.get('seconds_per_plan'), '{:.2f}')} |")
    return "\n".join(lines)


def map_table(report: dict) -> str:
    lines = ["| map | pairs | collisions | reached <= 20 cm | status OK | median goal err (m) | s/plan | gate |",
             "|---|---|---|---|---|---|---|---|"]
    for name, r in report.items():
        lines.append(f"| {name} | {r['pairs']} | {r['collisions']} | {_pct(r['reached_share'])} "
                     f"| {_pct(r['ok_share'])} | {_num(r['median_goal_error'])} | {_num(r['mean_seconds'], '{:.2f}')} "
                     f"| {'PASS' if r['pass'] else 'FAIL'} |")
    return "\n".join(lines)


def text_table(res: dict) -> str:
    lines = ["| prompt | samples | mean root speed (m/s) | sd | smoothed speed (m/s) | mean forward speed (m/s) "
             "| moving frames | moving frames against heading |", "|---|---|---|---|---|---|---|---|"]
    for p, r in res.items():
        if not isinstance(r, dict):
            continue
        lines.append(f"| {p} | {r['samples']} | {_num(r['mean_speed'])} | {_num(r['speed_sd'])} "
                     f"| {_num(r['smoothed_speed'])} "
                     f"| {_num(r['forward_speed'], '{:+.3f}')} | {_pct(r['moving_share'])} | {_pct(r['against_share'])} |")
    if "run_slow_ratio" in res:
        lines.append("")
        lines.append(f"run / walk-slowly speed ratio: {res['run_slow_ratio']:.2f} (mean root speed; "
                     f"{res.get('run_slow_ratio_smoothed', float('nan')):.2f} with the smoothed speed)")
    return "\n".join(lines)


def gates(kf: dict, text: Optional[dict], maps: Optional[dict], kf_sampled: Optional[dict] = None) -> list:
    """``(name, value, passed)`` for the acceptance gates.  ``kf_sampled``: the keyframe task with
    ``keyframe_snap`` off (the sampler's own keyframe errors), judged beside the default's."""
    g = []
    if kf:
        g = [("foot skating <= 0.05", kf.get("foot_skating"), kf.get("foot_skating", 1) <= 0.05),
             ("foot skating of the model's own joints (before foot clean-up) <= 0.05", kf.get("foot_skating_raw"),
              kf.get("foot_skating_raw", 1) <= 0.05),
             ("Avg. err <= 0.05 m", kf.get("avg_err"), kf.get("avg_err", 1) <= 0.05),
             ("Loc. err (50 cm) <= 1 %", kf.get("loc_err_50"), kf.get("loc_err_50", 1) <= 0.01)]
    if kf_sampled:
        g += [("Avg. err <= 0.05 m, sampler alone (keyframe_snap off)", kf_sampled.get("avg_err"),
               kf_sampled.get("avg_err", 1) <= 0.05),
              ("Loc. err (50 cm) <= 1 %, sampler alone (keyframe_snap off)", kf_sampled.get("loc_err_50"),
               kf_sampled.get("loc_err_50", 1) <= 0.01)]
    if text:
        ratio = text.get("run_slow_ratio", float("nan"))
        g.append(("run / walk slowly speed ratio >= 2", ratio, ratio >= 2))
        b = text.get(BACK, {})
        g.append(("walks backwards: moves against heading (> 50 % of moving frames, forward speed < 0)",
                  b.get("against_share"), b.get("against_share", 0) > 0.5 and b.get("forward_speed", 1) < 0))
    if maps:
        for name, r in maps.items():
            g.append((f"{name}: 0 collisions, >= 95 % reached", (r["collisions"], r["reached_share"]), r["pass"]))
    return g


def _jsonable(o):
    if isinstance(o, dict):
        return {str(k): _jsonable(v) for k, v in o.items() if k not in ("xy",)}
    if isinstance(o, (list, tuple)):
        return [_jsonable(v) for v in o]
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    if isinstance(o, float) and not math.isfinite(o):
        return None
    return o


# ============================================================================ CLI
def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m gmd_ros.evaluate", description=__doc__.split("\n\n")[0])
    ap.add_argument("--models", help="folder with trajectory.safetensors and motion.safetensors (default: models/)")
    ap.add_argument("--runs", help="evaluate the EMA of DIR/trajectory/last.pt and DIR/motion/last.pt instead")
    ap.add_argument("--trajectory", help="trajectory model file or training state last.pt (overrides --models/--runs)")
    ap.add_argument("--motion", help="motion model file or training state last.pt (overrides --models/--runs)")
    ap.add_argument("--export", help="with --runs/--trajectory/--motion: also write the models as safetensors here")
    ap.add_argument("--tiny", action="store_true", help="random tiny models (smoke test of this tool)")
    ap.add_argument("--data", default="data/synth", help="HumanML3D-layout data folder (held-out split)")
    ap.add_argument("--split", default="test")
    ap.add_argument("--config", help="planner YAML (default: PlannerSettings() defaults)")
    ap.add_argument("--num", type=int, default=None, help="keyframe-task samples (default 60; --quick 8)")
    ap.add_argument("--diversity-inputs", type=int, default=None, help="inputs repeated for diversity (default 10)")
    ap.add_argument("--diversity-repeats", type=int, default=3, help="extra seeds per diversity input")
    ap.add_argument("--text-samples", type=int, default=None, help="samples per steering prompt (default 20)")
    ap.add_argument("--map", action="append", default=None, help="map yaml (repeatable; default maps/tb3_sandbox.yaml)")
    ap.add_argument("--procedural", type=int, default=None, help="procedural maps (default 2)")
    ap.add_argument("--pairs", type=int, default=None, help="start/goal pairs per map (default 20)")
    ap.add_argument("--candidates", type=int, default=4, help="candidates per map plan (as bench/planner_eval.py)")
    ap.add_argument("--ablations", action="store_true", help="Table 3 rows via PlannerSettings switches")
    ap.add_argument("--ablation-num", type=int, default=None, help="samples per ablation row (default 20)")
    ap.add_argument("--skip", action="append", default=[], choices=["keyframes", "maps", "text"])
    ap.add_argument("--quick", action="store_true", help="small sizes everywhere (a smoke run)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, help="torch CPU threads (1 is faster on a busy machine)")
    ap.add_argument("--json", help="write every number (and per-sample rows) here")
    return ap


@dataclass(frozen=True)
class RunSizes:
    """How much each report runs (the full defaults, or ``--quick``'s, unless given)."""
    num: int
    div_inputs: int
    div_repeats: int
    text_samples: int
    procedural: int
    pairs: int
    ablation_num: int

    @classmethod
    def from_args(cls, a) -> "RunSizes":
        def size(v, full, quick):
            return v if v is not None else (quick if a.quick else full)
        return cls(num=size(a.num, 60, 8), div_inputs=size(a.diversity_inputs, 10, 2),
                   div_repeats=1 if a.quick and a.diversity_repeats == 3 else a.diversity_repeats,
                   text_samples=size(a.text_samples, 20, 3), procedural=size(a.procedural, 2, 1),
                   pairs=size(a.pairs, 20, 3), ablation_num=size(a.ablation_num, 20, 3))


def _keyframe_table_rows(rows, kf_summary, kf_sampled, in_time, retimed, gt) -> tuple:
    """``(table rows, per-action rows)`` of the keyframe report."""
    table_rows = [("ground truth (held-out motions)", dict(gt, avg_err=0.0, traj_err_20=0.0, traj_err_50=0.0,
                                                           loc_err_20=0.0, loc_err_50=0.0)),
                  ("GMD planner, all requests", kf_summary),
                  ("  the same, keyframe_snap off (the sampler's own keyframe error)", kf_sampled or {}),
                  ("  planned at the requested timing", in_time),
                  ("  retimed by the planner (keyframes too fast)", retimed)]
    by_action = {}
    for r in rows:
        by_action.setdefault(r["action"] or "?", []).append(r)
    action_rows = [(f"  action {k}", summarize_keyframes(v)) for k, v in sorted(by_action.items())]
    return table_rows, action_rows


def keyframe_report(planner: Planner, a, sz: RunSizes, report: dict) -> tuple:
    """The keyframe task on the held-out motions: printed tables, ``report["keyframes"]``; returns
    ``(cases, summary, summary with keyframe_snap off or None)``."""
    t0 = time.perf_counter()
    settings = planner.settings
    cases = make_keyframe_cases(a.data, a.split, sz.num, a.seed)
    rows = run_keyframe_task(planner, cases, a.seed)
    kf_summary = summarize_keyframes(rows)
    div = keyframe_diversity(planner, cases[:sz.div_inputs], rows[:sz.div_inputs], sz.div_repeats, a.seed)
    kf_summary.update(diversity=div["diversity"], diversity_inputs=div["inputs"],
                      diversity_samples_per_input=div["samples_per_input"])
    kf_sampled = None
    if settings.post.keyframe_snap:  # the same requests without the snap: what the sampler reached
        p_raw = Planner(planner.traj_model, planner.motion_model, settings.updated({"post.keyframe_snap": False}))
        kf_sampled = summarize_keyframes(run_keyframe_task(p_raw, cases, a.seed))
    in_time = summarize_keyframes([r for r in rows if r["planned"] and not r["retimed"]])
    retimed = summarize_keyframes([r for r in rows if r["planned"] and r["retimed"]])
    gt = ground_truth_row(cases)
    table_rows, action_rows = _keyframe_table_rows(rows, kf_summary, kf_sampled, in_time, retimed, gt)
    kf_time = time.perf_counter() - t0
    print(f"\n## Keyframe task ({len(cases)} held-out motions of {a.data}/{a.split}.txt, "
          f"{NUM_KEYFRAMES} keyframes in the first {HORIZON} frames; diversity over {div['inputs']} inputs "
          f"x {div['samples_per_input']} seeds; {kf_time:.0f} s)\n")
    print(keyframe_table(table_rows))
    print("\nper action (all requests):\n")
    print(keyframe_table(action_rows))
    report["keyframes"] = dict(summary=kf_summary, sampled=kf_sampled, in_time=in_time, retimed=retimed,
                               ground_truth=gt, by_action={k: s for k, s in action_rows}, seconds=kf_time,
                               rows=[{k: v for k, v in r.items() if k != "xy"} for r in rows])
    return cases, kf_summary, kf_sampled


def ablation_report(planner: Planner, cases, a, sz: RunSizes, report: dict) -> None:
    """Table 3's switches on the first ``ablation_num`` cases, each with ``keyframe_snap`` off."""
    t0 = time.perf_counter()
    ab_cases = cases[:sz.ablation_num]
    n_div = min(sz.div_inputs, 5)
    ab_rows = []
    for label, ov in ABLATIONS:
        s2 = planner.settings.updated({"post.keyframe_snap": False, **ov})  # Table 3 measures the sampler
        p2 = Planner(planner.traj_model, planner.motion_model, s2)
        rr = run_keyframe_task(p2, ab_cases, a.seed)
        summ = summarize_keyframes(rr)
        summ["diversity"] = keyframe_diversity(p2, ab_cases[:n_div], rr[:n_div], 1, a.seed)["diversity"]
        ab_rows.append((label, summ))
    print(f"\n## Table 3 ablations (keyframe_snap off in every row; {len(ab_cases)} samples per row, diversity over "
          f"{min(n_div, len(ab_cases))} inputs x 2 seeds; {time.perf_counter() - t0:.0f} s)\n")
    print(keyframe_table(ab_rows))
    report["ablations"] = {k: s for k, s in ab_rows}


def map_report(planner: Planner, a, sz: RunSizes, report: dict) -> dict:
    """Collisions and goal reach on the maps (``--map`` or the default map) and procedural maps."""
    t0 = time.perf_counter()
    maps = a.map if a.map is not None else [default_map()]
    print(f"\n## Maps ({sz.pairs} random free start/goal pairs per map, 1-4 m apart, random yaws, "
          f"6 s, {a.candidates} candidates, text 'a person walks')\n")
    maps_res = map_eval(planner, maps, sz.procedural, sz.pairs, a.candidates, 6.0, a.seed, printer=None)
    print(map_table(maps_res))
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    report["maps"] = maps_res
    return maps_res


def text_report(planner: Planner, a, sz: RunSizes, report: dict) -> dict:
    """Text steering: speed and direction of text-only plans."""
    t0 = time.perf_counter()
    text_res = text_steering(planner, samples=sz.text_samples, seed=a.seed)
    print(f"\n## Text steering ({sz.text_samples} text-only samples per prompt, 6 s, no goal; "
          f"moving = root speed > {MOVING_SPEED} m/s; {time.perf_counter() - t0:.0f} s)\n")
    print(text_table(text_res))
    report["text"] = text_res
    return text_res


def main(argv=None) -> int:
    a = _parser().parse_args(argv)
    try:
        sys.stdout.reconfigure(line_buffering=True)
    except (AttributeError, ValueError):
        pass
    if a.threads:
        torch.set_num_threads(a.threads)
    sz = RunSizes.from_args(a)
    settings = load_settings(a.config) if a.config else PlannerSettings()
    t_all = time.perf_counter()
    planner, desc = load_planner(a.models, a.runs, a.tiny, settings, a.data, a.export, a.trajectory, a.motion)
    print(f"models: {desc}")
    print(f"planner settings: {'defaults (PlannerSettings())' if not a.config else a.config}; "
          f"steps {settings.stage1.steps}+{settings.stage2.steps}")
    report = {"command": "python -m gmd_ros.evaluate " + " ".join(argv if argv is not None else sys.argv[1:]),
              "models": desc, "settings": flatten(settings), "data": a.data}
    kf_summary, text_res, maps_res, kf_sampled = {}, None, None, None
    if "keyframes" not in a.skip:
        cases, kf_summary, kf_sampled = keyframe_report(planner, a, sz, report)
        if a.ablations:
            ablation_report(planner, cases, a, sz, report)
    if "maps" not in a.skip:
        maps_res = map_report(planner, a, sz, report)
    if "text" not in a.skip:
        text_res = text_report(planner, a, sz, report)
    report["smoothness"] = smoothness_report(planner, a.data, a.split, 2 if a.quick else 5, a.seed, 2 if a.quick else 5)
    print("\n## Gates\n")
    g = gates(kf_summary, text_res, maps_res, kf_sampled)
    for name, val, ok in g:
        print(f"- {'PASS' if ok else 'FAIL'}: {name} (value {val})")
    report["gates"] = [dict(name=n, value=v, passed=bool(ok)) for n, v, ok in g]
    report["seconds"] = time.perf_counter() - t_all
    print(f"\ntotal {report['seconds']:.0f} s")
    if a.json:
        with open(a.json, "w") as f:
            json.dump(_jsonable(report), f, indent=2)
    return 0


if __name__ == "__main__":
    sys.exit(main())
