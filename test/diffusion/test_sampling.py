"""GMD guided/imputed reverse steps (Eq. 2, 3, 5-10) with tiny random models."""
import numpy as np
import pytest
import torch

from gmd_ros.diffusion.sampling import (Denoiser, GuidanceSettings, Imputation, Imputer, ModelSpace,
                                        SampleImputer, X0Averaging, X0Imputer, averaged_x0, classifier_guidance,
                                        dense_goal_gradient, guided_sample, impute_sample, impute_x0,
                                        impute_x0_projected, masked_guidance, masked_guidance_projected)
from gmd_ros.goals import KeyframeGoal, ObstacleGoal
from gmd_ros.maps import OccupancyGrid, SignedDistanceField
from gmd_ros.types import Pose2D
from tiny_models import GaussianDenoiser, tiny_motion_model, tiny_trajectory_model

T = 32


@pytest.fixture(scope="module")
def traj():
    return tiny_trajectory_model()


@pytest.fixture(scope="module")
def motion():
    return tiny_motion_model()


def obstacle_sdf():
    a = np.zeros((80, 80), np.int8)
    a[30:50, 30:50] = 100  # 1 m square at map (1.5..2.5)^2, res 0.05
    return SignedDistanceField.from_grid(OccupancyGrid.from_array(a, 0.05), outside="clamp")


def test_sdf_gradient_flows_back_to_x_t_through_the_denoiser(traj):
    """Eq. 7: grad_{x_t} of the obstacle cost (Eq. 13) through f(x_t) is non-zero and dense."""
    space = ModelSpace(traj)
    g = torch.Generator().manual_seed(0)
    x_t = torch.randn(2, 4, T, generator=g)
    t = torch.full((2,), 300, dtype=torch.long)
    start = Pose2D(2.0, 0.8, 1.5708)  # map (2, 0.8) facing +y: straight into the square
    goal = ObstacleGoal(obstacle_sdf(), start, safe_distance=0.3)

    def goal_of_x0(x0):
        xz, _ = space.root(x0)
        # put the predicted path through the obstacle so the cost is active
        return goal(xz + torch.tensor([0.0, 1.2]))

    predict = lambda x: traj.predict_x0(x, t, None, None)  # noqa: E731
    x0, cost, grad = dense_goal_gradient(predict, x_t, goal_of_x0, dense=True)
    assert (cost > 0).all()
    assert grad.shape == x_t.shape and torch.isfinite(grad).all()
    assert grad.abs().sum() > 0
    # through the denoiser the heading / height channels (not in G) also get a signal
    assert grad[:, 0].abs().sum() > 0 and grad[:, 3].abs().sum() > 0
    # without dense propagation: gradient w.r.t. x0 only, zero on channels G does not read
    _, _, grad0 = dense_goal_gradient(predict, x_t, goal_of_x0, dense=False)
    assert grad0[:, 0].abs().sum() == 0 and grad0[:, 3].abs().sum() == 0
    assert grad0[:, 1:3].abs().sum() > 0


def test_dense_propagation_spreads_sparse_keyframe_signal(traj):
    space = ModelSpace(traj)
    x_t = torch.randn(1, 4, T, generator=torch.Generator().manual_seed(1))
    t = torch.full((1,), 500, dtype=torch.long)
    kf = KeyframeGoal([20], [[1.0, 2.0]])
    goal_of_x0 = lambda x0: kf(space.root(x0)[0])  # noqa: E731
    predict = lambda x: traj.predict_x0(x, t, None, None)  # noqa: E731
    _, _, dense = dense_goal_gradient(predict, x_t, goal_of_x0, dense=True)
    _, _, sparse = dense_goal_gradient(predict, x_t, goal_of_x0, dense=False)
    other = [f for f in range(T) if f != 20]
    assert sparse[..., other].abs().max() == 0
    assert (dense[:, 1:3][..., other].abs().sum(1) > 0).sum() > T // 2


