"""Temporal filters (gmd_ros.motion.filters)."""
import torch


def test_temporal_lowpass_keeps_ends_and_lines_and_removes_shake():
    from gmd_ros.motion.filters import temporal_lowpass
    T = 40
    t = torch.arange(T, dtype=torch.float32)
    line = (0.3 * t - 2.0).expand(2, 3, T).clone()
    assert torch.allclose(temporal_lowpass(line, 1.0), line, atol=1e-5)  # a walk at constant speed passes
    shake = line + 0.5 * (-1.0) ** t  # frame-to-frame alternation: a shaking joint
    out = temporal_lowpass(shake, 1.0)
    assert torch.allclose(out[..., [0, -1]], shake[..., [0, -1]])  # start and end frames kept
    inner = (out - line)[..., 3:-3]
    assert inner.abs().max() < 0.05 * 0.5  # the alternation is damped by > 95 %
    assert temporal_lowpass(shake, 0.0) is shake
