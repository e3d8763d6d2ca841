"""Training objective beyond the plain MSE (gmd_ros.train): Min-SNR weighting, MDM geometric losses,
init_from."""
import numpy as np
import pytest
import torch
from tiny_models import tiny_motion_model, write_tiny_hml3d

from gmd_ros.models.checkpoint import load_model
from gmd_ros.motion.representation import joints_to_features
from gmd_ros.motion.skeleton import rest_pose
from gmd_ros.models.trajectory_condition import stances_given, trajectory_condition
from gmd_ros.train import (LossConfig, TrainConfig, diffusion_loss, geometric_losses,
                           min_snr_weight, model_to_features, train, v_weight)


def _standing_features(T=33):
    """Absolute features of a person standing still (every foot contact label is 1)."""
    j = np.repeat(np.asarray(rest_pose(), np.float64)[None], T, 0)
    j[..., 1] -= j[..., 1].min()
    f = joints_to_features(j)
    assert f[:, 259:263].min() == 1.0
    return f


def _model_space(model, f):
    x = model.normalize(torch.as_tensor(f, dtype=torch.float32))
    return model.projection.project(x).transpose(0, 1)[None]  # (1, 263, T)


def test_min_snr_weight_per_prediction_type():
    m = tiny_motion_model()
    t = torch.tensor([5, 900])                       # SNR far above / below gamma = 5
    ab = m.schedule.alphas_cumprod[t].float()
    snr = ab / (1 - ab)
    assert snr[0] > 5 > snr[1]
    m.config.prediction = "v"
    assert torch.allclose(min_snr_weight(m, t, 5.0), torch.stack([5 / (snr[0] + 1), snr[1] / (snr[1] + 1)]))
    m.config.prediction = "x0"
    assert torch.allclose(min_snr_weight(m, t, 5.0), torch.stack([torch.tensor(5.0), snr[1]]))
    m.config.prediction = "epsilon"
    assert torch.allclose(min_snr_weight(m, t, 5.0), torch.stack([5 / snr[0], torch.tensor(1.0)]))


def test_model_to_features_inverts_normalise_and_projection():
    m = tiny_motion_model()
    f = _standing_features()
    back = model_to_features(m, _model_space(m, f))[0]
    assert torch.allclose(back.double(), torch.as_tensor(f), atol=1e-4)


def test_geometric_losses_zero_on_data_and_see_sliding_feet():
    m = tiny_motion_model()
    f = _standing_features()
    x0 = _model_space(m, f)
    mask = torch.ones(1, f.shape[0], dtype=torch.bool)
    same = geometric_losses(m, x0.clone(), x0, mask)
    assert all(float(v) < 1e-8 for v in same.values()), same
    # slide the left toe (joint 10) along x by 1 cm per frame in the predicted features
    moved = f.copy()
    moved[:, 4 + 9 * 3] += 0.01 * np.arange(f.shape[0])
    x_hat = _model_space(m, moved).requires_grad_(True)
    terms = geometric_losses(m, x_hat, x0, mask)
    assert terms["foot_contact"].item() == pytest.approx(1e-4 / 4, rel=1e-3)  # 1 of the 4 contact joints
    assert terms["velocity"].item() == pytest.approx(1e-4 / 22, rel=1e-3)
    assert terms["accel"].item() < 1e-8  # constant velocity
    terms["foot_contact"].backward()
    assert x_hat.grad.abs().sum() > 0


def test_diffusion_loss_reports_terms_and_rejects_geometry_for_trajectory():
    m = tiny_motion_model()
    x0 = _model_space(m, _standing_features(33)).repeat(2, 1, 1)
    mask = torch.ones(2, 32, dtype=torch.bool)
    text = m.encode_text(["a", "b"])
    terms = {}
    torch.manual_seed(0)
    plain = diffusion_loss(m, m.net, x0, mask, text, 0.0)
    torch.manual_seed(0)
    total = diffusion_loss(m, m.net, x0, mask, text, 0.0, loss=LossConfig(joints=2.0, velocity=3.0), terms=terms)
    assert terms["diffusion"] == pytest.approx(float(plain.detach()), rel=1e-5)
    assert float(total.detach()) == pytest.approx(terms["diffusion"] + 2 * terms["joints"] + 3 * terms["velocity"], rel=1e-5)
    with pytest.raises(ValueError, match="geometric"):
        TrainConfig.from_dict({"kind": "trajectory", "loss": {"joints": 1.0}})
    with pytest.raises(ValueError, match="min_snr_gamma"):
        TrainConfig.from_dict({"kind": "motion", "loss": {"min_snr_gamma": 0}})


