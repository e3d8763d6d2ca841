"""UNet structure (mappable onto the published keys), projection, text encoders, checkpoints."""
import os
from pathlib import Path

import numpy as np
import pytest
import torch
from harness import DATA

from gmd_ros.models.checkpoint import CheckpointError, GMDModel, ModelConfig, build_model, load_model, save_model
from gmd_ros.models.projection import EmphasisProjection
from gmd_ros.models.text import HashingTextEncoder, TextEncoderError, get_text_encoder
from gmd_ros.models.unet import TemporalUNet, UNetConfig, sinusoidal_embedding

torch.set_num_threads(1)
KEYS = Path(DATA) / "gmd-checkpoint-keys"  # key lists of the published checkpoints


def _published(name):
    out = {}
    for line in (KEYS / f"{name}.txt").read_text().splitlines():
        k, shape, _ = line.split()
        if not k.endswith(".pe"):
            out[k] = tuple(int(s) for s in shape.split("x"))
    return out


@pytest.mark.parametrize("name,cfg", [
    ("trajectory", UNetConfig(4, [64, 128, 256], 512, 2048, 512)),
    ("motion", UNetConfig(263, [1024, 1024, 1024, 1024], 512, 2048, 512)),
])
def test_state_dict_maps_key_for_key_onto_published(name, cfg):
    with torch.device("meta"):
        net = TemporalUNet(cfg)
    ours = {k: tuple(v.shape) for k, v in net.state_dict().items()}
    assert ours == _published(name)  # same keys and shapes (published pe tables are buffers only)


def _perturb(m, s=0.1):
    torch.manual_seed(0)
    with torch.no_grad():
        for p in m.parameters():
            p.add_(s * torch.randn_like(p))
    return m


def test_unet_shapes_zero_init_and_cond_mask():
    cfg = UNetConfig(4, [16, 32, 64], 32, 64, 8)
    net = TemporalUNet(cfg)
    x, t, te = torch.randn(2, 4, 24), torch.tensor([1, 999]), torch.randn(2, 8)
    assert torch.count_nonzero(net(x, t, te)) == 0  # zero-initialised final conv
    _perturb(net)
    y = net(x, t, te)
    assert y.shape == x.shape
    # cond_mask False == no text (text feature zeroed, bias kept)
    mixed = net(x, t, te, torch.tensor([True, False]))
    assert torch.allclose(mixed[0], y[0], atol=1e-6)
    assert torch.allclose(mixed[1], net(x[1:], t[1:], None)[0], atol=1e-6)
    assert not torch.allclose(mixed[1], y[1])
    # timestep matters
    assert not torch.allclose(net(x, torch.tensor([1, 1]), te), net(x, torch.tensor([900, 900]), te))
    assert net.pad_frames(120) == 120 and net.pad_frames(121) == 124 and net.pad(x[..., :23]).shape[-1] == 24
    with pytest.raises(ValueError):
        net(torch.randn(1, 4, 23), t[:1], te[:1])
    with pytest.raises(ValueError):
        net(torch.randn(1, 5, 24), t[:1], te[:1])


def test_sinusoidal_matches_published_table_layout():
    d = 8
    pos = torch.arange(5).float()[:, None]
    div = torch.exp(torch.arange(0, d, 2).float() * (-np.log(10000.0) / d))
    pe = torch.zeros(5, d)
    pe[:, 0::2], pe[:, 1::2] = torch.sin(pos * div), torch.cos(pos * div)
    assert torch.allclose(sinusoidal_embedding(torch.arange(5), d), pe, atol=1e-6)


def test_unet_receives_gradients_everywhere():
    net = _perturb(TemporalUNet(UNetConfig(4, [16, 32], 32, 64, 8)))
    x = torch.randn(2, 4, 16, requires_grad=True)
    net(x, torch.tensor([3, 400]), torch.randn(2, 8)).square().sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0
    assert all(p.grad is not None for p in net.parameters())


# ---------------------------------------------------------------- projection
def test_emphasis_projection():
    p = EmphasisProjection(263, c=10.0, seed=0)
    A = p.A.double()
    g = torch.Generator().manual_seed(0)
    raw = torch.randn(263, 263, generator=g, dtype=torch.float64)
    expect = raw.clone()
    expect[:3] *= 10
    expect /= np.sqrt(263 - 3 + 3 * 100)
    assert torch.allclose(A, expect.float().double())
    assert torch.allclose(p.A.double() @ p.A_inv.double(), torch.eye(263, dtype=torch.float64), atol=1e-4)
    x = torch.randn(5, 40, 263)
    assert torch.allclose(p.unproject(p.project(x)), x, atol=1e-3)
    # unit variance is kept (x @ A for white x)
    assert abs(p.project(torch.randn(4000, 263)).var().item() - 1.0) < 0.05
    # channel-first layout and numpy
    xc = x.transpose(1, 2)
    assert torch.allclose(p.project(xc, channel_dim=1), p.project(x).transpose(1, 2), atol=1e-5)
    assert isinstance(p.project(x.numpy()), np.ndarray)
    assert torch.equal(EmphasisProjection(seed=0).A, p.A) and not torch.equal(EmphasisProjection(seed=1).A, p.A)
    assert set(p.state_dict()) == {"A", "A_inv"}


