"""Known answers for small pieces of the core that the mutation run (scripts/mutation.sh) found
untested: the map rectangle's edges, sdf_from_grid's settings, the obstacle goal's frame mask,
masked guidance with its scale and clipping, and the stage-2 imputer's choice of guidance."""
import numpy as np
import pytest
import torch

from gmd_ros.diffusion.sampling import (GuidanceSettings, Imputation, ModelSpace, X0Imputer, classifier_guidance,
                                        masked_guidance, masked_guidance_projected)
from gmd_ros.goals import ObstacleGoal
from gmd_ros.maps import MapSettings, OccupancyGrid, SignedDistanceField, sdf_from_grid
from gmd_ros.types import Pose2D
from tiny_models import tiny_motion_model, tiny_trajectory_model


def grid_4x2(value=0):
    """A 4 m x 2 m grid (8 x 4 cells of 0.5 m) at the origin."""
    return OccupancyGrid.from_array(np.full((4, 8), value, np.int8), 0.5, Pose2D(0.0, 0.0, 0.0))


def test_contains_is_the_half_open_rectangle_of_a_non_square_map():
    sdf = SignedDistanceField.from_grid(grid_4x2(), inflation=0.0)
    pts = [(0.0, 0.0), (3.99, 1.99), (4.0, 1.0), (1.0, 2.0), (-0.01, 1.0), (1.0, -0.01), (3.0, 1.5), (2.5, 3.0)]
    assert sdf.contains(np.array(pts)).tolist() == [True, True, False, False, False, False, True, False]
    assert bool(sdf.contains([0.0, 0.0])) and not bool(sdf.contains([4.5, 0.5]))


def test_sdf_from_grid_applies_every_map_setting():
    a = np.zeros((4, 8), np.int8)
    a[1, 1] = 50   # occupied only under a threshold <= 50
    a[2, 6] = -1   # unknown
    grid = OccupancyGrid.from_array(a, 0.5, Pose2D(0.0, 0.0, 0.0))
    for settings in (MapSettings(), MapSettings(40, "free", 0.1), MapSettings(90, "obstacle", 0.4)):
        got = sdf_from_grid(grid, settings)
        want = SignedDistanceField.from_grid(grid, occupied_threshold=settings.occupied_threshold,
                                             unknown=settings.unknown, inflation=settings.body_radius)
        assert np.array_equal(got.values, want.values)
    assert np.array_equal(sdf_from_grid(grid).values, sdf_from_grid(grid, MapSettings()).values)
    low, high = sdf_from_grid(grid, MapSettings(40, "free", 0.1)), sdf_from_grid(grid, MapSettings(90, "free", 0.1))
    cell = np.array([[0.75, 0.75]])  # the 50 cell
    assert low.query_np(cell)[0] < 0 < high.query_np(cell)[0]
    unknown = np.array([[3.25, 1.25]])
    assert sdf_from_grid(grid, MapSettings(unknown="obstacle")).query_np(unknown)[0] < 0
    assert sdf_from_grid(grid, MapSettings(unknown="free")).query_np(unknown)[0] > 0


def test_obstacle_goal_frame_mask_counts_only_its_frames():
    sdf = SignedDistanceField.from_grid(grid_4x2(), inflation=0.0)  # free: SDF = distance to the edge
    start = Pose2D(2.0, 1.0, 0.0)  # the map's centre: 1 m from the nearest edge
    xz = torch.zeros(2, 5, 2)
    full = ObstacleGoal(sdf, start, safe_distance=1.5)
    per_frame = torch.relu(1.5 - full.sdf_values(xz))  # (2, 5), 0.5 each
    assert full(xz).tolist() == pytest.approx(per_frame.sum(-1).tolist())
    mask = [True, False, False, True, False]
    masked = ObstacleGoal(sdf, start, safe_distance=1.5, frames_mask=mask)
    assert masked(xz).tolist() == pytest.approx((per_frame[:, [0, 3]].sum(-1)).tolist())
    assert masked(xz).dtype == xz.dtype and masked(xz).shape == (2,)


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


def test_heading_goal_without_a_heading_says_so():
    from gmd_ros.goals import HeadingGoal

    with pytest.raises(ValueError, match=r"^HeadingGoal needs the heading \(B, T\)$"):
        HeadingGoal(0.5)(torch.zeros(1, 4, 2))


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


@pytest.mark.parametrize("p,want", [(1.0, 7.0), (2.0, 5.0), (3.0, (27 + 64) ** (1 / 3))])
def test_keyframe_goal_norms(p, want):
    from gmd_ros.goals import KeyframeGoal

    xz = torch.zeros(2, 4, 2)
    g = KeyframeGoal([1, 3], [[3.0, 4.0], [0.0, 0.0]], p=p)
    assert g.per_keyframe(xz)[:, 0].tolist() == pytest.approx([want, want], abs=1e-3)
    assert g(xz).tolist() == pytest.approx([want, want], abs=0.01)  # the second is met (eps^(1/p) left)
    with pytest.raises(ValueError, match=r"^keyframe frame 4 past trajectory length 4$"):
        KeyframeGoal([4], [[0.0, 0.0]], p=p)(xz)
