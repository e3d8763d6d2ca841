"""Where the shake comes from: the motion model's one-step x0 estimate per noise level, and the
planner's samples with and without the stage-1 trajectory.

    python bench/x0_jitter.py [--motion models/motion.safetensors | RUN/last.pt] [--data data/synth]
                              [--num 4] [--t 10 50 200 500] [--plans] [--threads 1]

Part 1 (always): ``--num`` held-out motions (test split, >= 120 frames, their own first caption);
the first 120 frames are noised to ``x_t`` (fixed seed) at each ``--t`` and the model's x0
prediction (classifier-free guidance at the model's own scale, as the sampler uses) is decoded to
joints.  Prints per t the jitter (cm, ``gmd_ros.motion.metrics.jitter``), mean jerk (m/s^3), foot
skating and stride amplitude (m, ``stride_amplitude``: how far the toes swing about the pelvis) of
those joints beside the data's.  A denoiser that has learned the structure of
motion gives a smooth conditional mean at high t; a shaking one passes its high-frequency content
on to the low-noise steps.

Part 2 (``--plans``): full planner samples at the defaults for a few prompts, two-stage (stage 2
imputes the stage-1 root trajectory, Eq. 6) against single-stage without any goal (the motion model
alone); jitter of the model's own joints and of the root path (x, z) each way.  If imputation
injected high-frequency content, the two-stage root and joints would shake more.

Part 3 (``--chain``): the x0 prediction's jitter at every stage-2 step of one default plan
(the trajectory model's steps are not recorded: it predicts epsilon of the root only).
"""
from __future__ import annotations

import argparse
import os
import sys

import numpy as np
import torch

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

from gmd_ros import evaluate as ev  # noqa: E402
from gmd_ros.data.humanml3d import read_texts  # noqa: E402
from gmd_ros.motion.metrics import foot_skating_ratio, jitter, mean_jerk, stride_amplitude  # noqa: E402
from gmd_ros.models.trajectory_condition import trajectory_condition  # noqa: E402
from gmd_ros.motion.representation import features_to_joints  # noqa: E402
from gmd_ros.train import model_to_features  # noqa: E402

PROMPTS = ("a person walks forward", "a person stands still", "a person runs forward",
           "a person walks forward and turns left")
FRAMES = 120


def _stats(joints) -> tuple:
    return jitter(joints), mean_jerk(joints), float(foot_skating_ratio(joints)), stride_amplitude(joints)


def data_windows(root: str, num: int, seed: int = 0):
    """``[(name, caption, (FRAMES, 263) features)]`` of held-out motions of >= FRAMES frames."""
    out = []
    for name in ev.select_motions(root, "test", None, seed, min_len=FRAMES):
        cap = read_texts(os.path.join(root, "texts", name + ".txt"))[0][0]
        out.append((name, cap, ev.load_motion(root, name)[:FRAMES]))
        if len(out) >= num:
            break
    return out


@torch.no_grad()
def x0_jitter(model, windows, ts, seed: int = 0) -> dict:
    """``{t: [(jitter, jerk, skating, stride) per window]}`` of the decoded one-step x0, plus ``"data"``.
    A model with the trajectory condition gets each window's own ground path, as stage 2 gives it."""
    f = torch.as_tensor(np.stack([w[2] for w in windows]), dtype=torch.float32)
    x0 = model.normalize(f)
    if model.projection is not None:
        x0 = model.projection.project(x0)
    x0 = x0.transpose(1, 2)  # (B, C, T)
    text = model.encode_text([w[1] for w in windows])
    res = {"data": [_stats(features_to_joints(w[2])) for w in windows]}
    g = torch.Generator().manual_seed(seed)
    noise = torch.randn(x0.shape, generator=g)
    cond = None
    if model.takes_trajectory:
        cond = trajectory_condition(model, f[..., 1:3], torch.ones(f.shape[:2], dtype=torch.bool))
    for t in ts:
        tt = torch.full((x0.shape[0],), int(t), dtype=torch.long)
        x_t = model.schedule.q_sample(x0, tt, noise)
        x0_hat = model.predict_x0(x_t, tt, text, guidance=model.config.guidance, traj_cond=cond)
        j = features_to_joints(model_to_features(model, x0_hat).double()).numpy()
        res[t] = [_stats(ji) for ji in j]
    return res


