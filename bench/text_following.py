"""Does a plan do what its text says?  Pass rate per behaviour (``gmd_ros.text_checks``).

Three columns per behaviour:

* ``data``: the check on the training motions themselves (procedural set ``--data-seed``, its
  first ``--data-num`` motions, each under the behaviour its caption descriptors name), and on
  their mirror images under the mirrored behaviour (``data mirrored``).  A check that the data
  fails is a wrong check.
* ``model, data phrasing``: text-only planner requests (node defaults: 6 s, 4 candidates) for
  the prompts of ``bench/text_following/data_phrasing.txt`` (captions the templates produce),
  every seed of ``--seeds``;
* ``model, paraphrase``: the same for ``bench/text_following/paraphrases.txt``, prompts written
  for this benchmark and held out of training and tuning.

Each model column has two figures: ``alone``, the check on the model's own joints (the chosen
candidate's output features decoded), and ``delivered``, on the joints the planner delivers
(after its foot clean-up).

Then the totals, the left/right prompts on the correct side, the drift of the "stand" plans and
the final speed of the "stop" plans.  Seeds: ``--seeds heldout`` (the default, 1001-1003: for
reporting) or ``--seeds dev`` (1-2: for trying things); or a list.

    python bench/text_following.py [--quick] [--threads 1] [--motion FILE] [--trajectory FILE]
                                   [--seeds heldout|dev|N ...] [--only data|model] [--cfg W [W2]]
                                   [--phrasing data|paraphrase|both] [--behaviours B ...] [--json OUT]
"""
from __future__ import annotations

import argparse
import collections
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from gmd_ros import text_checks as tc  # noqa: E402

HERE = os.path.dirname(os.path.abspath(__file__))
DATA_PHRASING = os.path.join(HERE, "text_following", "data_phrasing.txt")
PARAPHRASES = os.path.join(HERE, "text_following", "paraphrases.txt")
HELD_OUT_SEEDS = (1001, 1002, 1003)
DEV_SEEDS = (1, 2)


def read_prompts(path: str) -> list[tuple[str, str]]:
    """``[(behaviour, prompt)]`` of a prompt file (``behaviour<TAB>prompt`` lines, # comments)."""
    out = []
    with open(path) as fh:
        for line in fh:
            line = line.rstrip("\n")
            if not line.strip() or line.lstrip().startswith("#"):
                continue
            b, p = line.split("\t", 1)
            if b not in tc.CHECKS:
                raise ValueError(f"{path}: unknown behaviour {b!r}")
            out.append((b, p.strip()))
    return out


def data_pass_rates(num: int, seed: int = 0) -> dict:
    """``{(behaviour, mirrored): [ok, ...]}`` over the first ``num`` motions of the procedural set."""
    from gmd_ros.data import synth
    res = collections.defaultdict(list)
    for i in range(num):
        prog = synth.make_program(synth.motion_seed(seed, i))
        bs = tc.behaviours_of_program(prog.action, prog.desc, prog.style)
        if not bs:
            continue
        joints, _, _ = synth.generate_motion(seed, i)
        mirrored = synth.mirror_joints(joints)
        for b in bs:
            res[(b, False)].append(tc.check(b, joints).ok)
            res[(tc.MIRROR_OF.get(b, b), True)].append(tc.check(tc.MIRROR_OF.get(b, b), mirrored).ok)
    return res


def delivered_joints_hml(result) -> np.ndarray:
    """The plan's delivered joints (map frame, start at the origin facing +x) in the HumanML3D frame."""
    from gmd_ros import frames
    return np.asarray(frames.ros_to_hml(np.asarray(result.joints, dtype=np.float64)))


def model_joints_hml(result) -> np.ndarray:
    """The model's own joints of the plan: its output features decoded (canonical frame, before the
    planner's foot clean-up)."""
    from gmd_ros.motion.representation import features_to_joints
    return np.asarray(features_to_joints(np.asarray(result.features, dtype=np.float32), absolute=True), np.float64)


def _verdict(b: str, joints) -> dict:
    m = tc.measure(joints)
    v = tc.CHECKS[b](m)
    return {"ok": v.ok, "side": v.side, "why": v.why, "drift": m.drift, "final_speed": m.final_speed,
            "net_yaw_deg": m.net_yaw_deg}


