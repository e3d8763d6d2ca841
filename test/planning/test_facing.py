"""Stage 2's facing (gmd_ros.planning.facing): the heading along the path in the model's facing mode."""
import math

import numpy as np
import pytest
import torch

from gmd_ros.diffusion.sampling import Denoiser, Imputation, ModelSpace, guided_sample
from gmd_ros.motion.representation import heading_to_yaw, yaw_to_heading
from gmd_ros.planning.facing import (MAX_TURN_RATE, FacingImputer, FacingSettings, facing_heading, limit_turn_rate,
                                    travel_direction, walking_frames)
from tiny_models import tiny_motion_model

T = 60


def _walk(yaw_deg=0.0, speed=1.2, T=T):
    """(1, T, 2) canonical path walking straight at local yaw ``yaw_deg`` (0 = +z, 90 = +x)."""
    a = math.radians(yaw_deg)
    step = np.array([math.sin(a), math.cos(a)]) * speed / 20
    return (np.arange(T)[:, None] * step)[None]


def _wrap_deg(a):
    return (np.degrees(a) + 180.0) % 360.0 - 180.0


def test_travel_direction_and_walking_frames():
    yaw, speed = travel_direction(_walk(90.0, 1.2))
    assert np.allclose(_wrap_deg(yaw[0, 5:-5]), 90.0, atol=1e-6) and np.allclose(speed[0, 10:-10], 1.2, atol=1e-6)
    fast = np.zeros((1, 40))
    fast[0, 2:10], fast[0, 15:40] = 1.0, 1.0                    # a burst of 8 frames, a walk of 25
    w = walking_frames(fast, 0.5, 20)
    assert not w[0, :15].any() and w[0, 15:].all()


@pytest.mark.parametrize("mode", [0.0, 90.0, -90.0, 180.0])
def test_facing_follows_the_travel_in_the_models_mode(mode):
    path = _walk(30.0)
    rng = np.random.default_rng(0)
    model_yaw = np.radians(30.0 + mode + rng.normal(0.0, 20.0, T))  # the model's facing, noisy, off by its mode
    model_r = yaw_to_heading(np.unwrap(model_yaw))[None] + math.pi  # any branch of r
    r, mask, modes = facing_heading(model_r, path, FacingSettings())
    assert modes[0] == pytest.approx(mode) or abs(modes[0]) == abs(mode) == 180.0
    assert mask[0, 5:-5].all()
    inner = np.zeros(T, bool)
    inner[10:-10] = True  # the ends turn from the model's own noisy heading at the turn-rate limit
    got = np.asarray(heading_to_yaw(r[0, inner]))
    assert np.allclose(_wrap_deg(got - math.radians(30.0 + mode)), 0.0, atol=1e-6)
    assert np.abs(r[0, mask[0]] - model_r[0, mask[0]]).max() < math.pi / 2  # the model's branch of r


def test_no_facing_where_the_model_keeps_no_mode_or_the_body_only_drifts():
    rng = np.random.default_rng(1)
    scattered = yaw_to_heading(rng.uniform(-math.pi, math.pi, T))[None]
    _, mask, modes = facing_heading(scattered, _walk(0.0), FacingSettings())
    assert not mask.any() and np.isnan(modes[0])                # half forwards, half anything
    drift = _walk(0.0, 0.3)                                     # 0.3 m/s: standing and drifting
    _, mask, _ = facing_heading(np.zeros((1, T)), drift, FacingSettings())
    assert not mask.any()


