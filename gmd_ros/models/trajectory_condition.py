"""The trajectory condition: a ground path given to the motion model as clean input channels.

GMD's stage 2 hands the motion model stage 1's path by imputation alone (Eq. 6): the path enters
the denoiser only through the noised sample ``x_t``, and the legs of the models trained here then
follow the text and not the path: their stride and cadence stay the same at any imposed root speed
(``bench/gait_speed.py``), so the feet slide whenever the path's speed differs from the text's
usual one.  A model trained with
``cond_channels`` = :data:`COND_CHANNELS` also sees the path clean, beside ``x_t``, at every noise
level, the way inpainting diffusion models see the known part of an image; the imputation still
runs as published.

Channels of :func:`trajectory_condition`, ``(B, 5, T)``, zero where the path is not given:

0. the mask ``m`` (1 where the path is given);
1. - 2. root x, z, normalised like the model's feature dims 1 and 2;
3. - 4. the ground velocity (x, z), m/s, central differences within the given frames.

A model with the channels and no path (text-only single-stage sampling) gets zeros, which it
was trained on too (``train.trajectory_given``).

A model trained with ``cond_channels`` = :data:`COND_CHANNELS` + :data:`CONTACT_CHANNELS` (the
contact condition, ``model.contact_condition``) also takes the toes' stance frames:

5. - 6. left / right toe: +1 on the floor, -1 in the air, 0 not given (or no path).

In training they are the data's own contact labels (feature dims :data:`TOE_CONTACT_DIMS`), given
with the path to a share ``train.contacts_given`` of its samples; in stage 2 they are footsteps
planned on stage 1's path (:func:`gmd_ros.planning.footsteps.toe_stances`).
"""
from __future__ import annotations

from typing import Optional

import torch

from gmd_ros.types import FPS

COND_CHANNELS = 5
CONTACT_CHANNELS = 2
TOE_CONTACT_DIMS = (260, 262)  # the contact labels of joints 10 and 11 (left, right toe)


def trajectory_condition(model, xz: torch.Tensor, mask: torch.Tensor,
                         stances: Optional[torch.Tensor] = None) -> torch.Tensor:
    """``(B, K, T)`` condition channels of the ground path ``xz`` (B, T, 2) canonical metres where
    ``mask`` (B, T) is True (the given frames of a sample are its first ``mask.sum()`` frames; the
    rest, e.g. padding, is zero).  ``model`` supplies the normalisation of feature dims 1 and 2 and
    K (5, or 7 with the contact condition).  ``stances`` (B, T, 2), left / right toe: 1 (True) on
    the floor, 0 in the air, 0.5 not given; only for a model that ``takes_contacts`` (None:
    none given)."""
    if xz.ndim != 3 or xz.shape[-1] != 2 or mask.shape != xz.shape[:2]:
        raise ValueError(f"xz must be (B, T, 2) and mask (B, T), got {tuple(xz.shape)} and {tuple(mask.shape)}")
    m = mask.to(xz.dtype)
    T = xz.shape[1]
    if T < 2:
        raise ValueError("the trajectory condition needs at least 2 frames")
    n = mask.sum(1).clamp(min=2) - 1  # the last given frame
    last = xz.gather(1, n.view(-1, 1, 1).expand(-1, 1, 2))
    step = last - xz.gather(1, (n - 1).view(-1, 1, 1).expand(-1, 1, 2))
    ahead = (torch.arange(T, device=xz.device).view(1, T, 1) - n.view(-1, 1, 1)).to(xz)
    held = torch.where(mask[..., None], xz, last + ahead * step)  # the path goes on at its last step
    vel = torch.gradient(held, dim=1)[0] * FPS
    mean, std = model.mean[1:3].to(xz), model.std[1:3].to(xz)
    pos = (xz - mean) / std
    parts = [m[..., None], pos, vel]
    if model.takes_contacts:
        c = torch.zeros_like(xz) if stances is None else stances.to(xz.dtype) * 2.0 - 1.0
        if c.shape != xz.shape:
            raise ValueError(f"stances must be (B, T, 2) like xz, got {tuple(c.shape)}")
        parts.append(c)
    elif stances is not None:
        raise ValueError("this model takes no contact condition (trained without model.contact_condition)")
    out = torch.cat(parts, -1) * m[..., None]
    return out.transpose(1, 2).contiguous()


def stances_given(cond: torch.Tensor) -> torch.Tensor:
    """``(B,)`` bool: which samples of a condition ``cond`` (B, K, T) carry their toes' stances
    (channels 5 - 6 non-zero somewhere); all False where K has no contact channels."""
    if cond.shape[1] < COND_CHANNELS + CONTACT_CHANNELS:
        return torch.zeros(cond.shape[0], dtype=torch.bool, device=cond.device)
    return (cond[:, COND_CHANNELS:COND_CHANNELS + CONTACT_CHANNELS] != 0).flatten(1).any(1)
