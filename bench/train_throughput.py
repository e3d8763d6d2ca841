"""Training throughput (samples/s) of the default models on this machine.

    python bench/train_throughput.py [--threads 2] [--batch 64] [--steps 5] [--device cpu]

Times the full optimisation step used by gmd_ros.train (noising, forward, masked MSE, backward,
grad clip, AdamW, EMA) on random normalised windows of the configs' length; text embeddings are
random (training caches them per caption, so encoding is not part of the steady state).
"""
import argparse
import copy
import os
import sys
import time

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))
import torch  # noqa: E402

from gmd_ros.models.checkpoint import GMDModel  # noqa: E402
from gmd_ros.train import diffusion_loss, ema_update, load_config  # noqa: E402

HERE = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")


def bench(cfg_path, batch, steps, device, warm=2):
    cfg = load_config(cfg_path)
    mc = cfg.model_config()
    model = GMDModel(mc, torch.zeros(263), torch.ones(263)).to(device)
    net = model.net
    ema = copy.deepcopy(net).requires_grad_(False)
    opt = torch.optim.AdamW(net.parameters(), lr=cfg.train.lr, weight_decay=cfg.train.weight_decay)
    W = net.pad_frames(cfg.data.window)
    x0 = torch.randn(batch, mc.unet.in_channels, W, device=device)
    mask = torch.ones(batch, W, dtype=torch.bool, device=device)
    te = torch.randn(batch, mc.unet.text_dim, device=device)
    times = []
    for s in range(warm + steps):
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        t0 = time.perf_counter()
        loss = diffusion_loss(model, net, x0, mask, te, cfg.train.cond_drop)
        opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(net.parameters(), cfg.train.grad_clip)
        opt.step()
        ema_update(ema, net, 0.999)
        if device.startswith("cuda"):
            torch.cuda.synchronize()
        times.append(time.perf_counter() - t0)
    t = sorted(times[warm:])[len(times[warm:]) // 2]
    return cfg.kind, net.num_parameters(), W, batch / t, t


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--device", default="cpu")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    for f in ("config/train_trajectory.yaml", "config/train_motion.yaml"):
        kind, n, W, sps, t = bench(os.path.join(HERE, f), a.batch, a.steps, a.device)
        print(f"{kind:10s} params={n / 1e6:.2f}M window={W} batch={a.batch} device={a.device} "
              f"threads={a.threads}: {sps:.1f} samples/s ({t * 1000:.0f} ms/step)", flush=True)
