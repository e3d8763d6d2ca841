"""Tiny random GMD models for tests, smoke runs and the golden check (seconds on a CPU).

The published UNet zero-initialises its last convs (a fresh model outputs 0); here every
zero-initialised parameter is re-drawn so the denoiser depends on x_t and gradients flow.
"""
from __future__ import annotations

import torch

from .checkpoint import ModelConfig, build_model
from .unet import UNetConfig

TEXT_ENCODER = "hashing-16"
TEXT_DIM = 16


def stats():
    """Plausible absolute-root mean/std (263,): heading/root std as published, root height 0.9 m."""
    mean = torch.zeros(263)
    std = torch.ones(263)
    mean[3] = 0.9
    std[0], std[1:3], std[3] = 0.646, 0.726, 0.154
    return mean, std


def body_stats():
    """Mean/std (263,) around a person standing: the mean is the rest pose's features, the pose
    dims vary by a few centimetres, so a tiny random motion model puts the joints where a body has
    them (the root as :func:`stats`)."""
    from ..motion import skeleton
    from ..motion.representation import feature_slices, joints_to_features

    rest = torch.as_tensor(skeleton.rest_pose(), dtype=torch.float64)
    rest[:, 1] -= rest[:, 1].min()
    mean = torch.as_tensor(joints_to_features(torch.stack([rest, rest])), dtype=torch.float32)[0]
    std = torch.full((263,), 0.03)
    base_mean, base_std = stats()
    root = slice(0, 4)
    mean[root], std[root] = base_mean[root], base_std[root]
    std[feature_slices()["contact"]] = 0.5
    return mean, std


def _randomise(model, seed: int, scale: float = 0.2):
    g = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        for p in model.net.parameters():
            if p.abs().sum() == 0 and p.ndim > 1:
                p.copy_(torch.randn(p.shape, generator=g) * scale / max(1.0, p[0].numel() ** 0.5))
    model.eval()
    return model


def tiny_trajectory_model(seed: int = 0):
    torch.manual_seed(seed)
    unet = UNetConfig(in_channels=4, widths=[8, 16], emb_dim=16, time_mlp_dim=32, text_dim=TEXT_DIM, groups=4)
    cfg = ModelConfig.trajectory(unet=unet, text_encoder=TEXT_ENCODER)
    mean, std = stats()
    return _randomise(build_model(cfg, mean, std), seed)


def tiny_motion_model(seed: int = 1, projection: bool = True, trajectory_condition: bool = False,
                      contact_condition: bool = False, body: bool = False):
    """``body``: :func:`body_stats` (joints where a body has them), else :func:`stats`."""
    from .trajectory_condition import COND_CHANNELS, CONTACT_CHANNELS

    torch.manual_seed(seed)
    cond = (COND_CHANNELS + CONTACT_CHANNELS * contact_condition) if trajectory_condition else 0
    unet = UNetConfig(in_channels=263, widths=[16, 16], emb_dim=16, time_mlp_dim=32, text_dim=TEXT_DIM, groups=4,
                      cond_channels=cond)
    cfg = ModelConfig.motion(unet=unet, text_encoder=TEXT_ENCODER, seed=seed)
    if not projection:
        cfg.projection = None
    mean, std = body_stats() if body else stats()
    return _randomise(build_model(cfg, mean, std), seed + 100)


class GaussianDenoiser(torch.nn.Module):
    """An analytic denoiser with a GMDModel's interface: the posterior mean for a smooth Gaussian
    prior, ``x0 = sqrt(abar_t) * smooth(x_t)`` (a temporal moving average spreads each frame's
    signal to its neighbours, like a learned motion denoiser).  Guidance behaviour can be tested
    with it, which random weights cannot show."""

    def __init__(self, like, width: int = 9):
        super().__init__()
        self.like = like
        self.config = like.config
        self.schedule = like.schedule
        self.register_buffer("mean", like.mean.clone())
        self.register_buffer("std", like.std.clone())
        self.projection = like.projection
        self.net = like.net
        self.width = width

    @property
    def dims(self):
        return self.like.dims

    def encode_text(self, texts):
        return self.like.encode_text(texts)

    @property
    def takes_trajectory(self):
        return False

    def predict_x0(self, x_t, t, text_emb=None, guidance=None, traj_cond=None):
        if traj_cond is not None:
            raise ValueError("the analytic denoiser takes no trajectory condition")
        ab = self.schedule.alphas_cumprod.to(x_t)[t.reshape(-1).long()].reshape(-1, 1, 1)
        k = torch.ones(x_t.shape[1], 1, self.width, dtype=x_t.dtype) / self.width
        sm = torch.nn.functional.conv1d(x_t, k, padding=self.width // 2, groups=x_t.shape[1])
        return ab.sqrt() * sm