def test_classifier_guidance_eq2_and_clipping():
    mu = torch.zeros(2, 4, 8)
    grad = torch.ones(2, 4, 8)
    out = classifier_guidance(mu, grad, torch.tensor(0.01), scale=10.0)
    assert torch.allclose(out, torch.full_like(mu, -0.1))
    clipped = classifier_guidance(mu, grad, torch.tensor(1.0), scale=100.0, max_step=0.5)
    assert torch.allclose(clipped, torch.full_like(mu, -0.5))


def test_keyframe_imputation_places_keyframes_exactly_in_x0(traj, motion):
    for model in (traj, motion):
        space = ModelSpace(model)
        B = 2
        x0 = torch.randn(B, space.C, T, generator=torch.Generator().manual_seed(2))
        xz = torch.zeros(B, T, 2)
        mask = torch.zeros(B, T, dtype=torch.bool)
        targets = {5: (0.3, 0.7), 17: (-1.0, 2.5), T - 1: (0.5, 4.0)}
        for f, p in targets.items():
            xz[:, f] = torch.tensor(p)
            mask[:, f] = True
        y, m = space.imputation_values(Imputation(xz, mask), T, "cpu", torch.float32)
        if space.projection is None:
            out = impute_x0(x0, y, m)  # Eq. 5
        else:
            out = impute_x0_projected(x0, y, m, space.projection)  # Eq. 6
        got, _ = space.root(out)
        for f, p in targets.items():
            assert torch.allclose(got[:, f], torch.tensor(p).expand(B, 2), atol=1e-4)
        before, _ = space.root(x0)
        keep = [f for f in range(T) if f not in targets]
        assert torch.allclose(got[:, keep], before[:, keep], atol=1e-4)


def test_projected_imputation_eq6_keeps_other_dims_in_unprojected_space(motion):
    space = ModelSpace(motion)
    A = space.projection
    x0p = torch.randn(2, 263, T, generator=torch.Generator().manual_seed(3))
    xz = torch.randn(2, T, 2)
    y, m = space.imputation_values(Imputation(xz, torch.ones(2, T, dtype=torch.bool)), T, "cpu", torch.float32)
    out = impute_x0_projected(x0p, y, m, A)
    u_in, u_out = A.unproject(x0p, channel_dim=1), A.unproject(out, channel_dim=1)
    assert torch.allclose(u_out[:, 3:], u_in[:, 3:], atol=1e-3)
    assert torch.allclose(u_out[:, 0], u_in[:, 0], atol=1e-3)  # heading not imputed here
    assert torch.allclose(u_out[:, 1:3], y[:, 1:3], atol=1e-3)
    # and in projected space everything changed (the emphasis spreads the trajectory change)
    assert ((out - x0p).abs().mean(1) > 1e-3).all()


def test_masked_guidance_eq8_and_eq9_10(motion):
    A = ModelSpace(motion).projection
    grad = torch.randn(1, 263, T)
    mask = torch.zeros(1, 263, T, dtype=torch.bool)
    mask[:, 1:3] = True
    mu = torch.zeros(1, 263, T)
    out = masked_guidance_projected(mu, grad, mask, A, torch.tensor(0.1), scale=1.0)
    shift_u = A.unproject(out - mu, channel_dim=1)
    assert shift_u[:, 1:3].abs().max() < 1e-4  # no guidance where imputed (Eq. 10: (1-M))
    expect = -0.1 * A.unproject(grad, channel_dim=1)  # Eq. 9
    assert torch.allclose(shift_u[:, 3:], expect[:, 3:], atol=1e-3)
    # without a mask Eq. 9-10 reduce to Eq. 2 in projected space
    none = torch.zeros_like(mask)
    out2 = masked_guidance_projected(mu, grad, none, A, torch.tensor(0.1), scale=1.0)
    assert torch.allclose(out2, classifier_guidance(mu, grad, torch.tensor(0.1), 1.0), atol=1e-4)
    out3 = masked_guidance(mu, grad, mask, torch.tensor(0.1), 1.0)  # Eq. 8
    assert out3[:, 1:3].abs().max() == 0 and torch.allclose(out3[:, 3:], -0.1 * grad[:, 3:])


