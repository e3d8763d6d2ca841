"""Forward+backward (w.r.t. the input, weights frozen) time of TemporalUNet configs on CPU.

python bench/unet_speed.py [--threads 2] [--batch 4] [--frames 120]
"""
import argparse, time, sys
import torch
import os
sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
from gmd_ros.models.unet import TemporalUNet, UNetConfig


def time_cfg(cfg, batch, frames, reps=20, warm=3):
    net = TemporalUNet(cfg).eval().requires_grad_(False)
    # un-zero the zero-init layers so timings are realistic (same FLOPs anyway)
    x = torch.randn(batch, cfg.in_channels, net.pad_frames(frames))
    t = torch.randint(0, 1000, (batch,))
    te = torch.randn(batch, cfg.text_dim)
    ts = []
    for r in range(warm + reps):
        xi = x.clone().requires_grad_(True)
        t0 = time.perf_counter()
        out = net(xi, t, te)
        out.square().sum().backward()
        ts.append(time.perf_counter() - t0)
    ts = sorted(ts[warm:])
    nparam = net.num_parameters()
    return ts[len(ts) // 2] * 1000, ts[0] * 1000, nparam


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=4)
    ap.add_argument("--frames", type=int, default=120)
    ap.add_argument("--grid", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    if a.grid:
        cands = [
            ("traj", UNetConfig(4, [32, 64], 128, 256, 384)),
            ("traj", UNetConfig(4, [64, 128], 128, 256, 384)),
            ("traj", UNetConfig(4, [32, 64, 128], 128, 256, 384)),
            ("traj", UNetConfig(4, [64, 128, 256], 128, 256, 384)),
            ("motion", UNetConfig(263, [128, 256, 256], 256, 512, 384)),
            ("motion", UNetConfig(263, [192, 256, 256], 256, 512, 384)),
            ("motion", UNetConfig(263, [128, 256, 384], 256, 512, 384)),
            ("motion", UNetConfig(263, [256, 256, 256], 256, 512, 384)),
        ]
    else:
        from gmd_ros.train import load_config
        cands = []
        for k, f in (("traj", "config/train_trajectory.yaml"), ("motion", "config/train_motion.yaml")):
            cands.append((k, load_config(f).model_config().unet))
    for name, cfg in cands:
        med, best, n = time_cfg(cfg, a.batch, a.frames)
        print(f"{name:6s} widths={cfg.widths} emb={cfg.emb_dim} params={n/1e6:.2f}M "
              f"({n*4/2**20:.1f} MB) fwd+bwd B={a.batch} T={a.frames}: median {med:.1f} ms best {best:.1f} ms",
              flush=True)