def _root_jitter(xz) -> float:
    from scipy.ndimage import gaussian_filter1d
    xz = np.asarray(xz, np.float64)
    return float(np.sqrt(((xz - gaussian_filter1d(xz, 2.0, axis=0, mode="nearest")) ** 2).sum(-1).mean()) * 100)


def plan_jitter(motion: str, seeds=(0, 1)) -> list:
    """``[(prompt, mode, joints jitter, root jitter)]``: two-stage vs the motion model alone."""
    from gmd_ros.planner import Planner, PlannerSettings
    from gmd_ros.types import MotionRequest, Pose2D

    rows = []
    base, _ = ev.load_planner(motion=motion)
    for mode, two in (("two-stage", True), ("motion only", False)):
        planner = Planner(base.traj_model, base.motion_model, PlannerSettings(two_stage=two))
        for p in PROMPTS:
            js, rs = [], []
            for s in seeds:
                r = planner.plan(MotionRequest(text=p, start=Pose2D(0, 0, 0), duration=6.0, seed=s))
                j = features_to_joints(r.features)
                js.append(jitter(j))
                rs.append(_root_jitter(j[:, 0, [0, 2]]))
            rows.append((p, mode, float(np.mean(js)), float(np.mean(rs))))
    return rows


def chain_jitter(motion: str, prompt: str = PROMPTS[0], seed: int = 0) -> list:
    """``[(t, jitter cm)]`` of the motion model's x0 prediction at each stage-2 step of one default
    two-stage plan (no goal): where along the sampling chain the shake appears."""
    from gmd_ros.types import MotionRequest, Pose2D

    planner, _ = ev.load_planner(motion=motion)
    model = planner.motion_model
    seen = []
    inner = model.predict_x0

    def recording(x_t, t, *args, **kw):
        out = inner(x_t, t, *args, **kw)
        j = features_to_joints(model_to_features(model, out.detach()[:1]).double())[0].numpy()
        seen.append((int(t.reshape(-1)[0]), jitter(j)))
        return out

    model.predict_x0 = recording
    try:
        planner.plan(MotionRequest(text=prompt, start=Pose2D(0, 0, 0), duration=6.0, seed=seed))
    finally:
        del model.predict_x0
    return seen


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--motion", default=os.path.join(ROOT, "models", "motion.safetensors"),
                    help="motion model file or training state last.pt (its EMA)")
    ap.add_argument("--data", default=os.path.join(ROOT, "data", "synth"))
    ap.add_argument("--num", type=int, default=4)
    ap.add_argument("--t", type=int, nargs="+", default=[10, 50, 200, 500])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--plans", action="store_true", help="also part 2 (planner samples)")
    ap.add_argument("--chain", action="store_true", help="also part 3: x0 jitter along one plan's chain")
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    model, steps = ev.load_model_file(a.motion, a.data)
    model.eval()
    windows = data_windows(a.data, a.num, a.seed)
    res = x0_jitter(model, windows, a.t, a.seed)
    print(f"motion model {a.motion} (steps {steps}); {len(windows)} held-out windows of {FRAMES} frames")
    print(f"{'x0 of':>8s} {'jitter cm (per window)':>34s} {'mean':>6s} {'jerk m/s^3':>11s} {'skating':>8s} {'stride m':>8s}")
    for k, rows in res.items():
        r = np.asarray(rows)
        per = " ".join(f"{v:5.2f}" for v in r[:, 0])
        label = "data" if k == "data" else f"t={k}"
        print(f"{label:>8s} {per:>34s} {r[:, 0].mean():6.2f} {r[:, 1].mean():11.0f} {r[:, 2].mean():8.3f} {r[:, 3].mean():8.3f}")
    if a.plans:
        print(f"\n{'prompt':40s} {'mode':12s} {'joints jitter cm':>16s} {'root jitter cm':>14s}")
        for p, mode, jj, rj in plan_jitter(a.motion):
            print(f"{p:40s} {mode:12s} {jj:16.2f} {rj:14.2f}")
    if a.chain:
        steps = chain_jitter(a.motion)
        print(f"\nstage-2 chain, '{PROMPTS[0]}': x0 jitter (cm) per step: "
              + ", ".join(f"t={t}: {v:.2f}" for t, v in steps))
    return 0


if __name__ == "__main__":
    sys.exit(main())