def run_model(planner, prompts, seeds, duration: float, candidates: int, log=print) -> list[dict]:
    """One row per plan: the verdict on the delivered joints (``ok``, ``side``, ...) and on the
    model's own joints (``model``: the same keys)."""
    from gmd_ros.types import MotionRequest
    rows = []
    for b, prompt in prompts:
        for seed in seeds:
            r = planner.plan(MotionRequest(text=prompt, duration=duration, num_candidates=candidates, seed=int(seed)))
            if not r.ok:
                fail = {"ok": False, "side": None, "why": f"plan failed: {r.message}"}
                rows.append({"behaviour": b, "prompt": prompt, "seed": seed, **fail, "model": dict(fail)})
                continue
            rows.append({"behaviour": b, "prompt": prompt, "seed": seed, **_verdict(b, delivered_joints_hml(r)),
                         "model": _verdict(b, model_joints_hml(r))})
        done = [x for x in rows if x["prompt"] == prompt]
        log(f"  {b:15s} delivered {sum(x['ok'] for x in done)}/{len(done)}, model {sum(x['model']['ok'] for x in done)}"
            f"/{len(done)}  {prompt!r}  [{done[-1]['why']}]")
    return rows


def _rate(xs) -> str:
    return f"{100 * np.mean(xs):5.1f} % ({len(xs):3d})" if len(xs) else "      -      "


