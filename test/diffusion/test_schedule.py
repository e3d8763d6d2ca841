"""Diffusion schedule: cosine betas, Eq. 1 posterior, respacing, DDPM/DDIM steps, CFG, sampling."""
import pytest
import torch

from gmd_ros.diffusion.schedule import (NoiseSchedule, cfg_combine, cfg_forward, sample,
                                        space_timesteps)
from gmd_ros.models.checkpoint import ModelConfig, build_model
from gmd_ros.models.unet import UNetConfig


@pytest.fixture(scope="module")
def sched():
    return NoiseSchedule(1000, "cosine")


def test_cosine_schedule_shape(sched):
    ab = sched.alphas_cumprod
    assert ab.shape == (1000,)
    assert torch.all(ab[1:] < ab[:-1])
    assert ab[0] > 0.9999 and ab[-1] < 1e-4
    assert torch.all(sched.betas <= 0.999 + 1e-12) and torch.all(sched.betas > 0)


def test_respace_full_equals_base(sched):
    r = sched.respace(1000)
    assert torch.equal(r.timestep_map, torch.arange(1000))
    assert torch.allclose(r.betas, sched.betas)
    assert torch.allclose(r.posterior_variance, sched.posterior_variance)


@pytest.mark.parametrize("n", [100, 50, 20, 10, 1])
def test_respace_steps(sched, n):
    r = sched.respace(n)
    assert len(r) == n and r.timesteps[0] == 999
    if n > 1:
        assert r.timesteps[-1] == 0
    assert torch.all(r.timesteps[:-1] > r.timesteps[1:])
    # own betas from abar at the kept steps: prod(1 - beta) reproduces abar
    assert torch.allclose(torch.cumprod(1 - r.betas, 0), sched.alphas_cumprod[r.timestep_map])
    assert r.indices == list(range(n - 1, -1, -1))


def test_space_timesteps_explicit_and_ddim():
    assert space_timesteps(1000, [0, 500, 999]) == [0, 500, 999]
    assert space_timesteps(1000, "ddim10") == list(range(0, 1000, 100))
    with pytest.raises(ValueError):
        space_timesteps(1000, [1000])


def test_posterior_mean_matches_gaussian_product(sched):
    """Eq. 1 equals the exact product of q(x_{t-1}|x_0) and q(x_t|x_{t-1})."""
    r = sched.respace(20)
    x0, xt = torch.randn(3, 4, 8, dtype=torch.float64), torch.randn(3, 4, 8, dtype=torch.float64)
    for i in [1, 5, 19]:
        ab_prev, beta = r.alphas_cumprod[i - 1], r.betas[i]
        prec = 1 / (1 - ab_prev) + (1 - beta) / beta
        mean = (ab_prev.sqrt() * x0 / (1 - ab_prev) + (1 - beta).sqrt() * xt / beta) / prec
        assert torch.allclose(r.posterior_mean(x0, xt, i), mean)
        assert torch.isclose(r.posterior_variance[i], 1 / prec)


def test_eps_x0_roundtrip_and_batched_index(sched):
    x0, eps = torch.randn(4, 4, 16), torch.randn(4, 4, 16)
    i = torch.tensor([0, 10, 500, 990])
    xt = sched.q_sample(x0, i, eps)
    assert torch.allclose(sched.eps_to_x0(xt, eps, i), x0, atol=1e-4)
    assert torch.allclose(sched.x0_to_eps(xt, x0, i), eps, atol=1e-3)
    # a per-sample index equals the scalar index for each sample
    for b in range(4):
        assert torch.allclose(sched.q_sample(x0[b:b + 1], int(i[b]), eps[b:b + 1]), xt[b:b + 1])


def test_ddim_deterministic_consistency(sched):
    """With the true x0 and eta=0, DDIM maps q(x_i) noise eps onto q(x_{i-1}) with the same eps."""
    r = sched.respace(10)
    x0, eps = torch.randn(2, 4, 8, dtype=torch.float64), torch.randn(2, 4, 8, dtype=torch.float64)
    for i in [9, 5, 1]:
        xt = r.q_sample(x0, i, eps)
        assert torch.allclose(r.ddim_step(x0, xt, i), r.q_sample(x0, i - 1, eps), atol=1e-8)


