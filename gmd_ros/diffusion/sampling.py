"""GMD guided and imputed reverse steps (paper Sec. 3.2, 4.1, 4.2; Algorithm 1).

Small named functions, one per equation, two imputation strategies and one loop
(:func:`guided_sample`) that composes them per step of a *respaced* chain
(:class:`gmd_ros.diffusion.schedule.Respaced`):

* :func:`dense_goal_gradient`      Eq. 7  gradient of ``G(P f(x_t))`` w.r.t. ``x_t`` through the
                                          denoiser (dense signal propagation), or w.r.t. x0 only.
* :func:`classifier_guidance`      Eq. 2  ``mu - s Sigma grad`` (Algorithm 1 line 8).
* :func:`masked_guidance`          Eq. 8  ``mu~ - (1 - M) s Sigma grad``.
* :func:`masked_guidance_projected` Eq. 9-10  ``mu~proj + A((1-M) Delta)``, ``Delta = -s Sigma A^-1 grad``.
* :func:`impute_sample`            Eq. 3  ``(1-M) x_{t-1} + M y_{t-1}``, ``y`` noised to the previous level.
* :func:`impute_x0`                Eq. 5  ``(1-M) x0 + M y``.
* :func:`impute_x0_projected`      Eq. 6  ``A((1-M) A^-1 x0proj + M y)`` (Algorithm 1 line 18).
* :class:`SampleImputer`           Eq. 3 on the sample after each step (stage 1, lines 4-10).
* :class:`X0Imputer`               Eq. 5/6 on the prediction plus masked guidance Eq. 8 / 9-10
                                          (stage 2, lines 15-24).
* :func:`averaged_x0`              not in the paper: at the low-noise steps, the mean of the
                                          predictions from x_t and from fresh noisings of the
                                          previous step's x0 (:class:`X0Averaging`).
  Both impute the point-to-point line while t >= tau (Sec. 5.2), then their target.

Conventions: model space is ``(B, C, T)``; a projected model's ``x_proj = x_norm @ A`` over the
channel axis.  ``y`` and masks ``M`` always live in *unprojected, normalised* model space
(``(B, C, T)``).  Thresholds (``tau``, "no guidance below t = 20") compare the *original*
timestep of each respaced step; the variance ``Sigma`` is the respaced chain's posterior variance
(larger per step when there are few steps, so the total push stays comparable).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import torch

from ..types import ModelError, PlanningError, Status

__all__ = [
    "GuidanceSettings", "X0Averaging", "ModelSpace", "Denoiser", "Imputation", "Canceled", "Imputer", "SampleImputer", "X0Imputer",
    "dense_goal_gradient", "classifier_guidance", "masked_guidance", "masked_guidance_projected",
    "impute_sample", "impute_x0", "impute_x0_projected", "normalize_gradient", "averaged_x0", "guided_sample",
]


class Canceled(PlanningError):
    def __init__(self, message: str = "canceled"):
        super().__init__(Status.CANCELED, message)


# ----------------------------------------------------------------------------------------------
# settings
# ----------------------------------------------------------------------------------------------
@dataclass
class GuidanceSettings:
    """Classifier guidance of one stage (Eq. 2).

    ``scale``: s of Eq. 2 (the published 100 is for 1000 steps with the 1000-step Sigma; here Sigma
    is the respaced one, so the same s gives a comparable total push).  ``max_step``: the guidance
    shift ``s Sigma grad`` is clipped per sample to this RMS (normalised units) for stability with
    few, large steps (``None`` = no clipping, the published behaviour).  ``dense``: Eq. 7 through
    the denoiser (False: gradient w.r.t. x0 only).  ``min_t``: no guidance for original t < min_t.
    """

    scale: float = 100.0
    max_step: Optional[float] = 0.1
    dense: bool = True
    min_t: int = 20


@dataclass
class X0Averaging:
    """The x0 prediction of the low-noise steps as a mean (:func:`averaged_x0`; not in the paper).

    At a step whose original t is below ``below_t`` and at least ``min_t`` (and after the first
    step), x0 is the mean of ``copies`` predictions made in one batched forward: one from the
    chain's ``x_t``, the others from the previous step's x0 (with the values imputed into x_t)
    noised afresh to level t.  A single prediction carries part of its input's noise into x0 as a
    shake that the later steps keep; the copies' noise is independent, so for a linear
    denoiser 2 copies halve that part's variance.  At t = 0 the input holds almost no noise
    (``min_t = 1`` leaves that step out).  ``copies = 1``: the plain prediction (as published).
    """

    copies: int = 1
    below_t: int = 600
    min_t: int = 0

    def __post_init__(self):
        for key in ("copies", "below_t", "min_t"):
            v = getattr(self, key)
            if not isinstance(v, int) or isinstance(v, bool):
                raise ValueError(f"x0_average.{key} must be an integer, got {v!r}")
        if self.copies < 1 or self.below_t < 0 or self.min_t < 0:
            raise ValueError(f"x0_average needs copies >= 1, below_t >= 0 and min_t >= 0, got "
                             f"{self.copies}, {self.below_t}, {self.min_t}")

    def applies(self, t: int) -> bool:
        return self.copies > 1 and self.min_t <= t < self.below_t


# ----------------------------------------------------------------------------------------------
# model space helpers
# ----------------------------------------------------------------------------------------------
class ModelSpace:
    """Converts between a model's space ``(B, C, T)`` (normalised, maybe projected) and root values.

    ``model`` is a :class:`gmd_ros.models.checkpoint.GMDModel` (mean/std (263,), ``dims``,
    ``projection`` or None).  Channels ``dims.index(0..2)`` are heading r, root x, root z (metres).
    """

    def __init__(self, model, use_projection: bool = True):
        self.model = model
        self.dims = list(model.dims)
        for d in (0, 1, 2):
            if d not in self.dims:
                raise ValueError(f"model does not cover root feature dim {d}")
        self.ch_heading = self.dims.index(0)
        self.ch_xz = [self.dims.index(1), self.dims.index(2)]
        self.C = len(self.dims)
        proj = getattr(model, "projection", None)
        if proj is not None and not use_projection:
            raise ValueError("emphasis projection cannot be switched off for a model trained with it; "
                             "the projection-off ablation needs a model trained without projection")
        self.projection = proj
        idx = torch.as_tensor(self.dims)
        self.mean = torch.as_tensor(model.mean).float()[idx]
        self.std = torch.as_tensor(model.std).float()[idx]

    # projection (channel axis 1)
    def project(self, x):
        return x if self.projection is None else self.projection.project(x, channel_dim=1)

    def unproject(self, x):
        return x if self.projection is None else self.projection.unproject(x, channel_dim=1)

    def features(self, x: torch.Tensor) -> torch.Tensor:
        """Model space (B, C, T) -> de-normalised features (B, T, C) (covered dims)."""
        xn = self.unproject(x).transpose(1, 2)
        return xn * self.std.to(xn) + self.mean.to(xn)

    def to_model(self, feats: torch.Tensor) -> torch.Tensor:
        """De-normalised features (B, T, C) -> model space (B, C, T)."""
        xn = (feats - self.mean.to(feats)) / self.std.to(feats)
        return self.project(xn.transpose(1, 2))

    def root(self, x: torch.Tensor):
        """Model space -> (ground xz (B,T,2) metres, heading r (B,T)) (differentiable), the order
        the goal functions take."""
        xn = self.unproject(x)
        h = xn[:, self.ch_heading] * self.std[self.ch_heading].to(xn) + self.mean[self.ch_heading].to(xn)
        xz = torch.stack([xn[:, c] * self.std[c].to(xn) + self.mean[c].to(xn) for c in self.ch_xz], -1)
        return xz, h

    def imputation_values(self, imp: "Imputation", T: int, device, dtype):
        """``P_z^x y`` and the mask ``M`` in unprojected normalised space, both (B, C, T)."""
        B = imp.xz.shape[0]
        y = torch.zeros(B, self.C, T, device=device, dtype=dtype)
        m = torch.zeros(B, self.C, T, device=device, dtype=torch.bool)
        if imp.pose is not None and imp.pose_mask is not None:
            pose = imp.pose[:, self.dims].to(device, dtype)
            norm = ((pose - self.mean.to(device, dtype)) / self.std.to(device, dtype)).T  # (C, T)
            keep = imp.pose_mask.to(device)
            y[:, :, keep] = norm[:, keep]
            m[:, :, keep] = True
        mask = imp.mask.to(device)
        for k, c in enumerate(self.ch_xz):
            v = (imp.xz[..., k].to(device, dtype) - self.mean[c].to(device, dtype)) / self.std[c].to(device, dtype)
            y[:, c] = torch.where(mask, v, y[:, c])
            m[:, c] |= mask
        if imp.heading is not None and imp.heading_mask is not None:
            c, hm = self.ch_heading, imp.heading_mask.to(device)
            v = (imp.heading.to(device, dtype) - self.mean[c].to(device, dtype)) / self.std[c].to(device, dtype)
            y[:, c] = torch.where(hm, v, y[:, c])
            m[:, c] |= hm
        return y, m


class Denoiser:
    """A model in its space bound to a text embedding (or None), a classifier-free guidance
    weight and, for a model that takes one, a trajectory condition (B, 5, T) (or None):
    ``denoiser(x_t, t) -> x0`` in model space (``t`` the (B,) original timesteps).

    ``cfg_min_t``: classifier-free guidance only where every row's original t >= cfg_min_t; below
    it the conditional prediction alone (one forward of the rows instead of two; 0: guidance at
    every step)."""

    def __init__(self, space: ModelSpace, text_emb: Optional[torch.Tensor] = None, cfg: Optional[float] = 2.5,
                 traj_cond: Optional[torch.Tensor] = None, cfg_min_t: int = 0):
        self.space, self.text_emb, self.cfg, self.traj_cond = space, text_emb, cfg, traj_cond
        self.cfg_min_t = cfg_min_t

    def __call__(self, x_t: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        """x0 of ``x_t`` (B', C, T); B' may be a multiple of the conditions' batch B, whose rows
        are then tiled (copy k of row b is row k B + b)."""
        text_emb, traj_cond = _tiled(self.text_emb, x_t.shape[0]), _tiled(self.traj_cond, x_t.shape[0])
        cfg = self.cfg
        if self.cfg_min_t and cfg is not None and int(t.max()) < self.cfg_min_t:
            cfg = None  # the conditional prediction alone
        try:
            return self.space.model.predict_x0(x_t, t, text_emb, cfg, traj_cond)
        except RuntimeError as e:  # shape/dtype/device/memory faults of the network
            raise ModelError(f"the model's forward pass failed: {type(e).__name__}: {e}") from e


def _tiled(cond: Optional[torch.Tensor], rows: int) -> Optional[torch.Tensor]:
    if cond is None or cond.shape[0] == rows:
        return cond
    if rows % cond.shape[0]:
        raise ModelError(f"a batch of {rows} rows does not tile conditions of {cond.shape[0]} rows")
    return cond.repeat(rows // cond.shape[0], *([1] * (cond.ndim - 1)))


@dataclass
class Imputation:
    """What to impute: ground positions ``xz`` (B, T, 2) metres where ``mask`` (B, T) is True,
    optionally the heading r (B, T) where ``heading_mask``, and whole frames: the features
    ``pose`` (T, 263) at the frames where ``pose_mask`` (T,) is True (every dim the model covers;
    ``xz`` and ``heading`` still win where they are imputed too)."""

    xz: torch.Tensor
    mask: torch.Tensor
    heading: Optional[torch.Tensor] = None
    heading_mask: Optional[torch.Tensor] = None
    pose: Optional[torch.Tensor] = None
    pose_mask: Optional[torch.Tensor] = None


# ----------------------------------------------------------------------------------------------
# the equations
# ----------------------------------------------------------------------------------------------
def dense_goal_gradient(predict_x0: Callable, x_t: torch.Tensor, goal_of_x0: Callable,
                        dense: bool = True):
    """Eq. 7 (dense signal propagation): ``grad_{x_t} G(P_x^z f(x_t))`` via autograd *through* the
    denoiser ``f = predict_x0``.  With ``dense=False`` the gradient is taken w.r.t. the prediction
    x0 only (``Delta_x0 = -grad_{x0} G``, Sec. 4.2 before "Problem 2"), not through the denoiser.

    Returns ``(x0 (detached), cost (B,) detached, grad (like x_t))``.
    """
    with torch.enable_grad():
        if dense:
            x_in = x_t.detach().requires_grad_(True)
            x0 = predict_x0(x_in)
            cost = goal_of_x0(x0)
            grad, = torch.autograd.grad(cost.sum(), x_in)
        else:
            with torch.no_grad():
                x0 = predict_x0(x_t.detach())
            x0 = x0.detach().requires_grad_(True)
            cost = goal_of_x0(x0)
            grad, = torch.autograd.grad(cost.sum(), x0)
    return x0.detach(), cost.detach(), grad.detach()


def normalize_gradient(shift: torch.Tensor, max_step: Optional[float]) -> torch.Tensor:
    """Clip the per-sample RMS of a guidance shift to ``max_step`` (no-op for None)."""
    if max_step is None:
        return shift
    rms = shift.flatten(1).pow(2).mean(1).sqrt().reshape(-1, *([1] * (shift.ndim - 1)))
    factor = torch.clamp(max_step / (rms + 1e-12), max=1.0)
    return shift * factor


def classifier_guidance(mu: torch.Tensor, grad: torch.Tensor, variance, scale: float,
                        max_step: Optional[float] = None) -> torch.Tensor:
    """Eq. 2 / Algorithm 1 line 8: ``mu_t = mu'_t - s Sigma_t grad G`` (score = -grad G)."""
    shift = normalize_gradient(scale * variance * grad, max_step)
    return mu - shift


def masked_guidance(mu_imputed: torch.Tensor, grad: torch.Tensor, mask: torch.Tensor, variance,
                    scale: float, max_step: Optional[float] = None) -> torch.Tensor:
    """Eq. 8: ``mu_t = mu~_t - (1 - M) * s Sigma_t grad`` (imputation where M, guidance elsewhere)."""
    shift = normalize_gradient((~mask).to(grad.dtype) * scale * variance * grad, max_step)
    return mu_imputed - shift


def masked_guidance_projected(mu_imputed_proj: torch.Tensor, grad_proj: torch.Tensor,
                              mask: torch.Tensor, projection, variance, scale: float,
                              max_step: Optional[float] = None) -> torch.Tensor:
    """Eq. 9-10 (Algorithm 1 lines 22-23) under emphasis projection:

    ``Delta = -s Sigma A^-1 grad_{x_t^proj} G(P A^-1 f(x_t^proj))`` (Eq. 9), then
    ``mu^proj = mu~^proj + A((1 - M) * Delta)`` (Eq. 10).  Row vectors: ``A^-1 v`` is ``v @ A_inv``.
    """
    delta = -scale * variance * projection.unproject(grad_proj, channel_dim=1)  # Eq. 9
    delta = (~mask).to(delta.dtype) * delta
    shift = projection.project(delta, channel_dim=1)  # A (1 - M) Delta
    shift = -normalize_gradient(-shift, max_step)
    return mu_imputed_proj + shift  # Eq. 10


def impute_sample(x_prev: torch.Tensor, y: torch.Tensor, mask: torch.Tensor, chain, i: int,
                  generator: Optional[torch.Generator] = None, projection=None) -> torch.Tensor:
    """Eq. 3 (Algorithm 1 line 10): ``x~_{t-1} = (1 - M) x_{t-1} + M y_{t-1}`` with
    ``y_{t-1} ~ N(sqrt(abar_{t-1}) y, (1 - abar_{t-1}) I)`` noised to the level *after* step ``i``
    of the respaced chain (``y`` itself after the last step, ``i == 0``).

    ``y``/``mask`` are unprojected (B, C, T); for a projected model the sample is unprojected,
    imputed and projected back (a linear map, so still Gaussian at the right level).
    """
    if i > 0:
        noise = torch.randn(y.shape, generator=generator, dtype=y.dtype).to(y.device)
        y_prev = chain.q_sample(y, i - 1, noise=noise)
    else:
        y_prev = y
    if projection is None:
        return torch.where(mask, y_prev, x_prev)
    x = projection.unproject(x_prev, channel_dim=1)
    return projection.project(torch.where(mask, y_prev, x), channel_dim=1)


def impute_x0(x0: torch.Tensor, y: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Eq. 5: ``x~_0 = (1 - M) x_{0,theta} + M P_z^x z*``."""
    return torch.where(mask, y, x0)


def impute_x0_projected(x0_proj: torch.Tensor, y: torch.Tensor, mask: torch.Tensor,
                        projection) -> torch.Tensor:
    """Eq. 6 (Algorithm 1 line 18): ``x~_0^proj = A((1 - M) A^-1 x_{0,theta}^proj + M P_z^x z*)``.

    Leaves every non-imputed dim of the *unprojected* x0 unchanged.
    """
    if projection is None:
        return impute_x0(x0_proj, y, mask)
    x0 = projection.unproject(x0_proj, channel_dim=1)
    return projection.project(torch.where(mask, y, x0), channel_dim=1)


def averaged_x0(denoiser: Callable, x_t: torch.Tensor, t: torch.Tensor, x0_prev: torch.Tensor, copies: int,
                chain, i: int, generator: Optional[torch.Generator] = None) -> torch.Tensor:
    """:class:`X0Averaging`: ``x0 = (f(x_t) + sum_k f(x_t^k)) / copies`` with
    ``x_t^k = sqrt(abar_t) x0_prev + sqrt(1 - abar_t) eps_k``, ``eps_k ~ N(0, I)`` (k = 1 .. copies-1),
    all ``copies`` inputs in one batched forward of ``denoiser(x, t)``.  ``x0_prev`` is the previous
    step's x0 (detached: the result depends on ``x_t`` through its first term only); ``i`` the
    respaced step of level t.  Differentiable in ``x_t``."""
    if copies <= 1:
        return denoiser(x_t, t)
    B = x_t.shape[0]
    noise = torch.randn(((copies - 1) * B,) + tuple(x_t.shape[1:]), generator=generator, dtype=x_t.dtype).to(x_t.device)
    renoised = chain.q_sample(x0_prev.detach().repeat(copies - 1, *([1] * (x_t.ndim - 1))), i, noise=noise)
    x0 = denoiser(torch.cat([x_t, renoised]), t.repeat(copies))
    return x0.reshape(copies, *x_t.shape).mean(0)


# ----------------------------------------------------------------------------------------------
# imputation strategies
# ----------------------------------------------------------------------------------------------
class Imputer:
    """When and what to impute, and the hooks :func:`guided_sample` calls at each step (this base
    imputes nothing at any step: it applies no targets).

    ``line`` (e.g. the point-to-point trajectory, Sec. 5.2) is the target while the original
    t >= ``tau``, then ``target`` (keyframes and the start, or stage 1's whole trajectory) while
    t >= ``min_t``; either may be None.  ``targets(t, like)`` gives that step's ``(y, M)``
    (unprojected normalised, (B, C, T)) or None; the hooks get it (None: nothing imputed)."""

    def __init__(self, space: Optional[ModelSpace] = None, target: Optional["Imputation"] = None,
                 line: Optional["Imputation"] = None, tau: int = 100, min_t: int = 0):
        self.space, self.target, self.line, self.tau, self.min_t = space, target, line, tau, min_t
        self._values: dict = {}

    def targets(self, t: int, like: torch.Tensor):
        if self.line is not None and t >= self.tau:
            return self._model_values("line", self.line, like)
        if self.target is not None and t >= self.min_t and bool(self.target.mask.any()):
            return self._model_values("target", self.target, like)
        return None

    def _model_values(self, name: str, imp: "Imputation", like: torch.Tensor):
        key = (name, like.device, like.dtype)
        if key not in self._values:
            self._values[key] = self.space.imputation_values(imp, like.shape[-1], like.device, like.dtype)
        return self._values[key]

    def impute_x0(self, x0, targets):
        return x0

    def guide(self, mu, grad, variance, guidance: GuidanceSettings, targets):
        return classifier_guidance(mu, grad, variance, guidance.scale, guidance.max_step)  # Eq. 2

    def impute_sample(self, x_prev, targets, chain, i: int, generator):
        return x_prev


class SampleImputer(Imputer):
    """Eq. 3 on ``x_{t-1}`` after an unmasked guided step (stage 1, Algorithm 1 lines 4-10)."""

    def impute_sample(self, x_prev, targets, chain, i: int, generator):
        if targets is None:
            return x_prev
        y, mask = targets
        return impute_sample(x_prev, y, mask, chain, i, generator, self.space.projection)  # Eq. 3


class X0Imputer(Imputer):
    """Eq. 5/6 on the x0 prediction, and guidance only where nothing is imputed (Eq. 8, or
    Eq. 9-10 under the emphasis projection): stage 2, Algorithm 1 lines 15-24."""

    def impute_x0(self, x0, targets):
        y, mask = targets
        return impute_x0_projected(x0, y, mask, self.space.projection)  # Eq. 6 (Eq. 5 without projection)

    def guide(self, mu, grad, variance, guidance: GuidanceSettings, targets):
        if targets is None:
            return super().guide(mu, grad, variance, guidance, targets)
        _, mask = targets
        proj = self.space.projection
        if proj is not None:
            return masked_guidance_projected(mu, grad, mask, proj, variance, guidance.scale, guidance.max_step)
        return masked_guidance(mu, grad, mask, variance, guidance.scale, guidance.max_step)  # Eq. 8


# ----------------------------------------------------------------------------------------------
# the loop
# ----------------------------------------------------------------------------------------------
def guided_sample(denoiser: Denoiser, x_T: torch.Tensor, chain, *, goal: Optional[Callable] = None,
                  guidance: Optional[GuidanceSettings] = None, imputer: Optional[Imputer] = None,
                  callback: Optional[Callable[[int, int], None]] = None,
                  generator: Optional[torch.Generator] = None,
                  averaging: Optional[X0Averaging] = None) -> torch.Tensor:
    """Run one stage of Algorithm 1 from ``x_T`` down a respaced chain; returns x_0 in model space.

    ``goal(xz (B,T,2), heading (B,T)) -> (B,)`` costs (canonical metres; a goal with
    ``needs_joints`` also gets ``joints`` (B,T,22,3) canonical), guided per ``guidance``
    while the original t >= ``guidance.min_t``; ``imputer`` the imputation strategy (None: none);
    ``callback(k, n)`` runs before step k of n and once after the last (k = n), e.g. to report
    progress or to raise :class:`Canceled`; ``generator`` draws the step noise (and the noise of
    ``averaging``'s copies: the x0 of a step below ``averaging.below_t`` is :func:`averaged_x0`).
    """
    guidance = guidance or GuidanceSettings()
    averaging = averaging or X0Averaging()
    imputer = imputer or Imputer()
    space = denoiser.space
    x = x_T
    B = x.shape[0]
    n = len(chain)
    x0_prev = None
    imputed = None  # the targets imputed into the current sample x (those of the previous step)

    def goal_of_x0(x0):
        if getattr(goal, "needs_joints", False):  # e.g. obstacles on every joint: decode x0 to joints
            from ..motion.representation import features_to_joints
            return goal(*space.root(x0), joints=features_to_joints(space.features(x0), absolute=True))
        return goal(*space.root(x0))

    for k, i in enumerate(chain.indices):
        if callback is not None:
            callback(k, n)
        t = int(chain.timestep_map[i])
        t_b = torch.full((B,), t, dtype=torch.long, device=x.device)
        targets = imputer.targets(t, x)
        if x0_prev is not None and averaging.applies(t):
            # the copies start from the last x0 with the targets in it that the sample x has
            base = x0_prev if imputed is None else impute_x0_projected(x0_prev, *imputed, space.projection)
            predict = lambda z: averaged_x0(denoiser, z, t_b, base, averaging.copies, chain, i, generator)  # noqa: E731
        else:
            predict = lambda z: denoiser(z, t_b)  # noqa: E731
        if goal is not None and t >= guidance.min_t and guidance.scale != 0:
            x0, _, grad = dense_goal_gradient(predict, x, goal_of_x0, guidance.dense)  # Eq. 7
        else:
            with torch.no_grad():
                x0 = predict(x)
            grad = None
        with torch.no_grad():
            if targets is not None:
                x0 = imputer.impute_x0(x0, targets)
            x0_prev = x0
            mu = chain.posterior_mean(x0, x, i)  # Eq. 1
            if grad is not None:
                mu = imputer.guide(mu, grad, chain.variance(i, x), guidance, targets)
            noise = torch.randn(x.shape, generator=generator, dtype=x.dtype).to(x.device) if i > 0 else None
            x_prev = chain.reverse_step(mu, i, noise)
            x_prev = imputer.impute_sample(x_prev, targets, chain, i, generator)
        x = x_prev.detach()
        imputed = targets
    if callback is not None:
        callback(n, n)
    return x
