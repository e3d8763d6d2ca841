# A full-body motion planned by gmd_ros (Guided Motion Diffusion).
# All poses are in header.frame_id (the map frame): metres, z up (REP-103).

std_msgs/Header header
string text                                   # the text prompt the motion was generated from
float32 fps                                   # frames per second of path and joints (20)
nav_msgs/Path path                            # pelvis ground trajectory, one pose per frame, yaw = heading
trajectory_msgs/MultiDOFJointTrajectory joints  # 22 named joints; per frame and joint, the joint's
                                              # position (translation) and global rotation
builtin_interfaces/Duration planning_time
uint32 num_candidates                         # candidates sampled; the best one is this plan
float64 goal_error                            # metres between the final pelvis position and the goal (-1: no goal)
float64 heading_error                         # radians between the final heading and the goal yaw (-1: none)
float64 min_obstacle_distance                 # smallest distance of the pelvis to an obstacle, body radius removed (metres; +inf: no map)
string[] cost_names                           # goal terms of the chosen candidate
float64[] cost_values
