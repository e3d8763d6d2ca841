"""Footsteps planned on a ground path (gmd_ros.planning.footsteps)."""
import numpy as np

from gmd_ros.motion.gait import cadence, duty
from gmd_ros.planning.footsteps import leading_foot, toe_stances
from gmd_ros.types import FPS


def _swings(col):
    return int(np.sum(col[:-1] & ~col[1:]))  # lift-offs


def test_standing_keeps_both_toes_on_the_floor():
    st = toe_stances(np.zeros((120, 2)), np.zeros(120))
    assert st.shape == (120, 2) and st.all()


def test_the_leading_foot_continues_the_step_of_the_motion_being_continued():
    """A plan that continues a walk steps first with the foot that is off the floor there (its
    swing goes on), or, with both feet down, the one further behind."""
    from gmd_ros.motion import skeleton as sk
    from gmd_ros.motion.body import lead_in_features

    rest = np.asarray(sk.rest_pose(), np.float64)
    rest[:, 1] -= rest[:, 1].min()  # soles on the floor (HumanML3D: y up), facing +z
    v, T = 1.2, 120
    xz = np.stack([np.zeros(T), np.arange(T) * v / FPS], -1)
    for swinging in (10, 11):
        j = np.repeat(rest[None], 2, 0)
        j[:, [7, swinging], 1] += 0.12  # that foot is lifted ...
        j[1, [7, swinging], 2] += 0.1  # ... and moves forward at 2 m/s
        lead = leading_foot(lead_in_features(j)[0])
        assert lead == (0 if swinging == 10 else 1)
        assert not toe_stances(xz, np.zeros(T), lead=lead)[2:6, lead].any()  # it swings from the start
    both = np.repeat(rest[None], 2, 0)
    both[:, 11, 2] -= 0.2  # the right toe is behind
    assert leading_foot(lead_in_features(both)[0]) == 1


def test_a_walk_alternates_its_feet_at_the_gait_laws_cadence_and_duty():
    v, T = 1.2, 120
    xz = np.stack([np.zeros(T), np.arange(T) * v / FPS], -1)  # along +z, the heading r = 0 (facing +z)
    st = toe_stances(xz, np.zeros(T))
    steps = _swings(st[:, 0]) + _swings(st[:, 1])
    assert abs(steps - cadence(v) * T / FPS) <= 2
    assert abs(st.mean() - duty(v)) < 0.08
    assert st.any(1)[10:-10].all()  # walking (duty > 0.5): a toe is always down
    assert not (~st[:, 0] & ~st[:, 1]).any()
