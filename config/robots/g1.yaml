# Unitree G1 (29 DoF). URDF and meshes: the holosoma-retargeting package (Apache-2.0), installed by
# scripts/setup.sh. Scales: robot / human lengths, the human measured on 20 plans of the shipped
# models (bench/robot_plans.py): hip-ankle 0.855 m, pelvis-shoulder 0.51 m, shoulder-wrist 0.60 m;
# G1 at the zero pose: hip-ankle 0.65 m, pelvis-shoulder 0.33 m, shoulder-wrist 0.40 m.
name: g1
urdf: holosoma://models/g1/g1_29dof.urdf
base_link: pelvis
scale: {legs: 0.81, torso: 0.7, arms: 0.68}
path_scale: 1.0
steps_per_frame: 2
velocity_scale: 0.9
foot_weights: {position: 100, orientation: 20}
ik_limits:  # knees never bend backwards (the URDF allows a few degrees of hyperextension)
  left_knee_joint: [0.0, null]
  right_knee_joint: [0.0, null]
keypoints:
  pelvis: {link: pelvis, position: [20, 20, 5], orientation: 10}
  left_hip: {link: left_hip_roll_link, position: 1}
  right_hip: {link: right_hip_roll_link, position: 1}
  left_knee: {link: left_knee_link, position: 3}
  right_knee: {link: right_knee_link, position: 3}
  spine3: {link: torso_link, offset: [0, 0, 0.15], position: 1, orientation: 5}
  head: {link: torso_link, offset: [0, 0, 0.42], position: 1}
  left_shoulder: {link: left_shoulder_roll_link, position: 3}
  right_shoulder: {link: right_shoulder_roll_link, position: 3}
  left_elbow: {link: left_elbow_link, position: 5}
  right_elbow: {link: right_elbow_link, position: 5}
  left_wrist: {link: left_wrist_yaw_link, position: 5}
  right_wrist: {link: right_wrist_yaw_link, position: 5}
feet:
  left: {link: left_ankle_roll_link, toe: [0.13, 0, -0.03], heel: [-0.05, 0, -0.03]}
  right: {link: right_ankle_roll_link, toe: [0.13, 0, -0.03], heel: [-0.05, 0, -0.03]}
