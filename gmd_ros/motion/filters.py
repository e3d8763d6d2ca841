"""Filters along time shared by the models and the motion clean-up (no ROS import)."""
from __future__ import annotations

import math

import torch
import torch.nn.functional as F

__all__ = ["temporal_lowpass"]


def temporal_lowpass(x: torch.Tensor, sigma: float, truncate: float = 3.0) -> torch.Tensor:
    """Gaussian low-pass of ``x (B, C, T)`` along time (sigma in frames; <= 0: ``x`` itself; the
    kernel reaches ``truncate`` sigmas, at most T - 1 frames), differentiable.  The ends are padded by point reflection (``2 x_0 - x_k``), so the first and last
    frames keep their values and a linear trend (a root walking on) passes through unchanged.  A
    per-channel filter commutes with the normalisation and the emphasis projection, so model space
    and feature space give the same result."""
    if not sigma or sigma <= 0 or x.shape[-1] < 3:
        return x
    T = x.shape[-1]
    r = min(int(math.ceil(truncate * sigma)), T - 1)
    k = torch.arange(-r, r + 1, dtype=x.dtype, device=x.device)
    kernel = torch.exp(-0.5 * (k / sigma) ** 2)
    kernel = (kernel / kernel.sum()).view(1, 1, -1)
    head = 2 * x[..., :1] - x[..., 1:r + 1].flip(-1)
    tail = 2 * x[..., -1:] - x[..., -r - 1:-1].flip(-1)
    padded = torch.cat([head, x, tail], -1)
    B, C = x.shape[0], x.shape[1]
    return F.conv1d(padded.reshape(B * C, 1, -1), kernel).reshape(B, C, T)
