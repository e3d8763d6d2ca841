"""Gaussian diffusion schedule: cosine betas, forward noising, posterior, respacing, DDPM/DDIM steps.

Notation follows the GMD paper (``gmd-paper.md`` section 3.1).  The paper writes ``alpha_t`` for
the *cumulative* product; here that is ``alphas_cumprod`` (``abar``) and ``alpha_t = 1 - beta_t``
is the per-step factor.

* forward noising  ``q(x_t | x_0) = N(sqrt(abar_t) x_0, (1 - abar_t) I)``           (:meth:`q_sample`)
* posterior mean   ``mu_t = sqrt(abar_{t-1}) beta_t / (1-abar_t) x_0
                            + sqrt(alpha_t) (1-abar_{t-1}) / (1-abar_t) x_t``       (Eq. 1)
* fixed-small variance ``Sigma_t = (1-abar_{t-1}) / (1-abar_t) beta_t``              (Eq. 1, [20])
* ``x_0 = (x_t - sqrt(1-abar_t) eps) / sqrt(abar_t)``                                 (section 3.1)
* classifier-free guidance ``w * cond + (1 - w) * uncond``                           (section 3.1)

A model trained with ``T = 1000`` samples with few steps through :meth:`NoiseSchedule.respace`:
the respaced chain keeps a subset ``S`` of the original steps and gets its own betas,
``beta_i = 1 - abar[S_i] / abar[S_{i-1}]`` ("spaced diffusion").  Chain index ``i`` runs
``0 .. n-1`` from the *least* noisy kept step to the most noisy one; ``timestep_map[i]`` is the
original ``t`` the network is called with.  ``timesteps`` lists the original steps in sampling
(descending) order and ``indices`` the chain indices in the same order, so a sampler loops::

    for i in respaced.indices:          # n-1, ..., 0
        t = respaced.t_batch(i, batch)  # original timesteps for the network
        x0 = model.predict_x0(x, t, text_emb)
        x = respaced.step(x0, x, i, generator=g)

Everything is plain torch; the chain constants are float64 and cast to the input's dtype.
"""
from __future__ import annotations

import math
from typing import Callable, Iterable, Optional, Sequence, Union

import torch

Index = Union[int, torch.Tensor]

__all__ = [
    "cosine_alphas_cumprod",
    "linear_alphas_cumprod",
    "space_timesteps",
    "space_timesteps_published",
    "thin_above",
    "set_below",
    "Chain",
    "NoiseSchedule",
    "Respaced",
    "cfg_combine",
    "cfg_forward",
    "sample",
]


# --------------------------------------------------------------------------- schedules
def cosine_alphas_cumprod(T: int = 1000, s: float = 0.008, max_beta: float = 0.999) -> torch.Tensor:
    """Cosine schedule (Nichol & Dhariwal): ``abar(t) = cos^2(((t/T)+s)/(1+s) * pi/2)``.

    Returns ``abar`` of shape (T,) in float64, built from betas clipped at ``max_beta`` like the
    published implementation (``beta_t = min(1 - abar(t+1)/abar(t), max_beta)``).
    """
    def f(u: float) -> float:
        return math.cos((u + s) / (1 + s) * math.pi / 2) ** 2

    betas = torch.tensor([min(1 - f((i + 1) / T) / f(i / T), max_beta) for i in range(T)],
                         dtype=torch.float64)
    return torch.cumprod(1.0 - betas, 0)


def linear_alphas_cumprod(T: int = 1000) -> torch.Tensor:
    """DDPM linear betas scaled to T (``1e-4 .. 0.02`` at T=1000), as float64 ``abar``."""
    scale = 1000.0 / T
    betas = torch.linspace(scale * 1e-4, scale * 0.02, T, dtype=torch.float64)
    return torch.cumprod(1.0 - betas, 0)


