"""The temporal U-Net (gmd_ros.models.unet): its state dict maps key for key onto the published
checkpoints, shapes, zero init, the text mask, gradients, padding, Mish, the trajectory condition."""
from pathlib import Path

import numpy as np
import pytest
import torch
from harness import DATA
from tiny_models import perturb, tiny_motion_model

from gmd_ros.models.checkpoint import ModelConfig
from gmd_ros.models.trajectory_condition import COND_CHANNELS
from gmd_ros.models.unet import TemporalUNet, UNetConfig, sinusoidal_embedding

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


def test_unet_shapes_zero_init_and_cond_mask():
    cfg = UNetConfig(4, [16, 32, 64], 32, 64, 8)
    net = TemporalUNet(cfg)
    x, t, te = torch.randn(2, 4, 24), torch.tensor([1, 999]), torch.randn(2, 8)
    assert torch.count_nonzero(net(x, t, te)) == 0  # zero-initialised final conv
    perturb(net)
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
    net = perturb(TemporalUNet(UNetConfig(4, [16, 32], 32, 64, 8)))
    x = torch.randn(2, 4, 16, requires_grad=True)
    net(x, torch.tensor([3, 400]), torch.randn(2, 8)).square().sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all() and x.grad.abs().sum() > 0
    assert all(p.grad is not None for p in net.parameters())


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


def test_pad_to_setting():
    net = TemporalUNet(UNetConfig(in_channels=4, widths=[8, 16], emb_dim=16, time_mlp_dim=32,
                                  text_dim=8, pad_to=24))
    assert net.pad_frames(5) == 24 and net.pad(torch.zeros(1, 4, 5)).shape == (1, 4, 24)
    with pytest.raises(ValueError, match="pad_to=24"):
        net.pad_frames(25)
    with pytest.raises(ValueError, match="exactly 24"):
        net(torch.zeros(1, 4, 12), torch.zeros(1, dtype=torch.long))
    with pytest.raises(ValueError, match="multiple of 2"):
        UNetConfig(widths=[8, 16], pad_to=23).validate()
    default = TemporalUNet(UNetConfig(in_channels=4, widths=[8, 16, 16], emb_dim=16, time_mlp_dim=32, text_dim=8))
    assert default.pad_frames(121) == 124 and default.pad_frames(120) == 120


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