def test_v_weight_turns_each_target_loss_into_the_v_loss():
    m = tiny_motion_model()
    t = torch.tensor([5, 500, 990])
    ab = m.schedule.alphas_cumprod[t].float()
    x0, noise = torch.randn(3, 4, 8), torch.randn(3, 4, 8)
    x_t = m.schedule.q_sample(x0, t, noise)
    x0_hat = x0 + 0.1 * torch.randn(3, 4, 8)              # one prediction, read as each target
    v_err = lambda: ((m.target(x0, noise, t) - m.x0_to_output(x_t, x0_hat, t)) ** 2).sum((1, 2))
    m.config.prediction = "v"
    v_loss = v_err()
    assert torch.equal(v_weight(m, t, 50.0), torch.ones(3))
    for kind in ("epsilon", "x0"):
        m.config.prediction = kind
        w = v_weight(m, t, 1e9)
        assert torch.allclose(w * v_err(), v_loss, rtol=1e-3)
    m.config.prediction = "epsilon"
    assert torch.allclose(v_weight(m, t, 50.0), (1 / ab).clamp(max=50.0))
    assert float(v_weight(m, t, 50.0)[2]) == 50.0      # abar(990) ~ 0: capped
    with pytest.raises(ValueError, match="v_weight_cap"):
        TrainConfig.from_dict({"kind": "trajectory", "loss": {"v_weight_cap": 0.5}})
    with pytest.raises(ValueError, match="set one"):
        TrainConfig.from_dict({"kind": "trajectory", "loss": {"v_weight_cap": 50, "min_snr_gamma": 5}})


def _cfg(root, out, steps, **kw):
    d = {"kind": "motion",
         "model": {"text_encoder": "hashing-16", "unet": {"widths": [16, 32], "emb_dim": 16, "time_mlp_dim": 32},
                   "projection": {"c": 10.0, "seed": 0, "basis": "orthogonal"}, "prediction": "v"},
         "data": {"root": str(root), "window": 32, "min_len": 16},
         "train": {"steps": steps, "batch_size": 4, "lr": 1e-3, "ema_decay": 0.9},
         "loss": {"min_snr_gamma": 5.0, "joints": 1.0, "velocity": 1.0, "accel": 1.0, "foot_contact": 1.0},
         "out": str(out), "log_every": 2, "save_every": 0, "progress": False}
    for k, v in kw.items():
        d[k].update(v)
    return TrainConfig.from_dict(d)


def test_training_with_all_terms_and_init_from(tmp_path):
    import csv
    root = write_tiny_hml3d(tmp_path / "data", n=4, frames=48)
    first = train(_cfg(root, tmp_path / "a", 4))
    with open(tmp_path / "a" / "losses.csv") as f:
        rows = list(csv.DictReader(f))
    assert [int(r["step"]) for r in rows] == [2, 4]
    assert all(float(r["foot_contact"]) >= 0 and float(r["joints"]) > 0 for r in rows)
    # a run started from that model begins at its weights (lr 0: nothing moves; EMA of equal weights)
    second = train(_cfg(root, tmp_path / "b", 1, train={"init_from": str(first), "lr": 0.0}))
    a, b = load_model(first), load_model(second)
    for (k, pa), pb in zip(a.net.state_dict().items(), b.net.state_dict().values()):
        assert torch.allclose(pa, pb, atol=1e-6), k
    # weights from a model trained on other data (other mean/std) are refused
    other = write_tiny_hml3d(tmp_path / "other", n=4, frames=48, seed=1)
    with pytest.raises(ValueError, match="mean/std"):
        train(_cfg(other, tmp_path / "c", 1, train={"init_from": str(first)}))


def test_smooth_x0_head_trains_and_its_loss_sees_the_filtered_prediction(tmp_path):
    root = write_tiny_hml3d(tmp_path / "data", n=4, frames=48)
    path = train(_cfg(root, tmp_path / "s", 2, model={"x0_smoothing": 1.0}))
    model = load_model(path)
    assert model.config.x0_smoothing == 1.0
    # a network whose x0 alternates frame to frame: the head removes that shake, so the loss on the
    # filtered prediction of a smooth target is far below the loss on the raw one
    m = tiny_motion_model()
    m.config.prediction = "x0"
    x0 = torch.zeros(2, 263, 32)
    shake = torch.ones(2, 263, 32) * (-1.0) ** torch.arange(32)

    def shaking(x_t, t, emb, mask):
        return shake

    losses = []
    for sigma in (0.0, 1.5):
        m.config.x0_smoothing = sigma
        torch.manual_seed(0)
        losses.append(float(diffusion_loss(m, shaking, x0, torch.ones(2, 32, dtype=torch.bool), None, 0.0)))
    assert losses[1] < 0.1 * losses[0]
    # the geometric terms see the head's x0 once filtered, as sampling does
    from gmd_ros.motion.filters import temporal_lowpass
    terms = {}
    mask = torch.ones(2, 32, dtype=torch.bool)
    diffusion_loss(m, shaking, x0, mask, None, 0.0, loss=LossConfig(joints=1.0), terms=terms)
    once = geometric_losses(m, temporal_lowpass(shake, 1.5), x0, mask)["joints"]
    assert terms["joints"] == pytest.approx(float(once), rel=1e-5)


