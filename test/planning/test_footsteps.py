"""Footsteps planned on a ground path (gmd_ros.planning.footsteps)."""
import numpy as np

from gmd_ros.motion.gait import cadence, duty
from gmd_ros.planning.footsteps import toe_stances
from gmd_ros.types import FPS


def _swings(col):
    return int(np.sum(col[:-1] & ~col[1:]))  # lift-offs


def test_standing_keeps_both_toes_on_the_floor():
    st = toe_stances(np.zeros((120, 2)), np.zeros(120))
    assert st.shape == (120, 2) and st.all()


def test_a_walk_alternates_its_feet_at_the_gait_laws_cadence_and_duty():
    v, T = 1.2, 120
    xz = np.stack([np.zeros(T), np.arange(T) * v / FPS], -1)  # along +z, the heading r = 0 (facing +z)
    st = toe_stances(xz, np.zeros(T))
    steps = _swings(st[:, 0]) + _swings(st[:, 1])
    assert abs(steps - cadence(v) * T / FPS) <= 2
    assert abs(st.mean() - duty(v)) < 0.08
    assert st.any(1)[10:-10].all()  # walking (duty > 0.5): a toe is always down
    assert not (~st[:, 0] & ~st[:, 1]).any()
