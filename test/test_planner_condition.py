"""What Planner.plan's stage 2 hands a motion model built with the trajectory condition: stage 1's
path (none in the single-stage ablation), and with the contact condition its footsteps."""
import torch
from tiny_models import record_stage2, tiny_motion_model, tiny_trajectory_model

from gmd_ros.models.trajectory_condition import trajectory_condition
from gmd_ros.planner import Planner
from gmd_ros.planning.footsteps import toe_stances
from gmd_ros.planning.settings import STAGE2_CFG_MIN_T, STAGE2_X0_AVERAGE, PlannerSettings, fixed_steps
from gmd_ros.types import MotionRequest, Pose2D


def test_stage2_gives_a_contact_model_the_footsteps_of_stage1s_path():
    motion = tiny_motion_model(trajectory_condition=True, contact_condition=True)
    p = Planner(tiny_trajectory_model(), motion, PlannerSettings().updated(fixed_steps(3, 3)))
    seen, paths = record_stage2(p, motion)
    assert p.plan(MotionRequest(text="walk", start=Pose2D(), goal=Pose2D(1.5, 0.3, 0.0), duration=2.0, seed=0)).ok
    tr = paths[0]
    want = torch.as_tensor(toe_stances(tr.xz[0].numpy(), tr.heading[0].numpy())).float() * 2 - 1
    T = want.shape[0]
    assert all(torch.equal(c[:, 5:, :T], want.T.expand(c.shape[0], 2, T)) for c in seen)


def test_stage2_gives_the_model_stage1s_path_and_single_stage_gives_none():
    motion = tiny_motion_model(trajectory_condition=True)
    p = Planner(tiny_trajectory_model(), motion, PlannerSettings().updated(fixed_steps(3, 3)))
    seen, paths = record_stage2(p, motion)
    r = p.plan(MotionRequest(text="walk", start=Pose2D(), goal=Pose2D(1.5, 0.3, 0.0), duration=2.0, seed=0))
    assert r.ok and len(seen) == 3
    want = trajectory_condition(motion, paths[0].xz, torch.ones(paths[0].xz.shape[:2], dtype=torch.bool))
    # the steps at t = 999, 500, 0: both classifier-free halves at t >= STAGE2_CFG_MIN_T, the
    # conditional one alone below; averaged copies after the first step where the averaging applies
    # (below below_t, not at t = 0)
    av = STAGE2_X0_AVERAGE
    rows = [(2 if t >= STAGE2_CFG_MIN_T else 1, av.copies if k and av.applies(t) else 1)
            for k, t in enumerate((999, 500, 0))]
    assert rows == [(2, 1), (1, 2), (1, 1)]
    assert [c.shape[0] for c in seen] == [h * k * want.shape[0] for h, k in rows]
    for c, (h, k) in zip(seen, rows):  # every half and every copy get it: guidance drops the text only
        assert torch.allclose(c[:, :, :want.shape[-1]], torch.cat([want] * (h * k)))
    seen.clear()
    single = Planner(tiny_trajectory_model(), motion,
                     PlannerSettings().updated({**fixed_steps(3, 3), "ablation.two_stage": False}))
    single.plan(MotionRequest(text="walk", start=Pose2D(), duration=2.0, seed=0))
    assert seen and all(c is None for c in seen)
