"""Size of each training-loss term on a model, to choose the weights of ``loss:`` in a config.

    python bench/loss_terms.py [--motion models/motion.safetensors | RUN/last.pt] [--data data/synth]
                               [--batches 4] [--batch 32] [--gamma 5] [--threads 1]

On ``--batches`` seeded batches of the held-out split (random t, as training draws it) prints each
term of ``gmd_ros.train.diffusion_loss`` (the diffusion MSE, with and without Min-SNR-gamma
weighting; the geometric terms: joints, velocity, accel, foot_contact, squared metres) and the
norm of its gradient on the network's weights. Weights that give each geometric term a gradient of
a set share of the diffusion term's make the terms comparable whatever their units.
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
from gmd_ros.data.humanml3d import HumanML3DDataset  # noqa: E402
from gmd_ros.train import LossConfig, _collate, diffusion_loss  # noqa: E402

TERMS = ("diffusion", "joints", "velocity", "accel", "foot_contact")


def grad_norm(net, value: torch.Tensor) -> float:
    net.zero_grad(set_to_none=True)
    value.backward(retain_graph=True)
    return float(torch.sqrt(sum((p.grad ** 2).sum() for p in net.parameters() if p.grad is not None)))


def measure(model, data: str, batches: int, batch: int, gamma, seed: int = 0) -> dict:
    """``{term: (mean value, mean gradient norm)}`` over the batches."""
    ds = HumanML3DDataset(data, "test", 120, 40, projection=model.projection, seed=seed)
    rng = np.random.default_rng(seed)
    net = model.net.train()
    vals = {k: [] for k in TERMS + ("diffusion_min_snr",)}
    for b in range(batches):
        items = _collate([ds[int(i)] for i in rng.choice(len(ds), batch, replace=False)])
        x0 = items["motion"].transpose(1, 2)
        P = net.pad_frames(x0.shape[-1])
        x0 = torch.nn.functional.pad(x0, (0, P - x0.shape[-1]))
        mask = torch.nn.functional.pad(items["mask"], (0, P - items["mask"].shape[-1]))
        text = model.encode_text(items["text"])
        for key, cfg in (("all", LossConfig(joints=1.0, velocity=1.0, accel=1.0, foot_contact=1.0)),
                         ("min_snr", LossConfig(min_snr_gamma=gamma))):
            torch.manual_seed(seed + b)  # the same t and noise for both
            terms = {}
            if key == "all":  # one graph per term: the gradient of each alone
                for name in TERMS:
                    torch.manual_seed(seed + b)
                    only = LossConfig(**{n: float(n == name) for n in TERMS[1:]})
                    loss = diffusion_loss(model, net, x0, mask, text, 0.1, loss=only, terms=terms)
                    part = loss if name == "diffusion" else loss - terms["diffusion"]
                    vals[name].append((terms[name], grad_norm(net, part)))
            else:
                loss = diffusion_loss(model, net, x0, mask, text, 0.1, loss=cfg, terms=terms)
                vals["diffusion_min_snr"].append((terms["diffusion"], grad_norm(net, loss)))
    return {k: tuple(np.mean(np.asarray(v), axis=0)) for k, v in vals.items()}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--motion", default=os.path.join(ROOT, "models", "motion.safetensors"))
    ap.add_argument("--data", default=os.path.join(ROOT, "data", "synth"))
    ap.add_argument("--batches", type=int, default=4)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--gamma", type=float, default=5.0)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args(argv)
    torch.set_num_threads(a.threads)
    model, steps = ev.load_model_file(a.motion, a.data)
    res = measure(model, a.data, a.batches, a.batch, a.gamma)
    print(f"{a.motion} (steps {steps}), {a.batches} x {a.batch} held-out windows")
    print(f"{'term':20s} {'value':>12s} {'grad norm':>12s}")
    for k, (v, g) in res.items():
        print(f"{k:20s} {v:12.5g} {g:12.5g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
