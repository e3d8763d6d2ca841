"""The trajectory condition (gmd_ros.models.trajectory_condition): the ground path as clean input
channels of the motion model, and the toes' stances as two more."""
import pytest
import torch
from tiny_models import tiny_motion_model

from gmd_ros.models.trajectory_condition import COND_CHANNELS, CONTACT_CHANNELS, trajectory_condition
from gmd_ros.types import FPS


def test_channels_are_mask_normalised_position_and_velocity():
    m = tiny_motion_model(trajectory_condition=True)
    T = 24
    z = torch.arange(T, dtype=torch.float32) * (1.5 / FPS)  # 1.5 m/s along +z
    xz = torch.stack([torch.full((T,), 0.3), z], -1)[None].repeat(2, 1, 1)
    mask = torch.ones(2, T, dtype=torch.bool)
    mask[1, 16:] = False  # the second sample is given its first 16 frames
    c = trajectory_condition(m, xz, mask)
    assert c.shape == (2, COND_CHANNELS, T)
    assert torch.equal(c[0, 0], torch.ones(T))
    assert torch.allclose(c[0, 1], (0.3 - m.mean[1]) / m.std[1]) and torch.allclose(c[0, 2], (z - m.mean[2]) / m.std[2])
    assert torch.allclose(c[0, 3], torch.zeros(T), atol=1e-5)
    assert torch.allclose(c[0, 4], torch.full((T,), 1.5), atol=1e-4)  # the ends too (one-sided)
    assert torch.allclose(c[1, 4, :16], torch.full((16,), 1.5), atol=1e-4)  # the last given frame keeps its speed
    assert torch.equal(c[1, :, 16:], torch.zeros(COND_CHANNELS, T - 16))
    with pytest.raises(ValueError, match="xz must be"):
        trajectory_condition(m, xz[..., :1], mask)


# ---- the contact condition: the toes' stance frames as two more channels
def test_contact_channels_carry_the_stances_where_the_path_is_given():
    m = tiny_motion_model(trajectory_condition=True, contact_condition=True)
    T = 24
    xz = torch.stack([torch.zeros(2, T), torch.arange(T).float().expand(2, T) * 0.05], -1)
    mask = torch.ones(2, T, dtype=torch.bool)
    mask[1, 16:] = False
    st = torch.zeros(2, T, 2, dtype=torch.bool)
    st[:, :8, 0] = True
    c = trajectory_condition(m, xz, mask, st)
    assert c.shape == (2, COND_CHANNELS + CONTACT_CHANNELS, T)
    assert torch.equal(c[0, 5, :8], torch.ones(8)) and torch.equal(c[0, 5, 8:], -torch.ones(T - 8))
    assert torch.equal(c[0, 6], -torch.ones(T)) and torch.equal(c[1, 5:, 16:], torch.zeros(2, T - 16))
    assert torch.equal(trajectory_condition(m, xz, mask)[:, 5:], torch.zeros(2, 2, T))  # none given
    with pytest.raises(ValueError, match="contact condition"):
        trajectory_condition(tiny_motion_model(trajectory_condition=True), xz, mask, st)
