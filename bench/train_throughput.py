"""Training throughput (samples/s) on this machine.

    python bench/train_throughput.py [--threads 2] [--batch 64] [--steps 5] [--device cpu]
    python bench/train_throughput.py --data DIR [--config config/train_motion.yaml] [--batch 32]
                                     [--steps 40] [--threads 1] [--code REPO]

Without ``--data``: times the optimisation step of gmd_ros.train (noising, forward, loss with the
config's ``loss`` section, backward, grad clip, AdamW, EMA) on random normalised windows of the
configs' length for both default configs; text embeddings are random.

With ``--data``: the whole training loop end to end (data loading, caption embeddings, the step),
``python -m gmd_ros.train`` for ``--steps`` steps into a temporary folder, importing gmd_ros from
``--code`` (default: this checkout; another checkout, with its own ``--config``, measures the
code before a change the same way). Prints the samples/s that losses.csv logged over the steps after the first log interval
(start-up and the first caption encodings excluded from that figure; the wall time of the whole
run is printed beside it).
"""
import argparse
import copy
import csv
import os
import subprocess
import sys
import tempfile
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
        loss = diffusion_loss(model, net, x0, mask, te, cfg.train.cond_drop, loss=cfg.loss)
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


def bench_loop(code, config, data, batch, steps, threads, log_every=10):
    """End-to-end ``python -m gmd_ros.train`` run; ``(samples/s after the first interval, wall s)``."""
    with tempfile.TemporaryDirectory() as out:
        env = dict(os.environ, PYTHONPATH=os.path.abspath(code) + os.pathsep + os.environ.get("PYTHONPATH", ""),
                   OMP_NUM_THREADS=str(threads), HF_HUB_OFFLINE="1")
        cfg = os.path.join(out, "cfg.yaml")
        import yaml
        with open(config) as f:
            d = yaml.safe_load(f)
        d.update(log_every=log_every, save_every=0)
        d.get("train", {}).pop("init_from", None)  # random weights: the speed is the same
        with open(cfg, "w") as f:
            yaml.safe_dump(d, f)
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", f"import torch; torch.set_num_threads({threads}); "
                        "from gmd_ros.train import main; main()", "--config", cfg, "--data", data,
                        "--out", os.path.join(out, "run"), "--steps", str(steps), "--batch-size", str(batch),
                        "--no-progress"], env=env, check=True, cwd=os.path.abspath(code))
        wall = time.perf_counter() - t0
        with open(os.path.join(out, "run", "losses.csv")) as f:
            rows = list(csv.DictReader(f))
    sps = [float(r["samples_per_s"]) for r in rows[1:]]
    return (sum(sps) / len(sps) if sps else float("nan")), wall


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--batch", type=int, default=64)
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--device", default="cpu")
    ap.add_argument("--data", help="run the whole training loop on this data folder")
    ap.add_argument("--config", default=os.path.join(HERE, "config", "train_motion.yaml"))
    ap.add_argument("--code", default=HERE, help="checkout whose gmd_ros the --data run imports")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    if a.data:
        sps, wall = bench_loop(a.code, a.config, a.data, a.batch, a.steps, a.threads)
        print(f"loop {os.path.basename(a.config)} code={a.code} batch={a.batch} steps={a.steps} "
              f"threads={a.threads}: {sps:.1f} samples/s after the first 10 steps; whole run {wall:.0f} s",
              flush=True)
        sys.exit(0)
    for f in ("config/train_trajectory.yaml", "config/train_motion.yaml"):
        kind, n, W, sps, t = bench(os.path.join(HERE, f), a.batch, a.steps, a.device)
        print(f"{kind:10s} params={n / 1e6:.2f}M window={W} batch={a.batch} device={a.device} "
              f"threads={a.threads}: {sps:.1f} samples/s ({t * 1000:.0f} ms/step)", flush=True)
