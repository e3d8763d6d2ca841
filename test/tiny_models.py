"""The tiny test models live in :mod:`gmd_ros.models.tiny`; this name keeps the tests' imports short.
:func:`record_stage2` records what a planner's stage 2 hands its motion model."""
from gmd_ros.models.tiny import (TEXT_DIM, TEXT_ENCODER, GaussianDenoiser, stats,  # noqa: F401
                                 tiny_motion_model, tiny_trajectory_model)


def record_stage2(planner, motion):
    """Hook ``planner``'s stage 2 and ``motion``'s network: returns ``(seen, paths)``, filled as the
    planner plans: the trajectory condition of every forward (None: none) and stage 1's
    :class:`~gmd_ros.planning.stages.Trajectory` of every stage-2 run."""
    seen, paths = [], []
    forward = motion.net.forward
    motion.net.forward = lambda x, t, e=None, m=None, traj_cond=None: (seen.append(traj_cond), forward(x, t, e, m, traj_cond))[1]
    run = planner.motion_stage.run
    planner.motion_stage.run = lambda problem, trajectory, *a, **k: (paths.append(trajectory), run(problem, trajectory, *a, **k))[1]
    return seen, paths