def space_timesteps(T: int, steps: Union[int, Iterable[int], str], rule: str = "project") -> list:
    """Which original steps a respaced chain keeps, ascending.

    ``rule="published"`` applies the published GMD implementation's rule instead
    (:func:`space_timesteps_published`); the default ``"project"`` is described here.

    ``steps`` an int ``n``: ``n`` evenly spaced steps from 0 to ``T-1`` inclusive
    (``round(k (T-1)/(n-1))``); ``"ddimN"``: the DDIM stride ``range(0, T, T//N)``; ``"quadN"``:
    ``N`` steps spaced quadratically, ``round((k/(N-1))^2 (T-1))`` (DDIM's "quad" spacing: dense at
    low noise, where a few-step chain otherwise leaves frame-to-frame jitter); ``"rquadN"``: the
    quadratic spacing mirrored, ``T-1`` minus those, dense at high noise, where the motion model
    chooses its gait phase; an iterable: exactly those original steps.
    """
    if rule == "published":
        return space_timesteps_published(T, steps)
    if rule != "project":
        raise ValueError(f"respacing rule must be 'project' or 'published', got {rule!r}")
    if isinstance(steps, str):
        if steps.startswith("rquad"):
            return sorted(T - 1 - t for t in space_timesteps(T, steps[1:]))
        if steps.startswith("quad"):
            n = int(steps[4:])
            if not 2 <= n <= T:
                raise ValueError(f"cannot respace {T} steps to {steps!r}")
            kept = []
            for k in range(n):  # strictly increasing: bump a duplicate at the dense end
                t = int(round((k / (n - 1)) ** 2 * (T - 1)))
                kept.append(max(t, kept[-1] + 1) if kept else t)
            if kept[-1] > T - 1:
                raise ValueError(f"cannot respace {T} steps to {steps!r}")
            return kept
        if steps.startswith("ddim"):
            n = int(steps[4:])
            stride = max(T // n, 1)
            return list(range(0, T, stride))[:n]
        steps = int(steps)
    if isinstance(steps, int):
        n = steps
        if not 1 <= n <= T:
            raise ValueError(f"cannot respace {T} steps to {n}")
        if n == 1:
            return [T - 1]
        stride = (T - 1) / (n - 1)
        kept = sorted({int(round(k * stride)) for k in range(n)})
        if len(kept) != n:  # cannot happen for n <= T, but be explicit
            raise ValueError(f"respacing {T} -> {n} produced duplicates")
        return kept
    kept = sorted({int(s) for s in steps})
    if not kept or kept[0] < 0 or kept[-1] >= T:
        raise ValueError(f"respaced steps must lie in [0, {T - 1}], got {kept[:3]}..{kept[-3:]}")
    return kept


def space_timesteps_published(T: int, sections: Union[int, Iterable[int], str]) -> list:
    """The published implementation's respacing (guided-diffusion's rule), ascending.

    ``sections``: an int ``n``, a list of counts or a string ``"10,15,20"``: the ``T`` steps are
    cut into ``len(sections)`` nearly equal parts (the first ``T % len`` one step longer) and each
    part keeps its count of steps by *accumulating* a fractional stride
    ``(size - 1) / (count - 1)`` from the part's start and rounding (Python's ``round``).  A part
    of count 1 keeps its first step, so ``n = 1`` keeps ``[0]``.  The accumulated stride can round
    differently from the ``k * stride`` of the project rule (e.g. n = 7, 13).  ``"ddimN"``: the
    smallest integer stride ``s`` with ``len(range(0, T, s)) == N``.
    """
    if isinstance(sections, str):
        if sections.startswith("ddim"):
            n = int(sections[4:])
            for stride in range(1, T):
                if len(range(0, T, stride)) == n:
                    return list(range(0, T, stride))
            raise ValueError(f"cannot keep exactly {n} of {T} steps with an integer stride")
        sections = [int(c) for c in sections.split(",")]
    counts = [int(sections)] if isinstance(sections, int) else [int(c) for c in sections]
    if not counts or min(counts) < 0:
        raise ValueError(f"respacing section counts must be non-negative, got {counts}")
    base, extra = divmod(T, len(counts))
    kept, start = set(), 0
    for k, count in enumerate(counts):
        size = base + (1 if k < extra else 0)
        if size < count:
            raise ValueError(f"cannot keep {count} steps of a section of {size}")
        stride = 1.0 if count <= 1 else (size - 1) / (count - 1)
        pos = 0.0
        for _ in range(count):
            kept.add(start + round(pos))
            pos += stride
        start += size
    return sorted(kept)


def thin_above(kept: Sequence[int], tau: int, n: int) -> list:
    """``kept`` (ascending original steps) with at most ``n`` of its steps at or above ``tau``,
    evenly spaced from the lowest of them to the highest (the highest alone for ``n == 1``); the
    steps below ``tau`` stay as they are.  E.g. ``thin_above(space_timesteps(1000, 20), 100, 3)``
    is ``[0, 53, 105, 552, 999]``."""
    if n < 1:
        raise ValueError(f"thin_above keeps at least 1 step at or above tau, got {n}")
    below = [t for t in kept if t < tau]
    above = [t for t in kept if t >= tau]
    if len(above) <= n:
        return list(kept)
    lo, hi = above[0], above[-1]
    picks = [hi] if n == 1 else sorted({int(round(lo + k * (hi - lo) / (n - 1))) for k in range(n)})
    return below + picks


def set_below(kept: Sequence[int], tau: int, steps: Sequence[int]) -> list:
    """``kept`` (ascending original steps) with its steps below ``tau`` replaced by 0 and those of
    ``steps`` below ``tau``; the steps at or above ``tau`` stay as they are, and so does a chain with
    no step below ``tau`` or none at or above it (its top step starts the chain).  E.g.
    ``set_below([0, 53, 105, 552, 999], 100, [20, 22])`` is ``[0, 20, 22, 105, 552, 999]``."""
    if not any(t < tau for t in kept) or not any(t >= tau for t in kept):
        return list(kept)
    low = sorted({int(t) for t in steps if 0 < t < tau})
    return [0] + low + [t for t in kept if t >= tau]


def _extract(arr: torch.Tensor, i: Index, x: torch.Tensor) -> torch.Tensor:
    """``arr[i]`` broadcast to ``x``'s shape: scalar for an int, (B, 1, ..., 1) for a (B,) tensor."""
    if isinstance(i, torch.Tensor) and i.ndim > 0:
        v = arr.to(x.device)[i.to(x.device).long()]
        return v.to(x.dtype).reshape(-1, *([1] * (x.ndim - 1)))
    return arr[int(i)].to(device=x.device, dtype=x.dtype)


# --------------------------------------------------------------------------- the chain
class Chain:
    """A diffusion chain given by its cumulative products ``abar`` (float64, ascending noise).

    Holds every derived constant of Eq. 1 and implements the per-step maths.  Both the full
    schedule (:class:`NoiseSchedule`) and a respaced one (:class:`Respaced`) are chains.
    """

    def __init__(self, alphas_cumprod: torch.Tensor, timestep_map: Sequence[int]):
        ab = alphas_cumprod.to(torch.float64)
        self.num_steps = int(ab.shape[0])
        self.timestep_map = torch.as_tensor(list(timestep_map), dtype=torch.long)
        self.alphas_cumprod = ab
        self.alphas_cumprod_prev = torch.cat([ab.new_ones(1), ab[:-1]])
        self.betas = 1.0 - ab / self.alphas_cumprod_prev
        self.alphas = 1.0 - self.betas
        self.sqrt_alphas_cumprod = ab.sqrt()
        self.sqrt_one_minus_alphas_cumprod = (1.0 - ab).sqrt()
        self.sqrt_recip_alphas_cumprod = (1.0 / ab).sqrt()
        self.sqrt_recipm1_alphas_cumprod = (1.0 / ab - 1.0).sqrt()
        # Eq. 1 (fixed-small variance, "Sigma_t = (1-abar_{t-1})/(1-abar_t) beta_t")
        self.posterior_variance = self.betas * (1.0 - self.alphas_cumprod_prev) / (1.0 - ab)
        self.posterior_mean_coef1 = self.betas * self.alphas_cumprod_prev.sqrt() / (1.0 - ab)
        self.posterior_mean_coef2 = (1.0 - self.alphas_cumprod_prev) * self.alphas.sqrt() / (1.0 - ab)

    # ---- ordering helpers
    def __len__(self) -> int:
        return self.num_steps

    @property
    def timesteps(self) -> torch.Tensor:
        """Original timesteps in sampling order (descending)."""
        return self.timestep_map.flip(0)

    @property
    def indices(self) -> list:
        """Chain indices in sampling order: ``[n-1, ..., 0]``."""
        return list(range(self.num_steps - 1, -1, -1))

    def t_batch(self, i: int, batch: int, device=None) -> torch.Tensor:
        """Original timestep of chain index ``i`` as a (batch,) long tensor (network input)."""
        return self.timestep_map[int(i)].repeat(batch).to(device or "cpu")

    def original_t(self, i: Index) -> torch.Tensor:
        """Original timestep(s) for chain index(es) ``i``."""
        return self.timestep_map[torch.as_tensor(i).long()]

    # ---- forward process
    def q_sample(self, x0: torch.Tensor, i: Index, noise: Optional[torch.Tensor] = None,
                 generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """Sample ``x_i ~ q(x_i | x_0) = N(sqrt(abar_i) x_0, (1 - abar_i) I)``."""
        if noise is None:
            noise = torch.randn(x0.shape, generator=generator, dtype=x0.dtype, device=x0.device)
        return _extract(self.sqrt_alphas_cumprod, i, x0) * x0 + \
            _extract(self.sqrt_one_minus_alphas_cumprod, i, x0) * noise

    # ---- conversions (section 3.1)
    def eps_to_x0(self, x_t: torch.Tensor, eps: torch.Tensor, i: Index) -> torch.Tensor:
        """``x_0 = (x_t - sqrt(1 - abar_i) eps) / sqrt(abar_i)``."""
        return _extract(self.sqrt_recip_alphas_cumprod, i, x_t) * x_t - \
            _extract(self.sqrt_recipm1_alphas_cumprod, i, x_t) * eps

    def x0_to_eps(self, x_t: torch.Tensor, x0: torch.Tensor, i: Index) -> torch.Tensor:
        """``eps = (x_t - sqrt(abar_i) x_0) / sqrt(1 - abar_i)``."""
        return (_extract(self.sqrt_recip_alphas_cumprod, i, x_t) * x_t - x0) / \
            _extract(self.sqrt_recipm1_alphas_cumprod, i, x_t)

    def v_to_x0(self, x_t: torch.Tensor, v: torch.Tensor, i: Index) -> torch.Tensor:
        """v-parameterisation (Salimans & Ho 2022): ``x_0 = sqrt(abar) x_t - sqrt(1 - abar) v``."""
        return _extract(self.sqrt_alphas_cumprod, i, x_t) * x_t - \
            _extract(self.sqrt_one_minus_alphas_cumprod, i, x_t) * v

    def x0_to_v(self, x_t: torch.Tensor, x0: torch.Tensor, i: Index) -> torch.Tensor:
        """The inverse of :meth:`v_to_x0`: ``v = (sqrt(abar) x_t - x_0) / sqrt(1 - abar)``."""
        return (_extract(self.sqrt_alphas_cumprod, i, x_t) * x_t - x0) / \
            _extract(self.sqrt_one_minus_alphas_cumprod, i, x_t)

    def v_target(self, x0: torch.Tensor, noise: torch.Tensor, i: Index) -> torch.Tensor:
        """``v = sqrt(abar) eps - sqrt(1 - abar) x_0`` (the v-model's training target)."""
        return _extract(self.sqrt_alphas_cumprod, i, x0) * noise - \
            _extract(self.sqrt_one_minus_alphas_cumprod, i, x0) * x0

    # ---- reverse process
    def posterior_mean(self, x0: torch.Tensor, x_t: torch.Tensor, i: Index) -> torch.Tensor:
        """Mean of ``q(x_{i-1} | x_i, x_0)`` (Eq. 1)."""
        return _extract(self.posterior_mean_coef1, i, x_t) * x0 + \
            _extract(self.posterior_mean_coef2, i, x_t) * x_t

    def variance(self, i: Index, like: torch.Tensor) -> torch.Tensor:
        """Fixed-small posterior variance ``Sigma_i`` (Eq. 1), broadcast like ``like``."""
        return _extract(self.posterior_variance, i, like)

    def reverse_step(self, mean: torch.Tensor, i: Index, noise: Optional[torch.Tensor] = None,
                     generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """The one ancestral step: ``x_{i-1} = mean + sqrt(Sigma_i) z`` (``mean`` itself at i = 0).

        ``mean`` is the posterior mean (Eq. 1), possibly shifted by guidance (Eq. 2, 8, 10)."""
        if isinstance(i, int) or (isinstance(i, torch.Tensor) and i.ndim == 0):
            if int(i) == 0:
                return mean
            if noise is None:
                noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
            return mean + self.variance(i, mean).sqrt() * noise
        if noise is None:
            noise = torch.randn(mean.shape, generator=generator, dtype=mean.dtype, device=mean.device)
        nonzero = (i.to(mean.device) != 0).to(mean.dtype).reshape(-1, *([1] * (mean.ndim - 1)))
        return mean + nonzero * self.variance(i, mean).sqrt() * noise

    def step(self, x0: torch.Tensor, x_t: torch.Tensor, i: Index,
             noise: Optional[torch.Tensor] = None,
             generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """One DDPM step without guidance: :meth:`reverse_step` from the posterior mean of (x0, x_t)."""
        return self.reverse_step(self.posterior_mean(x0, x_t, i), i, noise, generator)

    def ddim_step(self, x0: torch.Tensor, x_t: torch.Tensor, i: Index, eta: float = 0.0,
                  noise: Optional[torch.Tensor] = None,
                  generator: Optional[torch.Generator] = None) -> torch.Tensor:
        """One DDIM step (Song et al. Eq. 12); ``eta=0`` is deterministic, ``eta=1`` ~ DDPM."""
        eps = self.x0_to_eps(x_t, x0, i)
        ab = _extract(self.alphas_cumprod, i, x_t)
        ab_prev = _extract(self.alphas_cumprod_prev, i, x_t)
        sigma = eta * ((1 - ab_prev) / (1 - ab) * (1 - ab / ab_prev)).clamp(min=0).sqrt()
        out = ab_prev.sqrt() * x0 + (1 - ab_prev - sigma ** 2).clamp(min=0).sqrt() * eps
        if eta > 0:
            if noise is None:
                noise = torch.randn(x_t.shape, generator=generator, dtype=x_t.dtype, device=x_t.device)
            out = out + sigma * noise
        return out


class Respaced(Chain):
    """A chain over a subset of the original steps (see module docstring)."""

    def __init__(self, base_alphas_cumprod: torch.Tensor, kept: Sequence[int]):
        kept = list(kept)
        super().__init__(base_alphas_cumprod[torch.as_tensor(kept)], kept)
        self.original_num_steps = int(base_alphas_cumprod.shape[0])

    def __repr__(self) -> str:
        return f"Respaced({self.num_steps} of {self.original_num_steps} steps)"


class NoiseSchedule(Chain):
    """The full T-step schedule (``kind`` "cosine", as GMD, or "linear")."""

    def __init__(self, T: int = 1000, kind: str = "cosine"):
        if kind == "cosine":
            ab = cosine_alphas_cumprod(T)
        elif kind == "linear":
            ab = linear_alphas_cumprod(T)
        else:
            raise ValueError(f"unknown noise schedule kind {kind!r} (cosine|linear)")
        super().__init__(ab, range(T))
        self.T = T
        self.kind = kind

    def respace(self, steps: Union[int, Iterable[int], str], rule: str = "project") -> Respaced:
        """Chain over ``space_timesteps(T, steps, rule)``; ``respace(T)`` equals the full chain."""
        return Respaced(self.alphas_cumprod, space_timesteps(self.T, steps, rule))

    def __repr__(self) -> str:
        return f"NoiseSchedule(T={self.T}, kind={self.kind!r})"


# --------------------------------------------------------------------------- CFG + sampling
def cfg_combine(cond: torch.Tensor, uncond: torch.Tensor, w: float) -> torch.Tensor:
    """Classifier-free guidance ``w * cond + (1 - w) * uncond = uncond + w (cond - uncond)``."""
    return uncond + w * (cond - uncond)


def cfg_forward(net: Callable, x: torch.Tensor, t: torch.Tensor,
                text_emb: Optional[torch.Tensor], guidance: Optional[float] = 2.5,
                force_batched: bool = False, traj_cond: Optional[torch.Tensor] = None) -> torch.Tensor:
    """Network output under classifier-free guidance, in ONE batched forward.

    ``net(x, t, text_emb, cond_mask[, traj_cond])`` is a
    :class:`~gmd_ros.models.unet.TemporalUNet`-like callable; ``traj_cond`` (the trajectory
    condition, or None) goes to both halves: guidance drops only the text.  ``text_emb is None`` or ``guidance is None``: a single forward (unconditional,
    resp. conditional).  ``guidance == 1`` is exactly the conditional output (one forward unless
    ``force_batched``).  Otherwise conditional and unconditional halves run as one batch of 2B.
    """
    B = x.shape[0]
    kw = {} if traj_cond is None else {"traj_cond": traj_cond}
    if text_emb is None:
        return net(x, t, None, None, **kw)
    if guidance is None or (guidance == 1.0 and not force_batched):
        return net(x, t, text_emb, None, **kw)
    mask = torch.cat([torch.ones(B, dtype=torch.bool, device=x.device),
                      torch.zeros(B, dtype=torch.bool, device=x.device)])
    if traj_cond is not None:
        kw = {"traj_cond": torch.cat([traj_cond, traj_cond])}
    out = net(torch.cat([x, x]), torch.cat([t, t]), torch.cat([text_emb, text_emb]), mask, **kw)
    return cfg_combine(out[:B], out[B:], float(guidance))


@torch.no_grad()
def sample(model, respaced: Chain, shape: Sequence[int], text_emb: Optional[torch.Tensor] = None,
           guidance: Optional[float] = 2.5, generator: Optional[torch.Generator] = None,
           method: str = "ddpm", eta: float = 0.0, device=None, dtype=torch.float32,
           return_x0: bool = False) -> torch.Tensor:
    """Plain unguided ancestral sampling (for tests and benchmarks).

    ``model`` is a :class:`~gmd_ros.models.checkpoint.GMDModel` (anything with
    ``predict_x0(x_t, t, text_emb, guidance)``) or a callable ``f(x_t, t) -> x0``.
    Starts from ``x_T ~ N(0, I)`` of ``shape`` and runs the respaced chain down to ``x_0``.
    """
    if device is None:
        try:
            device = next(model.parameters()).device
        except (AttributeError, StopIteration):
            device = torch.device("cpu")
    x = torch.randn(tuple(shape), generator=generator, dtype=dtype, device="cpu").to(device)
    B = x.shape[0]
    x0 = x
    for i in respaced.indices:
        t = respaced.t_batch(i, B, device)
        if hasattr(model, "predict_x0"):
            x0 = model.predict_x0(x, t, text_emb, guidance)
        else:
            x0 = model(x, t)
        noise = torch.randn(x.shape, generator=generator, dtype=dtype, device="cpu").to(device)
        if method == "ddim":
            x = respaced.ddim_step(x0, x, i, eta=eta, noise=noise)
        else:
            x = respaced.step(x0, x, i, noise=noise)
    return (x, x0) if return_x0 else x