def summary(rows: list[dict]) -> dict:
    lr = [r for r in rows if r["behaviour"] in tc.LEFT_RIGHT]
    stand = [r["drift"] for r in rows if r["behaviour"] == "stand" and "drift" in r]
    stop = [r["final_speed"] for r in rows if r["behaviour"] == "stop" and "final_speed" in r]
    return {
        "pass": float(np.mean([r["ok"] for r in rows])) if rows else float("nan"), "n": len(rows),
        "left_right_correct_side": float(np.mean([r["side"] == tc.LEFT_RIGHT[r["behaviour"]] for r in lr])) if lr else float("nan"),
        "left_right_wrong_side": float(np.mean([r["side"] == -tc.LEFT_RIGHT[r["behaviour"]] for r in lr])) if lr else float("nan"),
        "n_left_right": len(lr),
        "stand_drift_max": float(np.max(stand)) if stand else float("nan"),
        "stand_drift_median": float(np.median(stand)) if stand else float("nan"),
        "stand_within_0.3": float(np.mean(np.array(stand) <= 0.3)) if stand else float("nan"),
        "stop_final_speed_max": float(np.max(stop)) if stop else float("nan"),
        "stop_below_0.15": float(np.mean(np.array(stop) < 0.15)) if stop else float("nan"),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="1 prompt per behaviour, 2 seeds, 200 data motions")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--motion", help="motion model file (default: the shipped one)")
    ap.add_argument("--trajectory", help="trajectory model file (default: the shipped one)")
    ap.add_argument("--seeds", nargs="+", default=["heldout"], help="heldout | dev | a list of ints")
    ap.add_argument("--only", choices=["data", "model"], help="only the data column / only the model columns")
    ap.add_argument("--phrasing", choices=["data", "paraphrase", "both"], default="both")
    ap.add_argument("--behaviours", nargs="+", help="only these behaviours")
    ap.add_argument("--data-num", type=int, default=1000)
    ap.add_argument("--data-seed", type=int, default=0)
    ap.add_argument("--cfg", type=float, nargs="+", help="classifier-free guidance weight of stage 1 and stage 2 "
                    "(one value: both; default: the planner's, 2.5)")
    ap.add_argument("--zero-side-features", action="store_true",
                    help="ablation: a '+sides' model's side-feature weights set to zero (the sentence embedding alone)")
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--config", help="planner YAML (default: PlannerSettings() defaults)")
    ap.add_argument("--candidates", type=int, default=4)
    ap.add_argument("--json", help="write every plan's verdict and the summaries here")
    a = ap.parse_args(argv)

    import torch
    torch.set_num_threads(a.threads)
    if a.seeds == ["heldout"]:
        seeds = list(HELD_OUT_SEEDS)
    elif a.seeds == ["dev"]:
        seeds = list(DEV_SEEDS)
    else:
        seeds = [int(s) for s in a.seeds]
    per_prompt = None
    if a.quick:
        seeds, per_prompt, a.data_num = seeds[:2], 1, min(a.data_num, 200)
    behaviours = a.behaviours or tc.BEHAVIOURS

    def pick(path):
        seen = collections.Counter()
        out = []
        for b, p in read_prompts(path):
            if b in behaviours and (per_prompt is None or seen[b] < per_prompt):
                seen[b] += 1
                out.append((b, p))
        return out

    t0 = time.perf_counter()
    data = {}
    if a.only != "model":
        data = data_pass_rates(a.data_num, a.data_seed)
        print(f"data: {a.data_num} motions of set {a.data_seed} checked in {time.perf_counter() - t0:.0f} s", flush=True)
    rows = {"data": [], "paraphrase": []}
    if a.only != "data":
        from gmd_ros.planner import Planner, PlannerSettings, load_settings
        settings = load_settings(a.config) if a.config else PlannerSettings()
        if a.cfg:
            settings.stage1.cfg, settings.stage2.cfg = a.cfg[0], a.cfg[-1]
        if a.motion or a.trajectory:
            planner = Planner.from_files(a.trajectory, a.motion, settings)
        else:
            planner = Planner.from_default(settings)
        if a.zero_side_features:
            import torch as _t
            from gmd_ros.models.text import SIDE_DIM, text_dim
            for model in (planner.traj_model, planner.motion_model):
                name = model.text_encoder_name if model is not None else ""
                if "+sides" in name.lower():
                    i = text_dim(name[:name.lower().index("+sides")])  # the side features' first column
                    with _t.no_grad():
                        model.net.embed_text.weight[:, i:i + SIDE_DIM] = 0.0
                    print(f"  {model.kind} model: side-feature weights zeroed", flush=True)
        print(f"models: trajectory {a.trajectory or 'shipped'}, motion {a.motion or 'shipped'}; cfg "
              f"{settings.stage1.cfg} / {settings.stage2.cfg}", flush=True)
        planner.warmup()
        for key, path in (("data", DATA_PHRASING), ("paraphrase", PARAPHRASES)):
            if a.phrasing not in (key, "both"):
                continue
            print(f"model, {key} phrasing (seeds {seeds}):", flush=True)
            t1 = time.perf_counter()
            rows[key] = run_model(planner, pick(path), seeds, a.duration, a.candidates)
            print(f"  {len(rows[key])} plans in {time.perf_counter() - t1:.0f} s", flush=True)

    alone = {k: [dict(r["model"], behaviour=r["behaviour"]) for r in v] for k, v in rows.items()}
    print()
    print(f"{'':16s} {'':14s} {'':14s} {'model, data phrasing':^33s} {'model, paraphrase':^33s}")
    print(f"{'behaviour':16s} {'data':>14s} {'data mirrored':>14s} {'alone':>16s} {'delivered':>16s} "
          f"{'alone':>16s} {'delivered':>16s}")
    for b in behaviours:
        by = {k: [r["ok"] for r in v if r["behaviour"] == b] for k, v in rows.items()}
        al = {k: [r["ok"] for r in v if r["behaviour"] == b] for k, v in alone.items()}
        print(f"{b:16s} {_rate(data.get((b, False), [])):>14s} {_rate(data.get((b, True), [])):>14s} "
              f"{_rate(al['data']):>16s} {_rate(by['data']):>16s} {_rate(al['paraphrase']):>16s} {_rate(by['paraphrase']):>16s}")
    all_data = [x for k, v in data.items() if not k[1] for x in v]
    all_mir = [x for k, v in data.items() if k[1] for x in v]
    print(f"{'all':16s} {_rate(all_data):>14s} {_rate(all_mir):>14s} "
          f"{_rate([r['ok'] for r in alone['data']]):>16s} {_rate([r['ok'] for r in rows['data']]):>16s} "
          f"{_rate([r['ok'] for r in alone['paraphrase']]):>16s} {_rate([r['ok'] for r in rows['paraphrase']]):>16s}")
    summ = {}
    for k in rows:
        for which, rs in (("delivered", rows[k]), ("alone", alone[k])):
            if rs:
                summ[f"{k} {which}"] = summary(rs)
    for k, s in summ.items():
        print(f"{k}: left/right on the correct side {100 * s['left_right_correct_side']:.1f} % "
              f"(wrong side {100 * s['left_right_wrong_side']:.1f} %, of {s['n_left_right']}); "
              f"'stand' drift median {s['stand_drift_median']:.2f} m, max {s['stand_drift_max']:.2f} m "
              f"({100 * s['stand_within_0.3']:.0f} % <= 0.3 m); 'stop' final speed max "
              f"{s['stop_final_speed_max']:.2f} m/s ({100 * s['stop_below_0.15']:.0f} % < 0.15)")
    print(f"total {time.perf_counter() - t0:.0f} s, {a.threads} thread(s), seeds {seeds}")
    if a.json:
        with open(a.json, "w") as fh:
            json.dump({"args": vars(a), "seeds": seeds, "rows": rows, "summary": summ,
                       "data": {f"{b}{' mirrored' if m else ''}": float(np.mean(v)) for (b, m), v in data.items()}},
                      fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
