"""The two stages (gmd_ros.planning.stages) run on their own: stage 2 given a lead-in pose."""
import numpy as np
from harness import stretched_walk
from tiny_models import fast, tiny_motion_model, tiny_trajectory_model

from gmd_ros.motion.body import lead_in_features
from gmd_ros.types import MotionRequest, Pose2D


def test_a_plan_continues_the_whole_body_it_is_given():
    """Stage 2 with a lead-in pose imputes it, every dim, at frame 0 (a segment that continues the
    last one starts in its body, not only at its root)."""
    from gmd_ros.planning.problem import PlanProblem
    from gmd_ros.planning.stages import MotionStage, TrajectoryStage

    clean, _ = stretched_walk(30)
    lead = lead_in_features(clean[-8:])  # the start and 6 frames after it
    s = fast()
    traj, motion = tiny_trajectory_model(), tiny_motion_model()
    req = MotionRequest(text="a person walks", goal=Pose2D(1.0, 0.0, 0.0), duration=2.0, num_candidates=2, seed=5)
    for lead_in in (None, lead):
        prob = PlanProblem.from_request(req, lead_in=lead_in)
        path = TrajectoryStage(traj, s, "cpu").run(prob)
        stage = MotionStage(motion, s, "cpu")
        feats = stage.space.features(stage.run(prob, path)).numpy()
        if lead_in is None:
            assert np.abs(feats[:, :7, 4:] - lead[:, 4:]).max() > 0.1
        else:
            np.testing.assert_allclose(feats[:, :7, 4:], np.broadcast_to(lead[:, 4:], feats[:, :7, 4:].shape), atol=1e-3)
