"""Does the motion model's gait follow the speed of the path it is given?

Stage 2 gets straight paths along +z at fixed speeds instead of stage 1's path (everything else
at the defaults: imputation at every step, guidance, the default stage-2 steps), for a walking and a
running prompt.
Printed per speed, mean over the seeds, from the model's own joints (before any clean-up):
the root speed, the median speed of a toe below 5 cm (0 for a planted foot), the stride
(`metrics.stride_amplitude`), the cadence (the main frequency of the toes' fore-aft offset) and
the foot skating ratio.  A model whose legs follow the path changes stride or cadence with the
speed and keeps its toes still on the floor; one that follows only the text keeps both fixed.

The data's own gait by speed comes first (held-out walks and runs, binned by their median root
speed), as the reference.

    python bench/gait_speed.py --data DATA [--motion FILE] [--speeds 0.5 1.0 1.5 2.5] [--seeds 3]
"""
import argparse
import os
import sys

import numpy as np
import torch

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from gmd_ros import evaluate as ev  # noqa: E402
from gmd_ros.motion import metrics as M  # noqa: E402
from gmd_ros.motion.representation import features_to_joints  # noqa: E402
from gmd_ros.planning.stages import Trajectory  # noqa: E402
from gmd_ros.types import FPS, MotionRequest, Pose2D  # noqa: E402

PROMPTS = ("a person walks forward", "a person runs forward")


class StraightPath:
    """Stands in for stage 1: a straight path along +z at ``speed`` m/s, facing +z."""

    def __init__(self, speed: float):
        self.speed = speed

    def steps(self, problem):
        return 0

    def run(self, problem, sdf=None, callback=None):
        z = torch.arange(problem.num_frames, dtype=torch.float32) / FPS * self.speed
        xz = torch.stack([torch.zeros_like(z), z], -1)[None].repeat(problem.num_candidates, 1, 1)
        return Trajectory(xz, torch.zeros(problem.num_candidates, problem.num_frames), None)


def gait(joints: np.ndarray) -> dict:
    toe = joints[:, [10, 11]]
    speed = np.linalg.norm(np.gradient(toe[..., [0, 2]], axis=0), axis=-1) * FPS
    low = toe[..., 1] < 0.05
    fore_aft = toe[:, 0, 2] - toe[:, 1, 2]
    spectrum = np.abs(np.fft.rfft(fore_aft - fore_aft.mean()))[1:]
    freqs = np.fft.rfftfreq(len(fore_aft), 1.0 / FPS)[1:]
    root = np.linalg.norm(np.gradient(joints[:, 0, [0, 2]], axis=0), axis=-1) * FPS
    return dict(root=float(np.median(root)), low_toe=float(np.median(speed[low])) if low.any() else float("nan"),
                stride=M.stride_amplitude(joints), cadence=float(freqs[int(np.argmax(spectrum))]),
                skating=float(M.foot_skating_ratio(joints)))


def data_gait(root: str, num: int = 200) -> None:
    """The held-out walks and runs' gait, binned by root speed."""
    meta = ev._read_meta(root)
    rows = []
    for name in ev.select_motions(root, "test", None, seed=0, min_len=60):
        action = meta.get(name, {}).get("action", "")
        if action in ("walk", "walk_style", "run", "jog"):
            rows.append((action, gait(features_to_joints(ev.load_motion(root, name)))))
        if len(rows) >= num:
            break
    print("data (held-out)     root m/s | n   low toe m/s  stride m  cadence Hz  skating")
    for group, actions in (("walks", ("walk", "walk_style")), ("runs", ("run", "jog"))):
        for lo, hi in ((0.0, 0.75), (0.75, 1.25), (1.25, 2.0), (2.0, 9.0)):
            g = [r for a, r in rows if a in actions and lo <= r["root"] < hi]
            if g:
                m = {k: float(np.nanmean([r[k] for r in g])) for k in g[0]}
                print(f"{group:10s} {lo:4.2f}-{hi:4.2f} m/s | {len(g):3d} {m['low_toe']:11.2f}  {m['stride']:8.3f}  "
                      f"{m['cadence']:10.2f}  {m['skating']:7.3f}")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", required=True, help="data root (its Mean/Std)")
    ap.add_argument("--motion", help="motion model file or training state (default: the shipped model)")
    ap.add_argument("--speeds", type=float, nargs="+", default=[0.5, 1.0, 1.5, 2.5])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    data_gait(a.data)
    planner, desc = ev.load_planner(data_root=a.data, motion=a.motion)
    print(desc)
    stage1 = planner.trajectory_stage
    print("prompt                  path m/s | root m/s  low toe m/s  stride m  cadence Hz  skating")
    for text in PROMPTS:
        for v in a.speeds:
            planner.trajectory_stage = StraightPath(v)
            rows = []
            for seed in range(a.seeds):
                r = planner.plan(MotionRequest(text=text, start=Pose2D(), duration=6.0, seed=seed))
                rows.append(gait(features_to_joints(np.asarray(r.features, np.float64))))
            m = {k: float(np.nanmean([row[k] for row in rows])) for k in rows[0]}
            print(f"{text[:22]:22s}  {v:8.1f} | {m['root']:8.2f}  {m['low_toe']:11.2f}  {m['stride']:8.3f}  "
                  f"{m['cadence']:10.2f}  {m['skating']:7.3f}", flush=True)
    planner.trajectory_stage = stage1
    return 0


if __name__ == "__main__":
    sys.exit(main())
