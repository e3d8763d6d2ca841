"""Footsteps planned on a ground path (gmd_ros.planning.footsteps) and stage 2 handing them to a
motion model with the contact condition."""
import numpy as np
import torch

from gmd_ros.motion.gait import cadence, duty
from gmd_ros.planner import Planner
from gmd_ros.planning.footsteps import toe_stances
from gmd_ros.planning.settings import PlannerSettings, fixed_steps
from gmd_ros.types import FPS, MotionRequest, Pose2D
from tiny_models import record_stage2, tiny_motion_model, tiny_trajectory_model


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


def test_stage2_gives_a_contact_model_the_footsteps_of_stage1s_path():
    motion = tiny_motion_model(trajectory_condition=True, contact_condition=True)
    p = Planner(tiny_trajectory_model(), motion, PlannerSettings().updated(fixed_steps(3, 3)))
    seen, paths = record_stage2(p, motion)
    assert p.plan(MotionRequest(text="walk", start=Pose2D(), goal=Pose2D(1.5, 0.3, 0.0), duration=2.0, seed=0)).ok
    tr = paths[0]
    want = torch.as_tensor(toe_stances(tr.xz[0].numpy(), tr.heading[0].numpy())).float() * 2 - 1
    T = want.shape[0]
    assert all(torch.equal(c[:, 5:, :T], want.T.expand(c.shape[0], 2, T)) for c in seen)