def test_impute_sample_eq3_noises_to_previous_level(traj):
    chain = traj.schedule.respace(10)
    y = torch.full((4000, 1, 1), 2.0)
    mask = torch.ones_like(y, dtype=torch.bool)
    x = torch.zeros_like(y)
    i = 5
    out = impute_sample(x, y, mask, chain, i, torch.Generator().manual_seed(0))
    ab = float(chain.alphas_cumprod[i - 1])
    assert out.mean().item() == pytest.approx(2.0 * ab ** 0.5, abs=0.05)
    assert out.std().item() == pytest.approx((1 - ab) ** 0.5, abs=0.05)
    assert torch.equal(impute_sample(x, y, mask, chain, 0), y)  # exact after the last step
    m2 = torch.zeros_like(mask)
    assert torch.equal(impute_sample(x, y, m2, chain, i), x)


def _run(space, chain, shape, seed, **kw):
    """guided_sample from x_T ~ N(0, I) drawn with the seed's generator (which then draws the steps)."""
    g = torch.Generator().manual_seed(seed)
    return guided_sample(Denoiser(space, None, cfg=None), torch.randn(shape, generator=g), chain, generator=g, **kw)


class RecordingImputer(SampleImputer):
    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.seen = []

    def targets(self, t, like):
        self.seen.append(t)
        return super().targets(t, like)


@pytest.mark.parametrize("steps", [10, 4])
def test_respaced_stage1_loop_hits_keyframes_and_guidance_helps(traj, steps):
    space = ModelSpace(traj)
    chain = traj.schedule.respace(steps)
    B = 3
    frames_, pts = [10, T - 1], torch.tensor([[0.5, 1.0], [1.0, 2.5]])
    kf = KeyframeGoal(frames_, pts)
    goal = lambda xz, h: kf(xz)  # noqa: E731
    xz = torch.zeros(B, T, 2)
    mask = torch.zeros(B, T, dtype=torch.bool)
    xz[:, frames_] = pts
    mask[:, frames_] = True
    imputer = RecordingImputer(space, Imputation(xz, mask), min_t=0)
    gs = GuidanceSettings(scale=100.0, max_step=1.0)
    out = _run(space, chain, (B, 4, T), 0, goal=goal, guidance=gs, imputer=imputer)
    got, _ = space.root(out)
    assert torch.allclose(got[:, frames_], pts.expand(B, 2, 2), atol=1e-3)  # Eq. 3 at the last step
    seen = imputer.seen
    assert seen == sorted(seen, reverse=True) and len(seen) == steps  # original t, descending
    # guidance alone (no imputation) lowers the keyframe cost vs. unguided sampling, same seed
    # (random weights saturate the x0 clamp; an analytic denoiser shows the behaviour)
    space = ModelSpace(GaussianDenoiser(traj))
    plain = _run(space, chain, (B, 4, T), 0)
    guided = _run(space, chain, (B, 4, T), 0, goal=goal, guidance=gs)
    assert kf(space.root(guided)[0]).mean() < kf(space.root(plain)[0]).mean()


def test_keyframes_below_min_t_and_the_line_above_tau(traj):
    """The imputer's schedule: the line while t >= tau, then the keyframes while t >= min_t."""
    space = ModelSpace(traj)
    B = 1
    kf = Imputation(torch.ones(B, T, 2), torch.zeros(B, T, dtype=torch.bool).index_fill_(1, torch.tensor([5]), True))
    line = Imputation(torch.zeros(B, T, 2), torch.ones(B, T, dtype=torch.bool))
    imp = SampleImputer(space, kf, line, tau=100, min_t=20)
    like = torch.zeros(B, 4, T)
    assert imp.targets(100, like)[1][:, 1].all()          # the whole line
    assert imp.targets(99, like)[1][:, 1].sum() == 1      # the keyframe only
    assert imp.targets(19, like) is None
    assert Imputer().targets(500, like) is None


