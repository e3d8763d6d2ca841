# gmd_ros planner settings (gmd_ros.planning.settings.PlannerSettings; every key optional, grouped
# by concern). The CLI takes another file with --config; the ROS node reads this file (its
# `planner_config` parameter) and takes single keys as parameters `planner.<group>.<key>`.
planner:
  # Stage 1 (Algorithm 1, lines 1-11): the small epsilon trajectory model, guided with backprop.
  # (The published schedule is 1000 + 1000 steps; bench/run.py compares the costs.)
  stage1:
    steps: 20               # respaced sampling steps
    spacing: even           # even | quad (dense at low noise) | rquad (dense at high noise)
    cfg: 2.5                # classifier-free guidance weight (published)
    guidance:               # classifier guidance (Eq. 2) with the respaced posterior variance
      scale: 100.0
      max_step: 0.1         # per-sample RMS clip of s*Sigma*grad, normalised units: keeps few-step paths smooth
      dense: true           # Eq. 7: gradient through the denoiser (Table 3 switch)
      min_t: 20             # no guidance below t = 20 (published)
    dense_keyframes_only: true  # a request with only a goal: w.r.t. x0 (its route leads the path; -25 % time)
    route_steps: 6          # at most, for a goal its route leads (imputed while t >= tau: 6 steps leave one below it); null = steps
    line_steps: 5           # keyframes: at most 5 of the steps at or above tau (their p2p line is imputed there); null = steps
    line_below: [20, 22]    # keyframes: below tau only 0 and these (imputed and guided: >= imputation.min_t, guidance.min_t); null = those of steps
  # Stage 2 (lines 12-25): the large x0 motion model; the trajectory is imputed (Eq. 6), fewer steps suffice
  stage2:
    steps: 7                # with x0_average below: the cost of 8 plain steps
    spacing: even           # even | quad | rquad
    cfg: 2.5
    x0_average:             # below t = below_t, x0 = the mean of `copies` predictions (x_t and the last x0 noised afresh), one batch
      copies: 2             # 1 = the plain prediction (published)
      below_t: 600
    footsteps: true         # a model with the contact condition gets footsteps planned on the stage-1 path
    guidance:
      scale: 100.0
      max_step: 0.1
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
    heading: false          # stage 2 takes the stage-1 heading too (else the motion model picks it)
    after_keyframes: coast  # no goal: after the last keyframe walk on at its pace and come to rest at the end (stand: the published line)
    facing:                 # stage 2: the heading along the path, in the facing mode (forward/sideways/backwards) the model picks
      enabled: true
      decide_t: 700         # the mode is read off the model's x0 at the first step with t <= decide_t
      min_speed: 0.5        # m/s: imputed where the path moves faster,
      min_seconds: 1.0      # ... for at least this long on end
      min_agreement: 0.5    # and where the model's own facing keeps one mode (mean resultant length of its offsets)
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
    max_candidates: 32
    max_speed: 1.6          # m/s, bare goals without a route (the route's pace comes from the text, gmd_ros.route)
    max_keyframe_speed: 4.0 # m/s, timed keyframes are honoured up to running pace, else retimed
    long_goals: extend      # extend | segments | reject
    max_segments: 10        # a route of up to ~120 m at a walk (a goal behind long racks)
  post:
    trajectory_smoothing: 1.5  # Gaussian sigma (frames) on the stage-1 root path, ends kept; 0 = off
    retime: true               # with a route: the stage-1 path walked at the route's pace (no speed bursts)
    keyframe_snap: true        # timed keyframes/goal made exact by a smooth correction; costs.goal_error_sampled keeps the sampler's miss
    keyframe_snap_sigma: 6.0   # frames over which that correction fades
    foot_cleanup: true         # ground the motion, then fix the feet (gmd_ros.motion.cleanup); costs: foot_skating_raw vs foot_skating, foot_support
    foot_cleanup_method: plant # plant: stance/swing per foot frame (leg IK); lock: pin only detected contacts
  models:
    device: cpu