def test_facing_imputer_imputes_the_facing_from_its_decision_step():
    m = tiny_motion_model()
    space = ModelSpace(m)
    chain = m.schedule.respace(6)
    path = torch.as_tensor(_walk(0.0), dtype=torch.float32).expand(2, T, 2).clone()
    hmask = torch.zeros(2, T, dtype=torch.bool)
    hmask[:, 0] = True                                          # the start heading, as stage 2 sets it
    target = Imputation(path, torch.ones(2, T, dtype=torch.bool), torch.zeros(2, T), hmask)
    imp = FacingImputer(space, target, FacingSettings(decide_t=700, min_agreement=0.0))
    x = guided_sample(Denoiser(space, None, None), torch.randn(2, space.C, T, generator=torch.Generator().manual_seed(0)),
                      chain, imputer=imp, generator=torch.Generator().manual_seed(1))
    assert imp.facing is not None and not np.isnan(imp.modes).any()
    xz, r = space.root(x)
    assert torch.allclose(xz, path, atol=1e-3)
    yaw = np.asarray(heading_to_yaw(r.detach().double().numpy()))
    assert imp.facing.heading_mask.all()                         # a heading at every frame
    walk = imp.walking.copy()
    walk[:, :10] = walk[:, -10:] = False                        # the ends turn from the start heading
    for b in range(2):
        assert np.allclose(_wrap_deg(yaw[b, walk[b]] - math.radians(imp.modes[b])), 0.0, atol=0.05)
    assert np.abs(r[:, 0].detach().numpy()).max() < 1e-3         # the start keeps its heading


def test_facing_settings_are_checked():
    for bad in ({"decide_t": -1}, {"min_speed": float("nan")}, {"min_agreement": 1.5}):
        with pytest.raises(ValueError, match="facing"):
            FacingSettings(**bad)


def test_turn_rate_limit_spreads_a_heading_step_and_meets_its_pins():
    yaw = np.zeros((1, T))
    yaw[0, 40:] = math.radians(170.0)                           # a 170 degree step while walking
    step = MAX_TURN_RATE / 20
    out = limit_turn_rate(yaw, {0: np.zeros(1), T - 1: np.array([math.radians(-150.0)])}, step)
    assert np.abs(np.diff(out[0])).max() <= step + 1e-9
    assert out[0, 0] == 0.0
    assert _wrap_deg(out[0, -1] - math.radians(-150.0)) == pytest.approx(0.0, abs=1e-9)  # -150 = +210: reached
    # pins too close for the limit: the earlier one holds, the later one is missed, still at the limit
    out = limit_turn_rate(np.zeros((1, 10)), {0: np.zeros(1), 9: np.array([3.0])}, step)
    assert out[0, 0] == 0.0 and np.abs(np.diff(out[0])).max() <= step + 1e-9 and out[0, -1] < 3.0


def test_the_facing_turns_into_a_goal_heading_at_a_human_rate():
    """A walk whose goal heading is 150 degrees from its travel: the imputed heading turns over
    several frames, never faster than the limit, and ends at the goal heading (no end spin)."""
    m = tiny_motion_model()
    space = ModelSpace(m)
    path = torch.as_tensor(_walk(0.0), dtype=torch.float32)
    target = Imputation(path, torch.ones(1, T, dtype=torch.bool), torch.zeros(1, T), torch.zeros(1, T, dtype=torch.bool))
    goal = math.radians(150.0)
    imp = FacingImputer(space, target, FacingSettings(decide_t=999, min_agreement=0.0), pins={0: 0.0, T - 1: goal})
    x0 = torch.zeros(1, space.C, T)
    imp.impute_x0(x0, imp.targets(999, x0))
    yaw = np.unwrap(np.asarray(heading_to_yaw(imp.facing.heading[0].double().numpy())))
    assert np.abs(np.diff(yaw)).max() * 20 <= MAX_TURN_RATE + 1e-4
    assert _wrap_deg(yaw[-1] - goal) == pytest.approx(0.0, abs=0.01) and abs(_wrap_deg(yaw[0])) < 0.01
    turning = np.flatnonzero(np.abs(np.diff(yaw)) > 1e-3)
    assert len(turning) >= int(goal / (MAX_TURN_RATE / 20)) - 1  # the turn takes the time the limit needs