def test_stage2_loop_imputes_trajectory_under_projection(motion):
    space = ModelSpace(motion)
    chain = motion.schedule.respace(5)
    B = 2
    z = torch.cumsum(torch.full((B, T, 2), 0.05), 1)
    imputer = X0Imputer(space, Imputation(z, torch.ones(B, T, dtype=torch.bool)))
    out = _run(space, chain, (B, 263, T), 0, imputer=imputer)
    got, _ = space.root(out)
    assert torch.allclose(got, z, atol=1e-3)  # x_0 = x~_0 at the last step (posterior coef1 = 1)


def test_reproducible_with_seed_and_callback_sees_every_step(traj):
    space = ModelSpace(traj)
    chain = traj.schedule.respace(5)
    calls = []
    run = lambda s: _run(space, chain, (2, 4, T), s, callback=lambda k, n: calls.append((k, n)))  # noqa: E731
    assert torch.equal(run(3), run(3)) and not torch.equal(run(3), run(4))
    assert calls[:6] == [(k, 5) for k in range(6)]  # before each step and after the last


def test_projection_cannot_be_switched_off_for_projected_model(motion):
    with pytest.raises(ValueError, match="projection"):
        ModelSpace(motion, use_projection=False)
    assert ModelSpace(tiny_motion_model(projection=False), use_projection=False).projection is None


