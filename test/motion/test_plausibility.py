"""The figures of a plausible body (gmd_ros.motion.plausibility): they see a spin, a jump and a
stretch; the body's offset from the root and the gait figures."""
import math

import numpy as np
import pytest
from harness import stretched_walk

from gmd_ros.motion import plausibility as P


def test_figures_see_a_spin_a_jump_and_a_stretch():
    clean, _ = stretched_walk()
    base = P.figures(clean)
    assert base["bone_length_std"] < 1e-6 and base["peak_yaw_rate"] < 3.0
    spun = np.array(clean)
    c, s = math.cos(math.pi), math.sin(math.pi)  # the last 3 frames turned 180 degrees: a 60 rad/s spin
    rel = spun[-3:] - spun[-3:, :1]
    spun[-3:] = spun[-3:, :1] + np.stack([c * rel[..., 0] + s * rel[..., 2], rel[..., 1], -s * rel[..., 0] + c * rel[..., 2]], -1)
    assert P.figures(spun)["peak_yaw_rate"] > 20.0
    jumped = np.array(clean)
    jumped[30:, 7] += [1.0, 0.0, 0.0]  # an ankle 1 m off from frame 30 on
    assert P.figures(jumped)["fastest_joint"] > 15.0
    stretched = np.array(clean)
    neck = stretched[::2, 15] - stretched[::2, 12]  # the head on a 5 cm longer neck every other frame
    stretched[::2, 15] += 0.05 * neck / np.linalg.norm(neck, axis=-1, keepdims=True)
    assert P.figures(stretched)["bone_length_std"] > 0.02


def test_body_root_offset_and_gait_figures():
    clean, _ = stretched_walk(120)
    yaw = P.body_yaw(clean)
    assert np.abs(P.body_root_offset(clean, yaw)).max() < 1e-9
    assert np.degrees(P.body_root_offset(clean, yaw + 0.5)).min() == pytest.approx(np.degrees(0.5))
    g = P.gait_figures(clean)
    assert g["speed"] > 0.3 and 60 < g["cadence"] < 200 and g["stride"] > 0.3
