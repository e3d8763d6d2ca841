# gmd_ros planner defaults (gmd_ros.planner.PlannerSettings; every key optional).
# The ROS node reads these under its `planner:` parameter namespace; the CLI takes --config.
planner:
  # respaced sampling steps per stage (the published 1000 + 1000 take ~110 s on a big GPU)
  steps_stage1: 20          # small epsilon trajectory model: cheap, guided with backprop
  steps_stage2: 10          # large x0 motion model: trajectory is imputed (Eq. 6), fewer steps suffice
  cfg_scale: 2.5            # classifier-free guidance weight (published)
  trajectory_smoothing: 1.5 # Gaussian sigma (frames) on the stage-1 root path, ends kept; 0 = off
  keyframe_snap: true       # timed keyframes/goal made exact by a smooth correction; costs.goal_error_sampled keeps the sampler's miss
  keyframe_snap_sigma: 6.0   # frames over which that correction fades
  # Table 3 ablation switches
  two_stage: true
  emphasis_projection: true
  dense_guidance: true      # Eq. 7: gradient through the denoiser
  p2p_imputation: true      # straight line through the keyframes imputed while t >= tau
  tau: 100                  # original timestep (published)
  # classifier guidance (Eq. 2) with the respaced posterior variance
  guidance_scale_stage1: 100.0
  guidance_scale_stage2: 100.0
  max_guidance_step: 0.1    # per-sample RMS clip of s*Sigma*grad, normalised units (1.0 made 20-step paths jump ~0.5 m/frame)
  guidance_min_t: 20        # no guidance below t = 20 (published)
  impute_min_t: 20          # no keyframe imputation below t = 20 (published)
  impute_start: true
  impute_heading: false     # stage 2 takes the stage-1 heading too (else the motion model picks it)
  # goal weights (Eq. 11-13 + heading)
  keyframe_weight: 1.0
  obstacle_weight: 5.0
  heading_weight: 1.0
  trajectory_weight: 1.0
  safe_distance: 0.1        # c of Eq. 13 (metres beyond the inflated obstacles)
  body_radius: 0.25         # SDF inflation when the planner's caller builds it from a grid
  # candidate validity
  goal_tolerance: 0.5
  collision_margin: 0.0
  # limits
  max_duration: 9.8
  min_frames: 8
  max_candidates: 32
  max_speed: 1.6            # m/s, bare goals (walking pace); farther goals extend the duration, then go in segments
  max_keyframe_speed: 4.0   # m/s, timed keyframes are honoured up to running pace, else retimed
  long_goals: extend
  max_segments: 5
  foot_cleanup: true        # ground the motion, then fix the feet (gmd_ros.motion.cleanup); costs: foot_skating_raw vs foot_skating, foot_support
  foot_cleanup_method: plant  # plant: stance/swing per foot frame (leg IK); lock: pin only detected contacts
  device: cpu