# ---- X0Averaging: the x0 of the low-noise steps as the mean over fresh noisings of the last x0
class RowsDenoiser(Denoiser):
    """Records the (original t, rows) of every forward."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.calls = []

    def __call__(self, x_t, t):
        self.calls.append((int(t[0]), x_t.shape[0]))
        return super().__call__(x_t, t)


def test_one_copy_or_no_step_below_t_is_the_plain_sampler(traj):
    space = ModelSpace(traj)
    chain = traj.schedule.respace(8)
    plain = _run(space, chain, (2, 4, T), 3)
    assert torch.equal(_run(space, chain, (2, 4, T), 3, averaging=X0Averaging(copies=1)), plain)
    assert torch.equal(_run(space, chain, (2, 4, T), 3, averaging=X0Averaging(copies=3, below_t=0)), plain)
    assert not torch.equal(_run(space, chain, (2, 4, T), 3, averaging=X0Averaging(copies=2)), plain)


def test_averaging_runs_one_batch_of_copies_at_each_step_below_t_after_the_first(traj):
    space = ModelSpace(traj)
    chain = traj.schedule.respace(8)  # original t 999, 856, 714, 571, 428, 285, 143, 0
    den = RowsDenoiser(space, None, cfg=None)
    g = torch.Generator().manual_seed(0)
    guided_sample(den, torch.randn(2, 4, T, generator=g), chain, generator=g, averaging=X0Averaging(copies=3, below_t=450))
    assert den.calls == [(999, 2), (856, 2), (714, 2), (571, 2), (428, 6), (285, 6), (143, 6), (0, 6)]
    den.calls.clear()  # the first step has no previous x0: never averaged
    guided_sample(den, torch.randn(2, 4, T, generator=g), chain, generator=g, averaging=X0Averaging(copies=2, below_t=1000))
    assert den.calls[0] == (999, 2) and all(rows == 4 for _, rows in den.calls[1:])
    den.calls.clear()  # min_t: the steps below it are not averaged (the planner's stage 2 leaves out t = 0)
    guided_sample(den, torch.randn(2, 4, T, generator=g), chain, generator=g,
                  averaging=X0Averaging(copies=2, below_t=450, min_t=1))
    assert den.calls[-4:] == [(428, 4), (285, 4), (143, 4), (0, 2)]


class InputsDenoiser(Denoiser):
    """Records the input of every forward."""

    def __init__(self, *a, **kw):
        super().__init__(*a, **kw)
        self.inputs = []

    def __call__(self, x_t, t):
        self.inputs.append((int(t[0]), x_t.detach().clone()))
        return super().__call__(x_t, t)


def test_the_copies_carry_the_values_imputed_into_the_sample(traj):
    """Stage 1 imputes its keyframes into the sample down to t = min_t; at the steps below, the
    copies start from the last x0 with those values in it, as the sample x_t has them."""
    space = ModelSpace(traj)
    chain = traj.schedule.respace(8)  # original t 999, 856, 714, 571, 428, 285, 143, 0
    mask = torch.zeros(2, T, dtype=torch.bool)
    mask[:, [0, 9, 20]] = True
    xz = torch.full((2, T, 2), 1.5)
    imputer = SampleImputer(space, Imputation(xz, mask), min_t=100)  # the step at t = 0 imputes nothing
    y, m = space.imputation_values(imputer.target, T, "cpu", torch.float32)
    den = InputsDenoiser(space, None, cfg=None)
    g = torch.Generator().manual_seed(0)
    guided_sample(den, torch.randn(2, 4, T, generator=g), chain, imputer=imputer, generator=g,
                  averaging=X0Averaging(copies=2, below_t=1000))
    t_last, rows = den.inputs[-1]
    assert t_last == 0 and rows.shape[0] == 4
    sample, copy = space.unproject(rows[:2]), space.unproject(rows[2:])
    assert torch.allclose(sample[m], y[m], atol=0.05)  # after t = 143, impute_sample put in y noised to t = 0
    assert torch.allclose(copy[m], y[m], atol=0.05)  # the copy: the last x0 with y in it, barely noised


def test_averaged_x0_is_the_mean_over_x_t_and_fresh_noisings_of_the_last_x0(motion):
    """Eq.: (f(x_t) + sum_k f(sqrt(abar) x0_prev + sqrt(1 - abar) eps_k)) / K; text and trajectory
    conditions are tiled to the copies."""
    space = ModelSpace(motion)
    chain = motion.schedule.respace(8)
    i, B, K = 2, 2, 3
    t = torch.full((B,), int(chain.timestep_map[i]))
    emb = torch.randn(B, motion.net.cfg.text_dim, generator=torch.Generator().manual_seed(1))
    den = Denoiser(space, emb, cfg=2.5)
    g = torch.Generator().manual_seed(2)
    x_t, x0_prev = torch.randn(B, space.C, T, generator=g), torch.randn(B, space.C, T, generator=g)
    got = averaged_x0(den, x_t, t, x0_prev, K, chain, i, torch.Generator().manual_seed(5))
    eps = torch.randn(((K - 1) * B, space.C, T), generator=torch.Generator().manual_seed(5))
    ab = float(chain.alphas_cumprod[i])
    with torch.no_grad():
        parts = [den(x_t, t)] + [den(ab ** 0.5 * x0_prev + (1 - ab) ** 0.5 * eps[k * B:(k + 1) * B], t) for k in range(K - 1)]
    assert torch.allclose(got, torch.stack(parts).mean(0), atol=1e-5)
    assert torch.equal(averaged_x0(den, x_t, t, x0_prev, 1, chain, i), den(x_t, t))


def test_two_copies_halve_the_noise_a_linear_denoiser_carries_into_x0(traj):
    """The analytic denoiser passes part of x_t's noise into x0; averaging with one fresh noising of
    the true x0 halves that part's variance (independent noise), and keeps its mean."""
    space = ModelSpace(GaussianDenoiser(traj))
    chain = traj.schedule.respace(8)
    i, n = 3, 2000
    t = torch.full((n,), int(chain.timestep_map[i]))
    ab = float(chain.alphas_cumprod[i])
    g = torch.Generator().manual_seed(0)
    x0 = torch.sin(torch.linspace(0, 6, T)).expand(n, 4, T).contiguous()
    x_t = ab ** 0.5 * x0 + (1 - ab) ** 0.5 * torch.randn(x0.shape, generator=g)
    den = Denoiser(space, None, cfg=None)
    one, two = den(x_t, t), averaged_x0(den, x_t, t, x0, 2, chain, i, g)
    ratio = (two.var(0).mean() / one.var(0).mean()).item()
    assert ratio == pytest.approx(0.5, abs=0.05)
    assert torch.allclose(two.mean(0), one.mean(0), atol=0.05)


