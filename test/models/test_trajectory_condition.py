"""The trajectory condition: the ground path as clean input channels of the motion model."""
import pytest
import torch
from tiny_models import record_stage2, tiny_motion_model, tiny_trajectory_model, write_tiny_hml3d

from gmd_ros.models.checkpoint import ModelConfig, load_model, save_model
from gmd_ros.models.trajectory_condition import COND_CHANNELS, CONTACT_CHANNELS, trajectory_condition
from gmd_ros.models.unet import UNetConfig
from gmd_ros.planner import Planner
from gmd_ros.planning.settings import STAGE2_CFG_MIN_T, STAGE2_X0_AVERAGE, PlannerSettings, fixed_steps
from gmd_ros.train import TrainConfig, data_trajectory_condition, model_to_features, train
from gmd_ros.types import FPS, MotionRequest, Pose2D

torch.set_num_threads(1)


def test_channels_are_mask_normalised_position_and_velocity():
    m = tiny_motion_model(trajectory_condition=True)
    T = 24
    z = torch.arange(T, dtype=torch.float32) * (1.5 / FPS)  # 1.5 m/s along +z
    xz = torch.stack([torch.full((T,), 0.3), z], -1)[None].repeat(2, 1, 1)
    mask = torch.ones(2, T, dtype=torch.bool)
    mask[1, 16:] = False  # the second sample is given its first 16 frames
    c = trajectory_condition(m, xz, mask)
    assert c.shape == (2, COND_CHANNELS, T)
    assert torch.equal(c[0, 0], torch.ones(T))
    assert torch.allclose(c[0, 1], (0.3 - m.mean[1]) / m.std[1]) and torch.allclose(c[0, 2], (z - m.mean[2]) / m.std[2])
    assert torch.allclose(c[0, 3], torch.zeros(T), atol=1e-5)
    assert torch.allclose(c[0, 4], torch.full((T,), 1.5), atol=1e-4)  # the ends too (one-sided)
    assert torch.allclose(c[1, 4, :16], torch.full((16,), 1.5), atol=1e-4)  # the last given frame keeps its speed
    assert torch.equal(c[1, :, 16:], torch.zeros(COND_CHANNELS, T - 16))
    with pytest.raises(ValueError, match="xz must be"):
        trajectory_condition(m, xz[..., :1], mask)


def test_unet_takes_the_condition_only_when_built_for_it():
    plain, cond = tiny_motion_model(), tiny_motion_model(trajectory_condition=True)
    x, t = torch.randn(1, 263, 16), torch.tensor([500])
    c = torch.randn(1, COND_CHANNELS, 16)
    assert not torch.allclose(cond.net(x, t, None, None, c), cond.net(x, t, None, None, None))  # it reads it
    with pytest.raises(ValueError, match="no trajectory condition"):
        plain.net(x, t, None, None, c)
    with pytest.raises(ValueError, match="traj_cond must be"):
        cond.net(x, t, None, None, c[:, :3])
    with pytest.raises(ValueError, match="cond_channels"):
        ModelConfig.trajectory(UNetConfig(in_channels=4, widths=[8], emb_dim=16, time_mlp_dim=32,
                                          cond_channels=COND_CHANNELS)).validate()
    with pytest.raises(ValueError, match="cond_channels"):
        ModelConfig.motion(UNetConfig(in_channels=263, widths=[8], emb_dim=16, time_mlp_dim=32,
                                      groups=4, cond_channels=3)).validate()


def test_the_condition_survives_save_and_load(tmp_path):
    m = tiny_motion_model(trajectory_condition=True)
    back = load_model(save_model(tmp_path / "m.safetensors", m))
    assert back.takes_trajectory and back.config.unet.cond_channels == COND_CHANNELS
    x, t, c = torch.randn(1, 263, 16), torch.tensor([300]), torch.randn(1, COND_CHANNELS, 16)
    assert torch.allclose(back.predict_x0(x, t, None, None, c), m.predict_x0(x, t, None, None, c))


def test_stage2_gives_the_model_stage1s_path_and_single_stage_gives_none():
    motion = tiny_motion_model(trajectory_condition=True)
    p = Planner(tiny_trajectory_model(), motion, PlannerSettings().updated(fixed_steps(3, 3)))
    seen, paths = record_stage2(p, motion)
    r = p.plan(MotionRequest(text="walk", start=Pose2D(), goal=Pose2D(1.5, 0.3, 0.0), duration=2.0, seed=0))
    assert r.ok and len(seen) == 3
    want = trajectory_condition(motion, paths[0].xz, torch.ones(paths[0].xz.shape[:2], dtype=torch.bool))
    # the steps at t = 999, 500, 0: both classifier-free halves at t >= STAGE2_CFG_MIN_T, the
    # conditional one alone below; averaged copies after the first step below below_t
    av = STAGE2_X0_AVERAGE
    rows = [(2 if t >= STAGE2_CFG_MIN_T else 1, av.copies if k and t < av.below_t else 1)
            for k, t in enumerate((999, 500, 0))]
    assert rows == [(2, 1), (1, 2), (1, 2)]
    assert [c.shape[0] for c in seen] == [h * k * want.shape[0] for h, k in rows]
    for c, (h, k) in zip(seen, rows):  # every half and every copy get it: guidance drops the text only
        assert torch.allclose(c[:, :, :want.shape[-1]], torch.cat([want] * (h * k)))
    seen.clear()
    single = Planner(tiny_trajectory_model(), motion,
                     PlannerSettings().updated({**fixed_steps(3, 3), "ablation.two_stage": False}))
    single.plan(MotionRequest(text="walk", start=Pose2D(), duration=2.0, seed=0))
    assert seen and all(c is None for c in seen)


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


# ---- the contact condition: the toes' stance frames as two more channels
def test_contact_channels_carry_the_stances_where_the_path_is_given():
    m = tiny_motion_model(trajectory_condition=True, contact_condition=True)
    T = 24
    xz = torch.stack([torch.zeros(2, T), torch.arange(T).float().expand(2, T) * 0.05], -1)
    mask = torch.ones(2, T, dtype=torch.bool)
    mask[1, 16:] = False
    st = torch.zeros(2, T, 2, dtype=torch.bool)
    st[:, :8, 0] = True
    c = trajectory_condition(m, xz, mask, st)
    assert c.shape == (2, COND_CHANNELS + CONTACT_CHANNELS, T)
    assert torch.equal(c[0, 5, :8], torch.ones(8)) and torch.equal(c[0, 5, 8:], -torch.ones(T - 8))
    assert torch.equal(c[0, 6], -torch.ones(T)) and torch.equal(c[1, 5:, 16:], torch.zeros(2, T - 16))
    assert torch.equal(trajectory_condition(m, xz, mask)[:, 5:], torch.zeros(2, 2, T))  # none given
    with pytest.raises(ValueError, match="contact condition"):
        trajectory_condition(tiny_motion_model(trajectory_condition=True), xz, mask, st)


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
