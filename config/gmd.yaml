# gmd_planner node parameters (ros2 launch gmd_ros bringup.launch.py loads this file): every
# parameter the node declares, with its default; test/ros/test_node_params.py checks that. The planner.* keys
# also set their defaults in the planner_config file, which holds every other planner setting.
gmd_planner:
  ros__parameters:
    trajectory_model: ""  # '' = the embedded default (share/gmd_ros/models)
    motion_model: ""
    device: "cpu"
    torch_threads: 2  # intra-op threads: both cores of a 2-core computer
    robot: "none"  # joint-state output: none, avatar, g1, h1, or a robot YAML path
    map_frame: "map"
    static_frames: [""]  # "frame_id x y yaw" (the frame's pose in the map frame)
    require_map: true  # false: plan in open space until a map arrives
    occupied_threshold: 65
    unknown_policy: "obstacle"  # 'obstacle' or 'free' for -1 cells
    body_radius: 0.25  # SDF inflation (m)
    max_map_cells: 16000000
    publish_sdf: true
    planner_config: ""  # planner settings (config/planner.yaml documents each); '' = share/gmd_ros/config/planner.yaml
    default_text: "a person walks forward"
    default_duration: 6.0
    default_candidates: 4
    start_x: 0.0
    start_y: 0.0
    start_yaw: 0.0
    max_queue: 2
    plan_timeout: 60.0  # seconds a service call waits for its plan
    playback: true  # play the motion on gmd/playback (and gmd/joint_states)
    replan_rate: 0.0  # Hz; 0: replan only on a new goal or a map that blocks the motion being played
    planner:
      stage1:
        steps: 20
        guidance:
          scale: 100.0
      stage2:
        steps: 4
        guidance:
          scale: 100.0
      limits:
        max_candidates: 32
        long_goals: "extend"  # extend | segments | reject