@pytest.mark.parametrize("bad", [{"copies": 0}, {"copies": True}, {"copies": 1.5}, {"below_t": -1}, {"min_t": -1}])
def test_x0_averaging_rejects_bad_settings(bad):
    with pytest.raises(ValueError, match="x0_average"):
        X0Averaging(**bad)


def test_classifier_free_guidance_only_at_and_above_cfg_min_t(traj):
    """Below ``cfg_min_t`` the denoiser gives the conditional prediction alone, at and above it
    the guided one."""
    space = ModelSpace(traj)
    emb = torch.randn(2, traj.config.unet.text_dim, generator=torch.Generator().manual_seed(1))
    x = torch.randn(2, 4, T, generator=torch.Generator().manual_seed(2))
    gated, always = Denoiser(space, emb, 2.5, cfg_min_t=600), Denoiser(space, emb, 2.5)
    with torch.no_grad():
        for t in (599, 0):
            tb = torch.full((2,), t)
            cond = traj.predict_x0(x, tb, emb, None)
            assert torch.allclose(gated(x, tb), cond, atol=1e-6)
            assert not torch.allclose(always(x, tb), cond, atol=1e-4)
        for t in (600, 999):
            tb = torch.full((2,), t)
            assert torch.equal(gated(x, tb), always(x, tb))


def test_masked_guidance_scales_and_clips_only_the_free_entries():
    mu = torch.zeros(1, 2, 4)
    grad = torch.ones(1, 2, 4)
    mask = torch.zeros(1, 2, 4, dtype=torch.bool)
    mask[:, 0] = True
    out = masked_guidance(mu, grad, mask, 0.5, 3.0)  # shift s * Sigma * grad = 1.5 where free
    assert out[:, 0].abs().max() == 0 and torch.allclose(out[:, 1], torch.full((1, 4), -1.5))
    clipped = masked_guidance(mu, grad, mask, 0.5, 3.0, max_step=0.3)  # RMS 1.5 / sqrt(2) -> 0.3
    assert clipped[:, 0].abs().max() == 0
    assert torch.allclose(clipped[:, 1], torch.full((1, 4), -0.3 * 2 ** 0.5))


def imputation_targets(space, T=8):
    B = 2
    mask = torch.zeros(B, T, dtype=torch.bool)
    mask[:, :3] = True
    imp = Imputation(torch.randn(B, T, 2, generator=torch.Generator().manual_seed(0)), mask)
    return space.imputation_values(imp, T, torch.device("cpu"), torch.float32)


@pytest.mark.parametrize("model", ["trajectory", "motion"])
def test_x0_imputer_guides_only_where_nothing_is_imputed(model):
    m = tiny_trajectory_model() if model == "trajectory" else tiny_motion_model()
    space = ModelSpace(m)
    T = 8
    g = torch.Generator().manual_seed(1)
    mu, grad = torch.randn(2, space.C, T, generator=g), torch.randn(2, space.C, T, generator=g)
    guidance = GuidanceSettings(scale=3.0, max_step=None)
    imputer = X0Imputer(space)
    free = imputer.guide(mu, grad, 0.5, guidance, None)
    assert torch.allclose(free, classifier_guidance(mu, grad, 0.5, 3.0))
    targets = imputation_targets(space, T)
    _, mask = targets
    out = imputer.guide(mu, grad, 0.5, guidance, targets)
    if space.projection is None:
        assert torch.allclose(out, masked_guidance(mu, grad, mask, 0.5, 3.0))
        assert torch.equal(out[mask], mu[mask])  # imputed entries: no guidance
        assert torch.allclose(out[~mask], (mu - 1.5 * grad)[~mask])
    else:
        want = masked_guidance_projected(mu, grad, mask, space.projection, 0.5, 3.0)
        assert torch.allclose(out, want)
        shift = space.projection.unproject(out - mu, channel_dim=1)
        assert shift[mask].abs().max() < 1e-4 and shift[~mask].abs().max() > 1e-2
    clipped = imputer.guide(mu, grad, 0.5, GuidanceSettings(scale=3.0, max_step=0.05), targets)
    rms = (clipped - mu).flatten(1).pow(2).mean(1).sqrt()
    assert torch.all(rms <= 0.05 * 1.001) and not torch.allclose(clipped, out)


