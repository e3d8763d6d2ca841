"""1-D temporal UNet with AdaGN conditioning: the GMD denoiser (trajectory and motion models).

Structure (see ``shared/reference/gmd-checkpoint-layout.md``; module names mirror the published
checkpoints so a plain rename table maps them onto ours)::

    embed_timestep.time_embed.{0,2}  Linear(d,d) SiLU Linear(d,d) on the sinusoidal code of t
    embed_text                       Linear(text_dim, d); emb = time + text  (text zeroed = uncond)
    unet.time_mlp.{0,2}              Linear(d, h) Mish Linear(h, d) -> c (feeds every AdaGN)
    unet.downs.{i}.{0,1}             ResidualTemporalBlock x2 per level, unet.downs.{i}.3.conv
                                     Conv1d(k3, s2) downsample (absent on the last level)
    unet.mid_block1, unet.mid_block2
    unet.ups.{j}.{0,1}               first block takes cat(x, skip); unet.ups.{j}.3.conv
                                     ConvTranspose1d(k4, s2, p1) upsample
    unet.final_conv.0.block.{0,2}    Conv1d(k5)+GroupNorm(+Mish); unet.final_conv.1 Conv1d 1x1 (zero)

ResidualTemporalBlock: ``blocks.0.block1.{0,2}`` Conv1d(k5)+GroupNorm then AdaGN
``x * (1 + scale) + shift`` from ``time_mlp.1`` (Mish, zero-initialised Linear(d, 2*out)), Mish;
``blocks.1.block.{0,2}`` Conv1d(k5, zero-initialised)+GroupNorm+Mish; ``residual_conv`` 1x1 when
the width changes.  No attention (slot ``.2`` of each level is an Identity, as published).

Frames: the input is right-padded with zeros (:meth:`TemporalUNet.pad`) to a multiple of
``2**(levels-1)``, or to the fixed length ``UNetConfig.pad_to`` when set.  GroupNorm statistics
include the padded frames, so a model must be run with the padding it was trained with: the
published GMD models always pad to 224 frames (``pad_to=224``).

:func:`autocast_denoiser` runs a denoiser under fp16 autocast (the published sampler does so on
CUDA) and hands back float32.
"""
from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import List, Optional

import torch
import torch.nn as nn
import torch.nn.functional as F

__all__ = ["UNetConfig", "TemporalUNet", "ResidualTemporalBlock", "Mish", "sinusoidal_embedding",
           "autocast_denoiser", "AutocastDenoiser"]


@dataclass
class UNetConfig:
    """Shape of a :class:`TemporalUNet`.

    ``widths`` are the per-level channel widths after the input (published trajectory model:
    ``[64, 128, 256]``, motion model ``[1024] * 4``).  ``emb_dim`` is the conditioning width ``d``
    (512 published), ``time_mlp_dim`` the hidden width of ``unet.time_mlp`` (4 d published),
    ``text_dim`` the text encoder's feature size (512 CLIP, 384 MiniLM).  ``pad_to``: the fixed
    frame count every input is padded to (224 for the published models); ``None`` pads to the
    next multiple of ``2**(levels-1)``.  ``cond_channels``: extra input channels beside ``x`` that
    carry a clean condition (the trajectory condition of
    :mod:`gmd_ros.models.trajectory_condition`); the output keeps ``in_channels`` (0: none, as
    published).
    """

    in_channels: int = 4
    widths: List[int] = field(default_factory=lambda: [64, 128, 256])
    emb_dim: int = 512
    time_mlp_dim: int = 2048
    text_dim: int = 512
    groups: int = 8
    kernel_size: int = 5
    max_period: float = 10000.0
    pad_to: Optional[int] = None
    cond_channels: int = 0

    @property
    def levels(self) -> int:
        return len(self.widths)

    @property
    def frame_multiple(self) -> int:
        return 2 ** (self.levels - 1)

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "UNetConfig":
        known = {k: v for k, v in d.items() if k in cls.__dataclass_fields__}
        cfg = cls(**known)
        cfg.widths = [int(w) for w in cfg.widths]
        return cfg

    def validate(self) -> None:
        if self.levels < 1:
            raise ValueError("UNetConfig.widths must name at least one level")
        for w in self.widths:
            if w % self.groups:
                raise ValueError(f"width {w} is not divisible by groups={self.groups}")
        if self.emb_dim % 2:
            raise ValueError("emb_dim must be even (sinusoidal embedding)")
        if int(self.cond_channels) < 0:
            raise ValueError(f"cond_channels must be >= 0, got {self.cond_channels}")
        if self.pad_to is not None and (int(self.pad_to) < 1 or int(self.pad_to) % self.frame_multiple):
            raise ValueError(f"pad_to={self.pad_to} must be a positive multiple of {self.frame_multiple}")


