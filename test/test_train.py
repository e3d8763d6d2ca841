"""Training pipeline: overfitting, resumable state, final model file, configs, 2-process DDP."""
import csv
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from tiny_models import dataset_class_spec, make_dataset, write_tiny_hml3d

from gmd_ros.models.checkpoint import load_model
from gmd_ros.models.projection import EmphasisProjection
from gmd_ros.train import TrainConfig, load_config, train

REPO = Path(__file__).resolve().parents[1]


def _cfg(root, out, kind="motion", steps=20, **train_kw):
    t = {"steps": steps, "batch_size": 8, "lr": 2e-3, "ema_decay": 0.99}
    t.update(train_kw)
    return TrainConfig.from_dict({
        "kind": kind,
        "model": {"text_encoder": "hashing-16", "unet": {"widths": [32, 64], "emb_dim": 32, "time_mlp_dim": 64},
                  "projection": {"c": 10.0, "seed": 0} if kind == "motion" else None},
        "data": {"root": str(root), "window": 32, "min_len": 16, "dataset_class": dataset_class_spec()},
        "train": t, "out": str(out), "log_every": 10, "save_every": 10, "progress": False})


def _losses(out):
    with open(Path(out) / "losses.csv") as f:
        return [(int(r["step"]), float(r["loss"])) for r in csv.DictReader(f)]


def _ds(root, kind):
    return make_dataset(root, window=32, min_len=16, projection=EmphasisProjection() if kind == "motion" else None)


def test_tiny_model_overfits(tmp_path):
    root = write_tiny_hml3d(tmp_path / "data", n=4, frames=32)
    cfg = _cfg(root, tmp_path / "run", steps=260, batch_size=16, cond_drop=0.0)
    ds = _ds(root, "motion")
    path = train(cfg, dataset=ds)
    losses = _losses(tmp_path / "run")
    assert losses[0][1] / losses[-1][1] >= 10, losses
    m = load_model(path)  # the final (EMA) model records everything needed to use it
    assert m.kind == "motion" and m.prediction == "x0" and m.text_encoder_name == "hashing-16"
    assert torch.equal(m.projection.A, EmphasisProjection().A)
    import numpy as np
    assert np.allclose(m.mean.numpy(), np.asarray(ds.mean))  # the stats the data was normalised with
    assert np.allclose(m.std.numpy(), np.asarray(ds.std))


def test_trajectory_training_and_resume(tmp_path):
    root = write_tiny_hml3d(tmp_path / "data", n=3, frames=40)
    out = tmp_path / "run"
    ds = _ds(root, "trajectory")
    train(_cfg(root, out, kind="trajectory", steps=10), dataset=ds)
    st = torch.load(out / "last.pt", weights_only=True)
    assert st["step"] == 10
    path = train(_cfg(root, out, kind="trajectory", steps=20), dataset=ds, resume=True)
    assert torch.load(out / "last.pt", weights_only=True)["step"] == 20
    assert [s for s, _ in _losses(out)] == [10, 20]
    m = load_model(path)
    assert m.kind == "trajectory" and m.prediction == "epsilon" and m.dims == [0, 1, 2, 3] and m.projection is None
    assert m.config.info["steps"] == 20


def test_shipped_configs_parse_and_fit_size_budget():
    total = 0
    for name, kind in (("train_trajectory.yaml", "trajectory"), ("train_motion_large_trajcond.yaml", "motion")):
        cfg = load_config(REPO / "config" / name)
        assert cfg.kind == kind and cfg.train.weight_decay == 0.01  # published AdamW weight decay
        assert cfg.train.cond_drop == 0.1 and cfg.train.grad_clip == 1.0
        mc = cfg.model_config()
        assert mc.unet.text_dim == 384  # all-MiniLM-L6-v2
        with torch.device("meta"):
            from gmd_ros.models.unet import TemporalUNet
            n = TemporalUNet(mc.unet).num_parameters()
        total += n * 4
    assert total <= 50 * 2 ** 20, total / 2 ** 20


