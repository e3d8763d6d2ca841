"""Emphasis projection (GMD paper section 4.1, "Solution 1").

``A ~ N(0, 1)^{D x D}`` from a seed; the emphasised rows (heading, root x, root z: 0, 1, 2) are
multiplied by ``c`` and the whole matrix divided by ``sqrt(D - k + k c^2)`` (k emphasised rows) so
projected features keep unit variance.  With row vectors, ``x_proj = x_norm @ A`` and
``x_norm = x_proj @ A_inv``.  ``A`` and ``A_inv`` are buffers: they are saved in and loaded from
the checkpoint (a loaded model never regenerates them).
"""
from __future__ import annotations

import math
from typing import Sequence

import numpy as np
import torch
import torch.nn as nn

__all__ = ["EmphasisProjection"]


class EmphasisProjection(nn.Module):
    def __init__(self, dim: int = 263, c: float = 10.0, emphasized: Sequence[int] = (0, 1, 2),
                 seed: int = 0):
        super().__init__()
        self.dim, self.c, self.emphasized, self.seed = int(dim), float(c), tuple(int(e) for e in emphasized), int(seed)
        g = torch.Generator().manual_seed(self.seed)
        A = torch.randn(self.dim, self.dim, generator=g, dtype=torch.float64)
        k = len(self.emphasized)
        A[list(self.emphasized)] *= self.c
        A /= math.sqrt(self.dim - k + k * self.c ** 2)
        A_inv = torch.linalg.inv(A)
        self.register_buffer("A", A.float())
        self.register_buffer("A_inv", A_inv.float())

    def config(self) -> dict:
        return {"dim": self.dim, "c": self.c, "emphasized": list(self.emphasized), "seed": self.seed}

    def _apply_matrix(self, x, M: torch.Tensor, channel_dim: int):
        is_np = isinstance(x, np.ndarray)
        xt = torch.as_tensor(x) if is_np else x
        if xt.shape[channel_dim] != self.dim:
            raise ValueError(f"projection expects {self.dim} features on dim {channel_dim}, "
                             f"got shape {tuple(xt.shape)}")
        if channel_dim not in (-1, xt.ndim - 1):
            xt = xt.movedim(channel_dim, -1)
            out = (xt @ M.to(xt.dtype).to(xt.device)).movedim(-1, channel_dim)
        else:
            out = xt @ M.to(xt.dtype).to(xt.device)
        return out.numpy() if is_np else out

    def project(self, x, channel_dim: int = -1):
        """``x_proj = x @ A`` over the feature axis ``channel_dim`` (-1 rows; 1 for (B,C,T))."""
        return self._apply_matrix(x, self.A, channel_dim)

    def unproject(self, x, channel_dim: int = -1):
        """``x = x_proj @ A_inv`` (inverse of :meth:`project`)."""
        return self._apply_matrix(x, self.A_inv, channel_dim)

    def forward(self, x):
        return self.project(x)
