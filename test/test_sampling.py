"""GMD guided/imputed reverse steps (Eq. 2, 3, 5-10) with tiny random models."""
import numpy as np
import pytest
import torch

from gmd_ros.diffusion.sampling import (Denoiser, GuidanceSettings, Imputation, Imputer, ModelSpace,
                                        SampleImputer, X0Imputer, classifier_guidance,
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