def test_t_focus_draws_its_share_of_the_batch_from_its_range():
    m = tiny_motion_model()
    x0 = _model_space(m, _standing_features(33)).repeat(8, 1, 1)
    mask = torch.ones(8, 32, dtype=torch.bool)
    seen = []

    def net(x_t, t, text_emb, cond_mask):
        seen.append(t.clone())
        return m.net(x_t, t, text_emb, cond_mask)

    torch.manual_seed(0)
    for _ in range(5):
        diffusion_loss(m, net, x0, mask, None, 0.0, loss=LossConfig(t_focus=[100, 110, 0.5]))
    t = torch.stack(seen)                                   # (5 batches, 8)
    assert ((t[:, :4] >= 100) & (t[:, :4] < 110)).all()       # half of each batch in [100, 110)
    assert not ((t[:, 4:] >= 100) & (t[:, 4:] < 110)).all()   # the rest over all T
    with pytest.raises(ValueError, match="t_focus"):
        TrainConfig.from_dict({"kind": "motion", "loss": {"t_focus": [300, 20, 0.5]}})


def _still_and_sliding(m):
    """8 standing samples (model space), the same with samples 4..7 sliding the left toe 5 cm per
    frame, and an all-true mask."""
    f = _standing_features(33)
    sliding = f.copy()
    sliding[:, 4 + 9 * 3] += 0.05 * np.arange(f.shape[0])
    still = _model_space(m, f).repeat(8, 1, 1)
    mixed = still.clone()
    mixed[4:] = _model_space(m, sliding)
    return still, mixed, torch.ones(8, 32, dtype=torch.bool)


def test_geometric_t_max_counts_only_the_samples_below_it():
    m = tiny_motion_model()
    still, mixed, mask = _still_and_sliding(m)                # samples 4..7 differ
    seen = []

    def net(x_t, t, text_emb, cond_mask):
        seen.append(t.clone())
        return m.net(x_t, t, text_emb, cond_mask)

    def terms_of(x0, t_max):
        terms = {}
        torch.manual_seed(0)                                  # the same t and noise in every call
        diffusion_loss(m, net, x0, mask, None, 0.0, terms=terms,
                       loss=LossConfig(foot_contact=1.0, velocity=1.0, t_focus=[0, 10, 0.5], geometric_t_max=t_max))
        return terms

    a, b = terms_of(still, 10), terms_of(mixed, 10)
    assert (seen[0][:4] < 10).all() and (seen[0][4:] >= 10).all()
    assert a["velocity"] == pytest.approx(b["velocity"], rel=1e-6)          # samples 4..7 do not count
    assert a["foot_contact"] == pytest.approx(b["foot_contact"], rel=1e-6)
    assert terms_of(mixed, None)["velocity"] != pytest.approx(a["velocity"], rel=1e-3)  # without it they do
    for bad in (0, True, 200.5):
        with pytest.raises(ValueError, match="geometric_t_max"):
            TrainConfig.from_dict({"kind": "motion", "loss": {"geometric_t_max": bad}})


def test_foot_contact_given_counts_only_the_samples_given_their_stances():
    m = tiny_motion_model(trajectory_condition=True, contact_condition=True)
    still, mixed, mask = _still_and_sliding(m)                # samples 4..7 slide
    xz = torch.zeros(8, 32, 2)
    stances = torch.full((8, 32, 2), 0.5)
    stances[:4] = 1.0                                         # only samples 0..3 get their stances
    cond = trajectory_condition(m, xz, mask, stances)
    assert stances_given(cond).tolist() == [True] * 4 + [False] * 4
    assert not stances_given(trajectory_condition(m, xz, mask)).any()

    def foot_term(x0, given):
        terms = {}
        torch.manual_seed(0)
        diffusion_loss(m, m.net, x0, mask, None, 0.0, terms=terms, traj_cond=cond,
                       loss=LossConfig(foot_contact=1.0, foot_contact_given=given))
        return terms["foot_contact"]

    assert foot_term(mixed, True) == pytest.approx(foot_term(still, True), rel=1e-6)   # 4..7 do not count
    assert foot_term(mixed, False) != pytest.approx(foot_term(still, False), rel=1e-3)  # without it they do
    with pytest.raises(ValueError, match="foot_contact_given needs model.contact_condition"):
        TrainConfig.from_dict({"kind": "motion", "loss": {"foot_contact_given": True}})