def test_cli_rejects_unknown_keys(tmp_path):
    with pytest.raises(ValueError, match="unknown"):
        TrainConfig.from_dict({"kind": "motion", "train": {"stepz": 3}})


def test_ddp_two_processes_gloo(tmp_path):
    import yaml
    root = write_tiny_hml3d(tmp_path / "data", n=4, frames=32)
    cfg = _cfg(root, tmp_path / "run", steps=3, batch_size=4).to_dict()
    cfg["log_every"] = 1
    (tmp_path / "cfg.yaml").write_text(yaml.safe_dump(cfg))
    env = dict(os.environ, OMP_NUM_THREADS="1",
               PYTHONPATH=os.pathsep.join([str(REPO), str(REPO / "test"), os.environ.get("PYTHONPATH", "")]))
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone", "--nproc_per_node=2",
           "-m", "gmd_ros.train", "--config", str(tmp_path / "cfg.yaml"), "--no-progress"]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=120, cwd=str(REPO))
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    assert [s for s, _ in _losses(tmp_path / "run")] == [1, 2, 3]
    m = load_model(tmp_path / "run" / "model.safetensors")
    assert m.kind == "motion"


def test_learning_rate_schedule_cosine_after_decay_start():
    from gmd_ros.train import OptimConfig, learning_rate
    o = OptimConfig(steps=100, lr=1e-3, decay="cosine", decay_start=40, min_lr=1e-4)
    assert learning_rate(o, 0) == learning_rate(o, 40) == 1e-3            # constant until decay_start
    assert learning_rate(o, 70) == pytest.approx(1e-4 + 0.5 * 9e-4)       # half-way: the mean
    assert learning_rate(o, 100) == pytest.approx(1e-4)
    assert learning_rate(OptimConfig(lr=1e-3, warmup_steps=10), 4) == pytest.approx(5e-4)
    with pytest.raises(ValueError):
        learning_rate(OptimConfig(decay="step"), 0)


def test_init_from_a_shorter_text_embedding_starts_as_the_source(tmp_path):
    """A "+sides" model started from a model without the side features: their weights start at
    zero, so it computes the source's function; training then moves them."""
    root = write_tiny_hml3d(tmp_path / "data", n=3, frames=40)
    ds = _ds(root, "trajectory")
    src = train(_cfg(root, tmp_path / "src", kind="trajectory", steps=10), dataset=ds)
    cfg = _cfg(root, tmp_path / "new", kind="trajectory", steps=10, init_from=str(src))
    cfg.model.text_encoder = "hashing-16+sides"
    new_path = train(cfg, dataset=ds)
    a = load_model(src)
    b = load_model(new_path)
    assert b.text_encoder_name == "hashing-16+sides" and b.net.cfg.text_dim == a.net.cfg.text_dim + 3
    w = b.net.embed_text.weight
    assert w.shape[1] == 19 and float(w[:, 16:].detach().abs().max()) > 0  # trained away from zero
    # the step-0 network: the source's weights with zero side columns gives the source's output
    cfg0 = _cfg(root, tmp_path / "zero", kind="trajectory", steps=0, init_from=str(src))
    cfg0.model.text_encoder = "hashing-16+sides"
    z = load_model(train(cfg0, dataset=ds))
    assert float(z.net.embed_text.weight[:, 16:].detach().abs().max()) == 0.0
    x, t = torch.randn(2, 4, 40), torch.tensor([5, 500])
    texts = ["a person sidesteps to the left", "a person turns right"]
    with torch.no_grad():
        ya = a.net(x, t, a.encode_text(texts))
        yz = z.net(x, t, z.encode_text(texts))
    assert z.encode_text(texts).shape == (2, 19)
    assert torch.allclose(ya, yz, atol=1e-6)
