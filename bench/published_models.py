"""Plan with published-size GMD models (random weights) through the importer: the GPU check.

python bench/published_models.py [--device cuda] [--fp16] [--steps 20 10] [--candidates 4]

Writes a trajectory model (8.5 M parameters) and a motion model (233 M) in the authors' released
layout (``{"model", "model_avg"}``, 5000-row ``pe`` tables, ``args.json`` = the fixture's at the
released sizes) into a temporary folder, imports both with ``gmd_ros.models.import_gmd`` and
times a full two-stage plan (2 m goal, 6 s).  Random weights: the motion is noise, the timing is
what counts.  Without CLIP installed a deterministic 512-d encoder stands in for it (printed).
"""
import argparse
import json
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))
from gmd_ros.models import text as text_mod  # noqa: E402
from gmd_ros.models.import_gmd import PE_KEYS, config_from_args, import_published  # noqa: E402
from gmd_ros.models.unet import TemporalUNet, sinusoidal_embedding  # noqa: E402
from gmd_ros.planner import Planner, PlannerSettings  # noqa: E402
from gmd_ros.planning.settings import fixed_steps  # noqa: E402
from gmd_ros.types import MotionRequest, Pose2D  # noqa: E402

FIX = ROOT / "test" / "data" / "gmd_fixture"
MULTS = {"trajectory": [0.125, 0.25, 0.5], "motion": [2, 2, 2, 2]}


def write_published(kind: str, d: Path, seed: int) -> tuple:
    """A released-layout checkpoint with random weights, its args.json; returns both paths."""
    args = json.loads((FIX / kind / "args.json").read_text())
    args.update(latent_dim=512, dim_mults=MULTS[kind])
    net = TemporalUNet(config_from_args(args).unet)
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in net.parameters():
            p.copy_(torch.randn(p.shape, generator=g) / (p[0].numel() ** 0.5 if p.ndim > 1 else 10.0))
    sd = net.state_dict()
    pe = sinusoidal_embedding(torch.arange(5000), 512)[:, None]
    sd.update({k: pe for k in PE_KEYS})
    (d / kind).mkdir()
    torch.save({"model": sd, "model_avg": sd}, d / kind / "model.pt")
    (d / kind / "args.json").write_text(json.dumps(args))
    return d / kind / "model.pt", d / kind / "args.json"


def stats_and_projection(d: Path) -> dict:
    mean, std = np.zeros(263, np.float32), np.ones(263, np.float32)
    mean[3], std[:4] = 0.9, [0.646, 0.726, 0.726, 0.154]  # published root stds, 0.9 m height
    A = torch.randn(263, 263, generator=torch.Generator().manual_seed(0))
    A[[0, 1, 2]] *= 10.0
    A /= np.sqrt(263 - 3 + 3 * 100.0)
    files = {"mean": d / "mean.npy", "std": d / "std.npy", "proj": d / "p.npy", "inv_proj": d / "ip.npy"}
    for k, v in (("mean", mean), ("std", std), ("proj", A.numpy()), ("inv_proj", torch.inverse(A).numpy())):
        np.save(files[k], v)
    return files


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--device", default="cuda" if torch.cuda.is_available() else "cpu")
    ap.add_argument("--fp16", action="store_true", help="CUDA fp16 autocast, as the published sampler")
    ap.add_argument("--steps", nargs=2, type=int, default=[20, 10], metavar=("STAGE1", "STAGE2"))
    ap.add_argument("--candidates", type=int, default=4)
    ap.add_argument("--repeats", type=int, default=2)
    a = ap.parse_args()
    try:
        text_mod.ClipTextEncoder()
    except text_mod.TextEncoderError:
        print("CLIP not installed: a deterministic 512-d hashing encoder stands in for it")
        text_mod._ENCODERS[f"clip-ViT-B/32@{a.device}@22"] = text_mod.HashingTextEncoder(512)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        f = stats_and_projection(d)
        t0 = time.perf_counter()
        traj = import_published(*write_published("trajectory", d, 0), f["mean"], f["std"])
        motion = import_published(*write_published("motion", d, 1), f["mean"], f["std"], f["proj"], f["inv_proj"])
        print(f"wrote + imported both in {time.perf_counter() - t0:.1f} s: trajectory "
              f"{traj.num_parameters():,}, motion {motion.num_parameters():,} parameters")
    s = PlannerSettings().updated({"models.device": a.device, **fixed_steps(*a.steps)})
    planner = Planner(traj, motion, s)
    planner.traj_model.fp16_autocast = planner.motion_model.fp16_autocast = a.fp16
    req = MotionRequest(text="a person walks forward", start=Pose2D(0, 0, 0), goal=Pose2D(2, 0, 0),
                        duration=6.0, num_candidates=a.candidates, seed=0)
    for r in range(a.repeats):
        if a.device.startswith("cuda"):
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        res = planner.plan(req)
        wall = time.perf_counter() - t0
        print(f"plan {r}: {res.status.name}, {wall:.2f} s wall, timings {res.timings} "
              f"(device {a.device}, fp16 {a.fp16}, steps {a.steps}, candidates {a.candidates})")
    print("load:", os.getloadavg())


if __name__ == "__main__":
    main()
