# gmd_planner node parameters (ros2 launch gmd_ros bringup.launch.py loads this file).
# Every key is declared by the node with the same default; test/test_node.py checks that.
gmd_planner:
  ros__parameters:
    trajectory_model: ""  # '' = the embedded default (share/gmd_ros/models)
    motion_model: ""
    device: "cpu"
    torch_threads: 2  # intra-op threads: both cores of a 2-core computer (bench/node_latency.py times 1 and 2)
    map_frame: "map"
    static_frames: [""]  # "frame_id x y yaw" (the frame's pose in the map frame)
    require_map: true  # False: plan in open space until a map arrives
    occupied_threshold: 65
    unknown_policy: "obstacle"  # 'obstacle' or 'free' for -1 cells
    body_radius: 0.25  # SDF inflation (m)
    planner_config: ""  # planner settings (config/planner.yaml documents each); '' = share/gmd_ros/config/planner.yaml
    # single planner settings override that file as planner.<group>.<key>, e.g.
    # planner.stage1.steps: 20
    default_text: "a person walks forward"
    default_duration: 6.0
    default_candidates: 4
    start_x: 0.0
    start_y: 0.0
    start_yaw: 0.0
    max_queue: 2
    plan_timeout: 60.0  # seconds a service call waits for its plan
    max_map_cells: 16000000
    max_text_length: 1000
    max_keyframes: 32
    publish_sdf: true
    playback: true
    replan_rate: 0.0          # Hz; 0: replan only on a new goal or a map that blocks the motion being played
