# gmd_ros planner settings (gmd_ros.planning.settings.PlannerSettings; every key optional, grouped
# by concern; each key's type and range are checked at load). The CLI takes another file with
# --config; the ROS node reads this file (its `planner_config` parameter), and a few keys are also
# ROS parameters `planner.<group>.<key>` (README, "Parameters").
planner:
  # Stage 1 (Algorithm 1, lines 1-11): the small epsilon trajectory model, guided with backprop.
  stage1:
    steps: 20               # respaced sampling steps (ROS parameter planner.stage1.steps)
    cfg: 2.5                # classifier-free guidance weight (published)
    guidance:               # classifier guidance (Eq. 2) with the respaced posterior variance
      scale: 100.0          # ROS parameter planner.stage1.guidance.scale
      dense: true           # Eq. 7: gradient through the denoiser, for keyframe requests (Table 3 switch)
      min_t: 20             # no guidance below t = 20 (published)
    step_caps: true         # a goal its route leads: at most 6 steps; keyframes: 5 above tau, 0/20/22 below
                            # (false: `steps` evenly spaced for every request, the published schedule)
  # Stage 2 (lines 12-25): the large x0 motion model; the trajectory is imputed (Eq. 6), fewer steps suffice
  stage2:
    steps: 4                # ROS parameter planner.stage2.steps; spaced dense at high noise (4: t = 999, 888, 555, 0);
                            # below t = 600 x0 is the mean of 2 predictions
    spacing: rquad          # rquad: dense at high noise, where the gait and the text's side are decided | even
    cfg: 2.5                # applied at t >= 600 (a batch planned again: every step); below it the conditional prediction alone
    guidance:
      scale: 100.0          # ROS parameter planner.stage2.guidance.scale
      dense: false          # w.r.t. x0: the root is imputed every step; the body goal moves the limbs in x0
      min_t: 20
  ablation:                 # Table 3 switches
    two_stage: true
    emphasis_projection: true
    p2p_imputation: true    # the point-to-point line through the keyframes imputed while t >= tau
  imputation:
    tau: 100                # original timestep (published)
    min_t: 20               # no keyframe imputation below t = 20 (published)
    start: true             # frame 0 at the start pose
  goals:                    # goal weights (Eq. 11-13 + heading)
    keyframe_weight: 1.0
    obstacle_weight: 5.0
    heading_weight: 1.0
    trajectory_weight: 1.0
    safe_distance: 0.1      # c of Eq. 13 (metres beyond the inflated obstacles)
    body_obstacle_weight: 300.0 # stage 2: Eq. 13 on every joint's horizontal position
    body_safe_distance: 0.25   # metres each joint keeps from the occupied cells themselves
  selection:                # candidate validity: root clear of the inflated obstacles, every joint out of
                            # the occupied cells (also after the clean-up), keyframes within goal_tolerance
    goal_tolerance: 0.5
    collision_margin: 0.0
    whole_body: true        # false: only the root is checked (as published GMD)
    body_margin: 0.03       # metres each joint keeps from an occupied cell (the SDF's cell-size error)
    heading_tolerance_deg: 20.0  # a final yaw further off the goal heading is reported (not invalid)
  limits:
    max_duration: 9.8
    min_frames: 8
    max_candidates: 32      # ROS parameter planner.limits.max_candidates
    max_speed: 1.6          # m/s, bare goals without a route (the route's pace comes from the text, gmd_ros.route)
    max_keyframe_speed: 4.0 # m/s, timed keyframes are honoured up to running pace, else retimed
    long_goals: extend      # extend | segments | reject (ROS parameter planner.limits.long_goals)
    max_segments: 10        # a route of up to ~120 m at a walk (a goal behind long racks)
  post:
    keyframe_snap: true        # timed keyframes/goal made exact by a smooth correction; costs.goal_error_sampled keeps the sampler's miss
    foot_cleanup: true         # ground the motion, then plant the feet (gmd_ros.motion.cleanup); costs: foot_skating_raw vs foot_skating, foot_support
  models:
    device: cpu