@pytest.mark.parametrize("i", [1, 3])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_impute_sample_draws_its_noise_from_the_generator(i, dtype):
    """Eq. 3's y_{t-1}: q_sample(y, i - 1) with noise from the given generator in y's dtype (also
    at i = 1, the level of the last step's output, which is not y itself)."""
    from gmd_ros.diffusion.sampling import impute_sample

    chain = tiny_trajectory_model().schedule.respace(4)
    y = torch.full((2, 4, 6), 1.5, dtype=dtype)
    mask = torch.ones_like(y, dtype=torch.bool)
    out = impute_sample(torch.zeros_like(y), y, mask, chain, i, torch.Generator().manual_seed(3))
    noise = torch.randn(y.shape, generator=torch.Generator().manual_seed(3), dtype=dtype)
    assert out.dtype == dtype
    assert torch.equal(out, chain.q_sample(y, i - 1, noise=noise))
    assert not torch.equal(out, y)


def test_impute_sample_and_x0_under_a_projection_work_in_unprojected_space():
    from gmd_ros.diffusion.sampling import SampleImputer, impute_sample, impute_x0_projected

    space = ModelSpace(tiny_motion_model())
    proj = space.projection
    T = 8
    g = torch.Generator().manual_seed(2)
    x = torch.randn(2, space.C, T, generator=g)
    y, mask = imputation_targets(space, T)
    chain = tiny_motion_model().schedule.respace(4)
    out = proj.unproject(impute_sample(x, y, mask, chain, 0, None, proj), channel_dim=1)
    assert torch.allclose(out[mask], y[mask], atol=1e-4)
    assert torch.allclose(out[~mask], proj.unproject(x, channel_dim=1)[~mask], rtol=1e-3, atol=1e-3)
    via = SampleImputer(space).impute_sample(x, (y, mask), chain, 0, None)
    assert torch.allclose(via, impute_sample(x, y, mask, chain, 0, None, proj))
    a = SampleImputer(space).impute_sample(x, (y, mask), chain, 2, torch.Generator().manual_seed(5))
    b = impute_sample(x, y, mask, chain, 2, torch.Generator().manual_seed(5), proj)
    assert torch.equal(a, b)  # the imputer passes its generator on
    # without a projection, Eq. 5 itself
    assert torch.equal(impute_x0_projected(x, y, mask, None), torch.where(mask, y, x))


def test_normalize_gradient_only_shrinks():
    from gmd_ros.diffusion.sampling import normalize_gradient

    shift = torch.full((2, 3, 4), 0.01)
    assert torch.equal(normalize_gradient(shift, 1.0), shift)  # below max_step: untouched
    assert torch.allclose(normalize_gradient(shift * 100, 0.5), torch.full((2, 3, 4), 0.5))
    assert torch.equal(normalize_gradient(shift, None), shift)


def test_dense_goal_gradient_is_dense_by_default():
    from gmd_ros.diffusion.sampling import dense_goal_gradient

    w = torch.randn(3, 3, generator=torch.Generator().manual_seed(0))

    def predict(x):
        return torch.einsum("ij,bjt->bit", w, x)

    def goal(x0):
        return (x0[:, 0] ** 2).sum(-1)

    x = torch.randn(2, 3, 5, generator=torch.Generator().manual_seed(1))
    default = dense_goal_gradient(predict, x, goal)[2]
    assert torch.allclose(default, dense_goal_gradient(predict, x, goal, dense=True)[2])
    assert not torch.allclose(default, dense_goal_gradient(predict, x, goal, dense=False)[2])
