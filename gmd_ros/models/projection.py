"""Emphasis projection (GMD paper section 4.1, "Solution 1").

``A ~ N(0, 1)^{D x D}`` from a seed; the emphasised rows (heading, root x, root z: 0, 1, 2) are
multiplied by ``c`` and the whole matrix divided by ``sqrt(D - k + k c^2)`` (k emphasised rows) so
projected features keep unit variance.  With row vectors, ``x_proj = x_norm @ A`` and
``x_norm = x_proj @ A_inv``.  ``A`` and ``A_inv`` are buffers: they are saved in and loaded from
the checkpoint (a loaded model never regenerates them).

``basis="gaussian"`` is the published matrix. Its condition number is large (about 6500 for
D = 263, seed 0), so ``A_inv`` magnifies a denoiser's error up to ~900x in some directions: fine
for a model trained for days, but a small model trained for an hour on a CPU decoded to motion
moving hundreds of m/s. ``basis="orthogonal"`` keeps the idea (every projected value mixes all
features, and the trajectory rows weigh ``c`` times more) with the Gaussian's orthonormalised
rows: the condition number is exactly ``c``. The shipped default model uses it.

``basis="imported"``: matrices read from files (the published ``rand_proj.npy`` and
``inv_rand_proj.npy``, :meth:`EmphasisProjection.from_matrices`).  A seed cannot regenerate them,
and the inverse is kept exactly as stored (float32), not recomputed.  Built from its config
alone, an imported projection holds NaN until a checkpoint's tensors are loaded into it, and
refuses to project before that.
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
                 seed: int = 0, basis: str = "gaussian"):
        super().__init__()
        if basis not in ("gaussian", "orthogonal", "imported"):
            raise ValueError(f"basis must be 'gaussian', 'orthogonal' or 'imported', got {basis!r}")
        self.dim, self.c, self.emphasized, self.seed = int(dim), float(c), tuple(int(e) for e in emphasized), int(seed)
        self.basis = basis
        if basis == "imported":  # placeholders, filled by from_matrices or a checkpoint load
            nan = torch.full((self.dim, self.dim), float("nan"))
            self.register_buffer("A", nan.clone())
            self.register_buffer("A_inv", nan.clone())
            return
        g = torch.Generator().manual_seed(self.seed)
        A = torch.randn(self.dim, self.dim, generator=g, dtype=torch.float64)
        k = len(self.emphasized)
        if basis == "orthogonal":
            q, r = torch.linalg.qr(A)
            A = q * torch.sign(torch.diagonal(r))  # a uniformly random orthogonal matrix
            A *= math.sqrt(self.dim)  # unit-norm rows -> rows of N(0,1)-like scale
        A[list(self.emphasized)] *= self.c
        A /= math.sqrt(self.dim - k + k * self.c ** 2)
        A_inv = torch.linalg.inv(A)
        self.register_buffer("A", A.float())
        self.register_buffer("A_inv", A_inv.float())

    @classmethod
    def from_matrices(cls, A, A_inv, c: float = 10.0, emphasized: Sequence[int] = (0, 1, 2),
                      max_inverse_error: float = 1e-2) -> "EmphasisProjection":
        """An imported projection: ``A`` and its stored inverse ``A_inv``, both kept as float32.

        ``c`` and ``emphasized`` are recorded only (they describe how ``A`` was made).  Raises
        ``ValueError`` for non-square, mismatched or non-finite matrices, or when ``A @ A_inv``
        is farther than ``max_inverse_error`` from the identity (the wrong pair of files).
        """
        A = torch.as_tensor(np.asarray(A)).float()
        A_inv = torch.as_tensor(np.asarray(A_inv)).float()
        if A.ndim != 2 or A.shape[0] != A.shape[1] or A_inv.shape != A.shape:
            raise ValueError(f"projection matrices must be square and alike, got {tuple(A.shape)} "
                             f"and {tuple(A_inv.shape)}")
        if not (torch.isfinite(A).all() and torch.isfinite(A_inv).all()):
            raise ValueError("projection matrices hold NaN or inf")
        err = float((A.double() @ A_inv.double() - torch.eye(A.shape[0], dtype=torch.float64)).abs().max())
        if err > max_inverse_error:
            raise ValueError(f"the inverse projection is not the inverse of the projection "
                             f"(max |A A_inv - I| = {err:.3g})")
        proj = cls(dim=A.shape[0], c=c, emphasized=emphasized, basis="imported")
        proj.A.copy_(A)
        proj.A_inv.copy_(A_inv)
        return proj

    def config(self) -> dict:
        return {"dim": self.dim, "c": self.c, "emphasized": list(self.emphasized), "seed": self.seed,
                "basis": self.basis}

    def _apply_matrix(self, x, M: torch.Tensor, channel_dim: int):
        if self.basis == "imported" and bool(torch.isnan(M[0, 0])):
            raise RuntimeError("imported projection matrices were never loaded (build the model "
                               "with load_model or EmphasisProjection.from_matrices)")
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