def sinusoidal_embedding(t: torch.Tensor, dim: int, max_period: float = 10000.0) -> torch.Tensor:
    """Transformer sinusoidal code of (B,) timesteps, interleaved ``[sin, cos, sin, cos, ...]``.

    Equals a row of the published ``sequence_pos_encoder.pe`` table (``pe[t, 0, 0::2] = sin``,
    ``pe[t, 0, 1::2] = cos``, frequencies ``exp(-log(max_period) * 2k / dim)``).
    """
    half = torch.arange(0, dim, 2, device=t.device, dtype=torch.float32)
    freqs = torch.exp(half * (-math.log(max_period) / dim))
    args = t.float()[:, None] * freqs[None]
    out = torch.empty(t.shape[0], dim, device=t.device, dtype=torch.float32)
    out[:, 0::2] = torch.sin(args)
    out[:, 1::2] = torch.cos(args)
    return out


class Mish(nn.Module):
    """``torch.nn.functional.mish`` with ``nn.Mish``'s (empty) state-dict keys.  The native kernel
    is kept on purpose: imported published models must match the authors' outputs to 1e-5 (their
    t = 990 step magnifies rounding differences ~70x) and run under fp16 autocast."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.mish(x)


class Conv1dBlock(nn.Module):
    """Conv1d -> (slot 1, Identity) -> GroupNorm -> Mish; keys ``block.0``, ``block.2``."""

    def __init__(self, cin: int, cout: int, k: int, groups: int):
        super().__init__()
        self.block = nn.Sequential(nn.Conv1d(cin, cout, k, padding=k // 2), nn.Identity(),
                                   nn.GroupNorm(groups, cout), Mish())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.block(x)


class _AdaGNConv(nn.Module):
    """First conv of a residual block; keys ``block1.0`` (conv), ``block1.2`` (GroupNorm)."""

    def __init__(self, cin: int, cout: int, k: int, groups: int):
        super().__init__()
        self.block1 = nn.Sequential(nn.Conv1d(cin, cout, k, padding=k // 2), nn.Identity(),
                                    nn.GroupNorm(groups, cout))
        self.act = Mish()

    def forward(self, x: torch.Tensor, scale: torch.Tensor, shift: torch.Tensor) -> torch.Tensor:
        h = self.block1(x)
        return self.act(h * (1 + scale) + shift)


class ResidualTemporalBlock(nn.Module):
    """Two Conv1d(k5)+GroupNorm+Mish with AdaGN on the first and a 1x1 residual when widths differ."""

    def __init__(self, cin: int, cout: int, emb_dim: int, k: int = 5, groups: int = 8):
        super().__init__()
        self.blocks = nn.ModuleList([_AdaGNConv(cin, cout, k, groups), Conv1dBlock(cout, cout, k, groups)])
        self.time_mlp = nn.Sequential(Mish(), nn.Linear(emb_dim, 2 * cout))
        nn.init.zeros_(self.time_mlp[1].weight)
        nn.init.zeros_(self.time_mlp[1].bias)
        nn.init.zeros_(self.blocks[1].block[0].weight)
        nn.init.zeros_(self.blocks[1].block[0].bias)
        self.residual_conv = nn.Conv1d(cin, cout, 1) if cin != cout else nn.Identity()

    def forward(self, x: torch.Tensor, c: torch.Tensor) -> torch.Tensor:
        scale, shift = self.time_mlp(c).unsqueeze(-1).chunk(2, dim=1)  # scale first
        h = self.blocks[0](x, scale, shift)
        h = self.blocks[1](h)
        return h + self.residual_conv(x)


class Downsample1d(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.conv = nn.Conv1d(dim, dim, 3, stride=2, padding=1)

    def forward(self, x):
        return self.conv(x)


class Upsample1d(nn.Module):
    def __init__(self, dim: int):
        super().__init__()
        self.conv = nn.ConvTranspose1d(dim, dim, 4, stride=2, padding=1)

    def forward(self, x):
        return self.conv(x)


class _UNetCore(nn.Module):
    """The ``unet.*`` part: time MLP, downs, mids, ups, final conv."""

    def __init__(self, cfg: UNetConfig):
        super().__init__()
        d, k, g = cfg.emb_dim, cfg.kernel_size, cfg.groups
        dims = [cfg.in_channels + cfg.cond_channels] + list(cfg.widths)
        pairs = list(zip(dims[:-1], dims[1:]))
        self.time_mlp = nn.Sequential(nn.Linear(d, cfg.time_mlp_dim), Mish(),
                                      nn.Linear(cfg.time_mlp_dim, d))
        self.downs = nn.ModuleList()
        for i, (cin, cout) in enumerate(pairs):
            last = i == len(pairs) - 1
            self.downs.append(nn.ModuleList([
                ResidualTemporalBlock(cin, cout, d, k, g),
                ResidualTemporalBlock(cout, cout, d, k, g),
                nn.Identity(),
                Downsample1d(cout) if not last else nn.Identity(),
            ]))
        mid = dims[-1]
        self.mid_block1 = ResidualTemporalBlock(mid, mid, d, k, g)
        self.mid_block2 = ResidualTemporalBlock(mid, mid, d, k, g)
        self.ups = nn.ModuleList()
        for cin, cout in reversed(pairs[1:]):
            self.ups.append(nn.ModuleList([
                ResidualTemporalBlock(cout * 2, cin, d, k, g),
                ResidualTemporalBlock(cin, cin, d, k, g),
                nn.Identity(),
                Upsample1d(cin),
            ]))
        w0 = dims[1]
        self.final_conv = nn.Sequential(Conv1dBlock(w0, w0, k, g), nn.Conv1d(w0, cfg.in_channels, 1))
        nn.init.zeros_(self.final_conv[1].weight)
        nn.init.zeros_(self.final_conv[1].bias)

    def forward(self, x: torch.Tensor, emb: torch.Tensor) -> torch.Tensor:
        c = self.time_mlp(emb)
        skips = []
        for b1, b2, _attn, down in self.downs:
            x = b2(b1(x, c), c)
            skips.append(x)
            x = down(x)
        x = self.mid_block2(self.mid_block1(x, c), c)
        for b1, b2, _attn, up in self.ups:
            x = torch.cat([x, skips.pop()], dim=1)
            x = b2(b1(x, c), c)
            x = up(x)
        return self.final_conv(x)


class _TimestepEmbedder(nn.Module):
    """``embed_timestep.time_embed``: Linear(d,d) SiLU Linear(d,d) on the sinusoidal code."""

    def __init__(self, d: int, max_period: float):
        super().__init__()
        self.d, self.max_period = d, max_period
        self.time_embed = nn.Sequential(nn.Linear(d, d), nn.SiLU(), nn.Linear(d, d))

    def forward(self, t: torch.Tensor) -> torch.Tensor:
        return self.time_embed(sinusoidal_embedding(t, self.d, self.max_period))


class TemporalUNet(nn.Module):
    """GMD denoiser: ``forward(x (B,C,T), t (B,), text_emb (B,text_dim)|None, cond_mask (B,)|None,
    traj_cond (B,cond_channels,T)|None)``.

    ``t`` are original timesteps (0..T-1, long).  ``cond_mask[b] = True`` keeps the text of
    sample ``b``; ``False`` (or ``text_emb=None``) zeroes the text feature, leaving
    ``embed_text``'s bias (the unconditional model of classifier-free guidance).  ``traj_cond``
    goes beside ``x`` into the first block of a model with ``cond_channels`` (None: zeros, no
    condition).  ``T`` (frames) must be a multiple of ``2**(levels-1)``; see :meth:`pad_frames` /
    :meth:`pad`.
    """

    def __init__(self, cfg: UNetConfig):
        super().__init__()
        cfg.validate()
        self.cfg = cfg
        self.embed_timestep = _TimestepEmbedder(cfg.emb_dim, cfg.max_period)
        self.embed_text = nn.Linear(cfg.text_dim, cfg.emb_dim)
        self.unet = _UNetCore(cfg)

    # ---- frame padding helpers
    def pad_frames(self, T: int) -> int:
        """``pad_to`` when set (``T`` may not exceed it), else the smallest multiple of
        ``2**(levels-1)`` that is >= T."""
        if self.cfg.pad_to is not None:
            if int(T) > self.cfg.pad_to:
                raise ValueError(f"{T} frames exceed this model's fixed input length "
                                 f"(pad_to={self.cfg.pad_to} frames)")
            return int(self.cfg.pad_to)
        m = self.cfg.frame_multiple
        return ((int(T) + m - 1) // m) * m

    def pad(self, x: torch.Tensor) -> torch.Tensor:
        """Right-pad (B,C,T) with zeros to :meth:`pad_frames` (T)."""
        T = x.shape[-1]
        P = self.pad_frames(T)
        return x if P == T else F.pad(x, (0, P - T))

    def embed(self, t: torch.Tensor, text_emb: Optional[torch.Tensor],
              cond_mask: Optional[torch.Tensor]) -> torch.Tensor:
        """``emb = time_embed(pe[t]) + embed_text(text * mask)`` (B, emb_dim)."""
        B = t.shape[0]
        if text_emb is None:
            text_emb = torch.zeros(B, self.cfg.text_dim, device=t.device)
        else:
            if text_emb.shape != (B, self.cfg.text_dim):
                raise ValueError(f"text_emb must be ({B}, {self.cfg.text_dim}), got {tuple(text_emb.shape)}")
            if cond_mask is not None:
                text_emb = text_emb * cond_mask.to(text_emb.dtype).reshape(B, 1)
        return self.embed_timestep(t) + self.embed_text(text_emb.to(self.embed_text.weight.dtype))

    def forward(self, x: torch.Tensor, t: torch.Tensor, text_emb: Optional[torch.Tensor] = None,
                cond_mask: Optional[torch.Tensor] = None, traj_cond: Optional[torch.Tensor] = None) -> torch.Tensor:
        if x.ndim != 3 or x.shape[1] != self.cfg.in_channels:
            raise ValueError(f"x must be (B, {self.cfg.in_channels}, T), got {tuple(x.shape)}")
        if x.shape[-1] % self.cfg.frame_multiple:
            raise ValueError(f"frames {x.shape[-1]} not a multiple of {self.cfg.frame_multiple}; "
                             "use TemporalUNet.pad()")
        if self.cfg.pad_to is not None and x.shape[-1] != self.cfg.pad_to:
            raise ValueError(f"frames {x.shape[-1]}: this model runs on inputs padded to exactly "
                             f"{self.cfg.pad_to} frames; use TemporalUNet.pad()")
        t = t.reshape(-1).to(x.device)
        if t.shape[0] == 1 and x.shape[0] > 1:
            t = t.expand(x.shape[0])
        emb = self.embed(t, text_emb, cond_mask)
        return self.unet(self._with_condition(x, traj_cond), emb)

    def _with_condition(self, x: torch.Tensor, traj_cond: Optional[torch.Tensor]) -> torch.Tensor:
        K = self.cfg.cond_channels
        if traj_cond is not None and not K:
            raise ValueError("this model takes no trajectory condition (cond_channels = 0)")
        if not K:
            return x
        if traj_cond is None:
            traj_cond = x.new_zeros(x.shape[0], K, x.shape[-1])
        elif traj_cond.shape != (x.shape[0], K, x.shape[-1]):
            raise ValueError(f"traj_cond must be {(x.shape[0], K, x.shape[-1])}, got {tuple(traj_cond.shape)}")
        return torch.cat([x, traj_cond.to(x)], dim=1)

    def num_parameters(self) -> int:
        return sum(p.numel() for p in self.parameters())


class AutocastDenoiser:
    """``net`` called under ``torch.autocast(device_type, dtype)``; the output is cast to float32.

    The published sampler runs the UNet this way (CUDA, fp16); the classifier-free combination and
    the diffusion maths that follow stay in float32.  An input on another device type is an error
    (autocast would silently not apply).
    """

    def __init__(self, net, dtype: torch.dtype = torch.float16, device_type: str = "cuda"):
        self.net, self.dtype, self.device_type = net, dtype, device_type

    def __call__(self, x: torch.Tensor, *args, **kwargs) -> torch.Tensor:
        if x.device.type != self.device_type:
            raise ValueError(f"{self.dtype} autocast is set for {self.device_type} but the input is on "
                             f"{x.device.type}; turn the autocast option off on this device")
        with torch.autocast(device_type=self.device_type, dtype=self.dtype):
            out = self.net(x, *args, **kwargs)
        return out.float()


def autocast_denoiser(net, enabled: bool, dtype: torch.dtype = torch.float16, device_type: str = "cuda"):
    """``net`` itself when not ``enabled``, else an :class:`AutocastDenoiser` around it."""
    return AutocastDenoiser(net, dtype, device_type) if enabled else net