# ---------------------------------------------------------------- text
def test_hashing_encoder_deterministic_and_cached():
    e = get_text_encoder("hashing-32")
    assert e.name == "hashing-32" and e.dim == 32 and get_text_encoder("hashing-32") is e
    a = e.encode(["a person walks", "a person runs", "a person walks"])
    assert a.shape == (3, 32) and torch.equal(a[0], a[2])
    assert torch.allclose(a.norm(dim=1), torch.ones(3))
    assert torch.equal(HashingTextEncoder(32).encode(["a person walks"])[0], a[0])
    assert "a person runs" in e._cache


def test_unknown_and_missing_encoders_raise():
    with pytest.raises(TextEncoderError):
        get_text_encoder("word2vec")
    try:
        import clip  # noqa: F401
        have = True
    except ImportError:
        try:
            import open_clip  # noqa: F401
            have = True
        except ImportError:
            have = False
    if not have:
        with pytest.raises(TextEncoderError, match="clip"):
            get_text_encoder("clip-ViT-B/32")


def test_minilm_offline():
    os.environ["HF_HUB_OFFLINE"] = "1"
    e = get_text_encoder("all-MiniLM-L6-v2")
    v = e.encode(["a person walks forward", "someone is walking ahead", "a man plays the violin"])
    assert v.shape == (3, 384) and e.dim == 384
    sim = v @ v.T
    assert sim[0, 1] > sim[0, 2]


def test_minilm_loads_without_progress_bar(capfd):
    from transformers.utils import logging as hf_logging

    from gmd_ros.models.text import MiniLMTextEncoder
    os.environ["HF_HUB_OFFLINE"] = "1"
    assert hf_logging.is_progress_bar_enabled()
    MiniLMTextEncoder().encode(["a person walks forward"])  # a fresh encoder: loads its weights
    err = capfd.readouterr().err
    assert "Loading weights" not in err and "it/s" not in err
    assert hf_logging.is_progress_bar_enabled()  # the process-wide switch is restored


# ---------------------------------------------------------------- checkpoints
def _model(kind):
    torch.manual_seed(1)
    if kind == "trajectory":
        cfg = ModelConfig.trajectory(UNetConfig(4, [16, 32], 32, 64, 16), text_encoder="hashing-16")
    else:
        cfg = ModelConfig.motion(UNetConfig(263, [16, 32], 32, 64, 16), text_encoder="hashing-16", seed=3)
    m = GMDModel(cfg, torch.randn(263), torch.rand(263) + 0.5)
    return _perturb(m).eval()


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


def test_orthogonal_emphasis_projection_is_well_conditioned():
    """The shipped basis: condition number exactly c, unit variance kept, exact inverse; the
    published Gaussian basis is badly conditioned (why the shipped model does not use it)."""
    import torch

    from gmd_ros.models.projection import EmphasisProjection

    ortho = EmphasisProjection(c=10.0, basis="orthogonal")
    s = torch.linalg.svdvals(ortho.A.double())
    assert float(s.max() / s.min()) == pytest.approx(10.0, rel=1e-4)
    x = torch.randn(4000, 263, generator=torch.Generator().manual_seed(0))
    assert float(ortho.project(x).var()) == pytest.approx(1.0, abs=0.05)
    assert torch.allclose(ortho.unproject(ortho.project(x)), x, atol=1e-4)
    # the trajectory rows weigh c times more in every projected value
    norms = ortho.A.double().norm(dim=1)
    assert float(norms[:3].mean() / norms[3:].mean()) == pytest.approx(10.0, rel=1e-4)
    gauss = EmphasisProjection(c=10.0, basis="gaussian")
    sg = torch.linalg.svdvals(gauss.A.double())
    assert float(sg.max() / sg.min()) > 1000.0
    with pytest.raises(ValueError, match="basis"):
        EmphasisProjection(basis="identity")


def test_mish_matches_torch_mish_and_its_gradient():
    from gmd_ros.models.unet import Mish
    x = torch.cat([torch.linspace(-60, 60, 2001), torch.randn(5000) * 4]).double().float()
    xa = x.clone().requires_grad_(True)
    xb = x.clone().requires_grad_(True)
    ya, yb = Mish()(xa), torch.nn.functional.mish(xb)
    assert torch.isfinite(ya).all()
    torch.testing.assert_close(ya, yb, rtol=1e-6, atol=1e-6)
    g = torch.randn_like(x)
    ya.backward(g)
    yb.backward(g)
    torch.testing.assert_close(xa.grad, xb.grad, rtol=1e-5, atol=1e-5)


def test_temporal_lowpass_keeps_ends_and_lines_and_removes_shake():
    from gmd_ros.motion.filters import temporal_lowpass
    T = 40
    t = torch.arange(T, dtype=torch.float32)
    line = (0.3 * t - 2.0).expand(2, 3, T).clone()
    assert torch.allclose(temporal_lowpass(line, 1.0), line, atol=1e-5)  # a walk at constant speed passes
    shake = line + 0.5 * (-1.0) ** t  # frame-to-frame alternation: the shake the issue measures
    out = temporal_lowpass(shake, 1.0)
    assert torch.allclose(out[..., [0, -1]], shake[..., [0, -1]])  # start and end frames kept
    inner = (out - line)[..., 3:-3]
    assert inner.abs().max() < 0.05 * 0.5  # the alternation is damped by > 95 %
    assert temporal_lowpass(shake, 0.0) is shake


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