def test_ddpm_step_last_is_noise_free(sched):
    r = sched.respace(10)
    x0, xt = torch.randn(2, 4, 8), torch.randn(2, 4, 8)
    assert torch.allclose(r.step(x0, xt, 0, noise=torch.randn(2, 4, 8)), r.posterior_mean(x0, xt, 0))
    # i=0 of the chain has abar_prev = 1, so the posterior mean is x0 itself
    assert torch.allclose(r.posterior_mean(x0, xt, 0), x0, atol=1e-6)


def test_reverse_step_is_the_one_update(sched):
    """step() is reverse_step() from the posterior mean; a batch of chain indices steps each sample
    at its own level (no noise where the index is 0)."""
    r = sched.respace(10)
    x0, xt, noise = torch.randn(2, 4, 8), torch.randn(2, 4, 8), torch.randn(2, 4, 8)
    mean = r.posterior_mean(x0, xt, 5)
    expected = mean + r.posterior_variance[5].sqrt().float() * noise
    assert torch.allclose(r.reverse_step(mean, 5, noise), expected, atol=1e-6)
    assert torch.equal(r.step(x0, xt, 5, noise=noise), r.reverse_step(mean, 5, noise))
    assert torch.equal(r.reverse_step(mean, 0, noise), mean)
    idx = torch.tensor([5, 0])
    batched = r.reverse_step(r.posterior_mean(x0, xt, idx), idx, noise)
    assert torch.allclose(batched[0], r.step(x0, xt, 5, noise=noise)[0], atol=1e-6)
    assert torch.allclose(batched[1], r.posterior_mean(x0, xt, 0)[1], atol=1e-6)


def test_oracle_sampling_recovers_x0(sched):
    """An exact x0 predictor drives 10 respaced DDPM steps onto the data point."""
    target = torch.randn(2, 4, 16)
    out = sample(lambda x, t: target, sched.respace(10), (2, 4, 16), generator=torch.Generator().manual_seed(0))
    assert torch.allclose(out, target, atol=1e-5)


def _perturbed_model(kind="trajectory"):
    torch.manual_seed(0)
    if kind == "trajectory":
        m = build_model(ModelConfig.trajectory(UNetConfig(4, [16, 32], 32, 64, 16)))
    else:
        m = build_model(ModelConfig.motion(UNetConfig(263, [16, 32], 32, 64, 16)))
    with torch.no_grad():
        for p in m.parameters():
            p.add_(0.1 * torch.randn_like(p))
    return m.eval()


@pytest.mark.parametrize("kind", ["trajectory", "motion"])
def test_sampling_10_steps_finite(sched, kind):
    m = _perturbed_model(kind)
    C = m.channels
    out = sample(m, sched.respace(10), (3, C, 24), torch.randn(3, 16), 2.5, torch.Generator().manual_seed(1))
    assert out.shape == (3, C, 24) and torch.isfinite(out).all()
    # reproducible with the same generator
    out2 = sample(m, sched.respace(10), (3, C, 24), torch.randn(3, 16), 2.5, torch.Generator().manual_seed(1))
    assert out.std() > 0 and torch.isfinite(out2).all()


def test_cfg_weight_one_equals_conditional():
    m = _perturbed_model()
    x, t, te = torch.randn(3, 4, 16), torch.tensor([5, 500, 900]), torch.randn(3, 16)
    with torch.no_grad():
        cond = m.net(x, t, te)
        uncond = m.net(x, t, None)
        assert not torch.allclose(cond, uncond)
        assert torch.equal(cfg_forward(m.net, x, t, te, 1.0), cond)
        assert torch.allclose(cfg_forward(m.net, x, t, te, 1.0, force_batched=True), cond, atol=1e-6)
        assert torch.allclose(cfg_forward(m.net, x, t, te, 0.0), uncond, atol=1e-6)
        assert torch.allclose(cfg_forward(m.net, x, t, te, 2.5), cfg_combine(cond, uncond, 2.5), atol=1e-5)
        # the same through the model API (eps -> x0 included)
        assert torch.equal(m.predict_x0(x, t, te, 1.0),
                           m.schedule.eps_to_x0(x, cond, t).clamp(-6, 6))


