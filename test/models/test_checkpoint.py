"""Model checkpoints (gmd_ros.models.checkpoint): exact round trips, the stored projection, the
x0 clamp and smoothing of a model, errors that name the file, the trajectory condition saved."""
import pytest
import torch
from tiny_models import perturb, tiny_motion_model

from gmd_ros.models.checkpoint import CheckpointError, GMDModel, ModelConfig, load_model, save_model
from gmd_ros.models.trajectory_condition import COND_CHANNELS
from gmd_ros.models.unet import UNetConfig


def _model(kind):
    torch.manual_seed(1)
    if kind == "trajectory":
        cfg = ModelConfig.trajectory(UNetConfig(4, [16, 32], 32, 64, 16), text_encoder="hashing-16")
    else:
        cfg = ModelConfig.motion(UNetConfig(263, [16, 32], 32, 64, 16), text_encoder="hashing-16", seed=3)
    m = GMDModel(cfg, torch.randn(263), torch.rand(263) + 0.5)
    return perturb(m).eval()


@pytest.mark.parametrize("kind", ["trajectory", "motion"])
@pytest.mark.parametrize("suffix", [".safetensors", ".pt"])
def test_checkpoint_roundtrip_exact(tmp_path, kind, suffix):
    m = _model(kind)
    path = save_model(tmp_path / f"m{suffix}", m)
    m2 = load_model(path)
    assert m2.config == m.config and m2.kind == kind and m2.text_encoder_name == "hashing-16"
    assert torch.equal(m2.mean, m.mean) and torch.equal(m2.std, m.std)
    if kind == "motion":
        assert torch.equal(m2.projection.A, m.projection.A) and torch.equal(m2.projection.A_inv, m.projection.A_inv)
        assert m2.dims == list(range(263)) and m2.prediction == "x0"
    else:
        assert m2.projection is None and m2.dims == [0, 1, 2, 3] and m2.prediction == "epsilon"
    x, t, te = torch.randn(2, m.channels, 16), torch.tensor([10, 700]), torch.randn(2, 16)
    with torch.no_grad():
        assert torch.equal(m.predict_x0(x, t, te, 2.5), m2.predict_x0(x, t, te, 2.5))


def test_checkpoint_projection_loaded_not_regenerated(tmp_path):
    m = _model("motion")
    with torch.no_grad():
        m.projection.A.mul_(2.0)  # a saved matrix that the seed would not regenerate
    m2 = load_model(save_model(tmp_path / "m.safetensors", m))
    assert torch.equal(m2.projection.A, m.projection.A)


def test_trajectory_predict_x0_clamped():
    m = _model("trajectory")
    x = 50 * torch.randn(2, 4, 16)
    with torch.no_grad():
        x0 = m.predict_x0(x, torch.tensor([999, 999]), None, 2.5)
    assert x0.abs().max() <= 6.0
    with torch.no_grad():  # frames padded and cropped back
        assert m.predict_x0(torch.randn(1, 4, 13), torch.tensor([5]), torch.randn(1, 16)).shape == (1, 4, 13)


def test_checkpoint_errors_name_the_file(tmp_path):
    m = _model("trajectory")
    good = save_model(tmp_path / "good.safetensors", m)
    with pytest.raises(CheckpointError, match="nope.safetensors"):
        load_model(tmp_path / "nope.safetensors")
    trunc = tmp_path / "trunc.safetensors"
    trunc.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(CheckpointError, match="trunc.safetensors"):
        load_model(trunc)
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"PK\x03\x04garbage" * 10)
    with pytest.raises(CheckpointError, match="bad.pt"):
        load_model(bad)
    empty = tmp_path / "empty.safetensors"
    empty.write_bytes(b"")
    with pytest.raises(CheckpointError, match="empty"):
        load_model(empty)
    pub = tmp_path / "published.pt"
    torch.save({"model": {}, "model_avg": {}}, pub)
    with pytest.raises(CheckpointError, match="importer"):
        load_model(pub)
    assert issubclass(CheckpointError, ValueError)


def test_x0_smoothing_is_part_of_the_model_and_saved(tmp_path):
    m = _model("motion")
    x, t, te = torch.randn(2, m.channels, 24), torch.tensor([10, 700]), torch.randn(2, 16)
    with torch.no_grad():
        raw = m.predict_x0(x, t, te, 2.5)
        m.config.x0_smoothing = 1.5
        smooth = m.predict_x0(x, t, te, 2.5)
    from gmd_ros.motion.filters import temporal_lowpass
    assert torch.allclose(smooth, temporal_lowpass(raw, 1.5), atol=1e-5)
    assert not torch.allclose(smooth, raw)
    m2 = load_model(save_model(tmp_path / "m.safetensors", m))
    assert m2.config.x0_smoothing == 1.5
    with torch.no_grad():
        assert torch.equal(m2.predict_x0(x, t, te, 2.5), smooth)
    # the raw output that gives an x0 back: the inverse conversion of each prediction type
    for pred in ("x0", "v", "epsilon"):
        m.config.prediction = pred
        x0 = torch.randn_like(x)
        m.config.x0_smoothing = 0.0
        assert torch.allclose(m.output_to_x0(x, m.x0_to_output(x, x0, t), t), x0, atol=1e-4), pred
    with pytest.raises(ValueError, match="x0_smoothing"):
        ModelConfig.motion(UNetConfig(263, [16, 32], 32, 64, 16), x0_smoothing=-1.0).validate()


def test_the_condition_survives_save_and_load(tmp_path):
    m = tiny_motion_model(trajectory_condition=True)
    back = load_model(save_model(tmp_path / "m.safetensors", m))
    assert back.takes_trajectory and back.config.unet.cond_channels == COND_CHANNELS
    x, t, c = torch.randn(1, 263, 16), torch.tensor([300]), torch.randn(1, COND_CHANNELS, 16)
    assert torch.allclose(back.predict_x0(x, t, None, None, c), m.predict_x0(x, t, None, None, c))
