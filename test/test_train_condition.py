"""Training with the trajectory condition (gmd_ros.train): a run that starts from a model without
it, the batches' own paths and toe contacts to the given share, the config checks."""
import pytest
import torch
from tiny_models import tiny_motion_model, write_tiny_hml3d

from gmd_ros.models.checkpoint import load_model
from gmd_ros.models.trajectory_condition import COND_CHANNELS, CONTACT_CHANNELS
from gmd_ros.train import TrainConfig, data_trajectory_condition, model_to_features, train


def _cfg(root, out, steps, cond=True, contacts=False, **train):
    t = {"steps": steps, "batch_size": 4, "lr": 1e-3, "ema_decay": 0.9}
    t.update(train)
    return TrainConfig.from_dict({
        "kind": "motion",
        "model": {"text_encoder": "hashing-16", "unet": {"widths": [16, 32], "emb_dim": 16, "time_mlp_dim": 32},
                  "projection": {"c": 10.0, "seed": 0, "basis": "orthogonal"}, "prediction": "v",
                  "trajectory_condition": cond, "contact_condition": contacts},
        "data": {"root": str(root), "window": 32, "min_len": 16},
        "train": t, "out": str(out), "log_every": 2, "save_every": 0, "progress": False})


def test_training_starts_from_a_model_without_the_condition_and_learns_its_weights(tmp_path):
    root = write_tiny_hml3d(tmp_path / "data", n=4, frames=48)
    plain = load_model(train(_cfg(root, tmp_path / "a", 2, cond=False)))
    # lr 0: the condition's input weights start at zero, so the model starts as the source's function
    start = load_model(train(_cfg(root, tmp_path / "b", 1, init_from=str(tmp_path / "a" / "model.safetensors"), lr=0.0)))
    assert start.takes_trajectory
    x, t, c = torch.randn(2, 263, 32), torch.tensor([200, 800]), torch.randn(2, COND_CHANNELS, 32)
    assert torch.allclose(start.predict_x0(x, t, None, None, c), plain.predict_x0(x, t, None, None), atol=1e-5)
    trained = load_model(train(_cfg(root, tmp_path / "c", 6, init_from=str(tmp_path / "a" / "model.safetensors"))))
    w = [v for v in trained.net.state_dict().values() if v.ndim == 3 and v.shape[1] == 263 + COND_CHANNELS]
    assert len(w) == 2 and all(v[:, 263:].abs().sum() > 0 for v in w)  # the first block's two convolutions


def test_a_run_stopped_early_keeps_the_schedule_of_its_total_steps(tmp_path):
    import csv
    root = write_tiny_hml3d(tmp_path / "data", n=3, frames=40)
    cfg = _cfg(root, tmp_path / "run", 8, decay="cosine", min_lr=0.0)
    m = load_model(train(cfg, stop_at=4))
    assert m.config.info["steps"] == 4
    with open(tmp_path / "run" / "losses.csv") as f:
        rows = list(csv.DictReader(f))
    from gmd_ros.train import learning_rate
    assert [int(r["step"]) for r in rows] == [2, 4]
    assert float(rows[-1]["lr"]) == pytest.approx(learning_rate(cfg.train, 3), rel=1e-3) and learning_rate(cfg.train, 3) > 4e-4


def test_batches_give_their_own_path_to_the_given_share():
    m = tiny_motion_model(trajectory_condition=True)
    T = 20
    feats = torch.zeros(64, T, 263)
    feats[..., 2] = torch.arange(T) * 0.05  # every window walks 1 m/s along +z
    x0 = m.projection.project(m.normalize(feats).transpose(1, 2), channel_dim=1)
    assert torch.allclose(model_to_features(m, x0)[..., 2], feats[..., 2], atol=1e-4)
    torch.manual_seed(0)
    c = data_trajectory_condition(m, x0, torch.ones(64, T, dtype=torch.bool), 0.75)
    given = c[:, 0].amax(1) > 0
    assert 0.5 < given.float().mean() < 0.95
    assert torch.allclose(c[given, 4], torch.ones(int(given.sum()), T), atol=1e-3)
    assert torch.equal(c[~given], torch.zeros_like(c[~given]))
    assert torch.equal(data_trajectory_condition(m, x0, torch.ones(64, T, dtype=torch.bool), 0.0), torch.zeros_like(c))


def test_config_checks():
    with pytest.raises(ValueError, match="motion model"):
        TrainConfig.from_dict({"kind": "trajectory", "model": {"trajectory_condition": True}})
    with pytest.raises(ValueError, match="trajectory_given"):
        TrainConfig.from_dict({"kind": "motion", "train": {"trajectory_given": 1.5}})


def test_batches_give_their_own_toe_contacts_to_the_given_share():
    m = tiny_motion_model(trajectory_condition=True, contact_condition=True)
    T = 20
    feats = torch.zeros(64, T, 263)
    feats[..., 2] = torch.arange(T) * 0.05
    feats[:, :10, 260] = 1.0  # the left toe stands for the first 10 frames
    feats[..., 262] = 1.0  # the right toe always
    x0 = m.projection.project(m.normalize(feats).transpose(1, 2), channel_dim=1)
    torch.manual_seed(0)
    c = data_trajectory_condition(m, x0, torch.ones(64, T, dtype=torch.bool), 1.0, 0.5)
    labelled = c[:, 6].abs().amax(1) > 0
    assert 0.3 < labelled.float().mean() < 0.7
    want_left = torch.cat([torch.ones(10), -torch.ones(T - 10)])
    assert torch.allclose(c[labelled, 5], want_left.expand(int(labelled.sum()), T), atol=1e-4)
    assert torch.allclose(c[labelled, 6], torch.ones(int(labelled.sum()), T), atol=1e-4)
    assert torch.equal(c[~labelled, 5:], torch.zeros(int((~labelled).sum()), 2, T))


def test_a_contact_run_starts_from_a_model_with_the_path_condition_only(tmp_path):
    root = write_tiny_hml3d(tmp_path / "data", n=4, frames=48)
    path_only = load_model(train(_cfg(root, tmp_path / "a", 2)))
    start = load_model(train(_cfg(root, tmp_path / "b", 1, contacts=True, lr=0.0,
                                  init_from=str(tmp_path / "a" / "model.safetensors"))))
    assert start.config.unet.cond_channels == COND_CHANNELS + CONTACT_CHANNELS
    x, t = torch.randn(2, 263, 32), torch.tensor([200, 800])
    c = torch.randn(2, COND_CHANNELS + CONTACT_CHANNELS, 32)
    assert torch.allclose(start.predict_x0(x, t, None, None, c), path_only.predict_x0(x, t, None, None, c[:, :5]), atol=1e-5)


def test_contact_condition_needs_the_path_condition():
    with pytest.raises(ValueError, match="contact_condition needs"):
        TrainConfig.from_dict({"kind": "motion", "model": {"contact_condition": True}})