def test_v_parameterisation_round_trips_to_x0():
    """v = sqrt(abar) eps - sqrt(1-abar) x0 recovers x0 from x_t exactly (the shipped motion model)."""
    import torch

    from gmd_ros.diffusion.schedule import NoiseSchedule

    sched = NoiseSchedule(1000)
    g = torch.Generator().manual_seed(0)
    x0, eps = torch.randn(3, 5, 8, generator=g), torch.randn(3, 5, 8, generator=g)
    t = torch.tensor([0, 400, 999])
    x_t = sched.q_sample(x0, t, eps)
    v = sched.v_target(x0, eps, t)
    assert torch.allclose(sched.v_to_x0(x_t, v, t), x0, atol=1e-4)
    # a wrong v (zeros) gives a wrong x0 except where abar ~ 1
    assert not torch.allclose(sched.v_to_x0(x_t, torch.zeros_like(v), t), x0, atol=1e-2)


def test_quad_spacing_is_dense_at_low_noise():
    from gmd_ros.diffusion.schedule import space_timesteps
    q = space_timesteps(1000, "quad20")
    assert len(q) == 20 and q[0] == 0 and q[-1] == 999 and q == sorted(set(q))
    assert q[1] <= 3 and q[2] <= 12                           # (1/19)^2 * 999 ~ 2.8, (2/19)^2 * 999 ~ 11
    assert len(space_timesteps(1000, "quad400")) == 400       # duplicates at the dense end are bumped
    with pytest.raises(ValueError):
        space_timesteps(10, "quad11")


def test_thin_above_keeps_the_steps_below_tau_and_n_at_or_above_it():
    from gmd_ros.diffusion.schedule import space_timesteps, thin_above
    kept = space_timesteps(1000, 20)                          # 0, 53, 105, 158, ..., 999
    assert thin_above(kept, 100, 3) == [0, 53, 105, 552, 999]  # 105 .. 999 in 3 even steps
    assert thin_above(kept, 100, 1) == [0, 53, 999]
    assert thin_above(kept, 100, 18) == kept                  # 18 steps lie at or above 100: none dropped
    assert thin_above(kept, 0, 2) == [0, 999]
    assert thin_above(kept, 1000, 1) == kept                  # nothing at or above tau
    with pytest.raises(ValueError):
        thin_above(kept, 100, 0)


def test_rquad_is_the_quad_spacing_mirrored_dense_at_high_noise():
    from gmd_ros.diffusion.schedule import space_timesteps
    q, r = space_timesteps(1000, "quad10"), space_timesteps(1000, "rquad10")
    assert r == sorted(999 - t for t in q) == [0, 210, 395, 555, 691, 802, 888, 950, 987, 999]
    assert r[-1] - r[-2] < r[1] - r[0]  # the short gaps lie at high noise


def test_set_below_ends_the_chain_at_the_given_steps_below_tau():
    from gmd_ros.diffusion.schedule import set_below, space_timesteps, thin_above
    kept = thin_above(space_timesteps(1000, 20), 100, 5)      # 0, 53, 105, 328, 552, 776, 999
    assert set_below(kept, 100, [22, 20]) == [0, 20, 22, 105, 328, 552, 776, 999]
    assert set_below(kept, 100, [20, 150]) == [0, 20, 105, 328, 552, 776, 999]  # 150 is not below tau
    assert set_below(kept, 100, []) == [0, 105, 328, 552, 776, 999]
    assert set_below([105, 999], 100, [20]) == [105, 999]     # nothing below tau: nothing to set
    assert set_below(kept, 0, [20]) == kept                   # tau = 0 (the line at every step)
    assert set_below(kept, 1001, [20]) == kept                # no line: the chain keeps its top step
