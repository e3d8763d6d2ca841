# Unitree H1 (19 DoF). URDF: the holosoma-retargeting package (Apache-2.0), installed by
# scripts/setup.sh (its URDF names .obj meshes that the package does not ship; kinematics only need
# the joints). Scales as in g1.yaml; H1 at the zero pose: hip-ankle 0.80 m, pelvis-shoulder 0.44 m,
# shoulder-hand 0.58 m.
name: h1
urdf: holosoma://models/h1/h1_19dof.urdf
base_link: pelvis
scale: {legs: 1.07, torso: 0.95, arms: 0.97}
path_scale: 1.0
steps_per_frame: 2
velocity_scale: 0.9
foot_weights: {position: 100, orientation: [2, 20, 20]}  # H1 has no ankle roll: roll held loosely
ik_limits:  # knees never bend backwards (the URDF allows a few degrees of hyperextension)
  left_knee_joint: [0.0, null]
  right_knee_joint: [0.0, null]
keypoints:
  pelvis: {link: pelvis, position: [20, 20, 5], orientation: 10}
  left_hip: {link: left_hip_pitch_link, position: 1}
  right_hip: {link: right_hip_pitch_link, position: 1}
  left_knee: {link: left_knee_link, position: 3}
  right_knee: {link: right_knee_link, position: 3}
  spine3: {link: torso_link, offset: [0, 0, 0.25], position: 1, orientation: 5}
  head: {link: torso_link, offset: [0, 0, 0.6], position: 1}
  left_shoulder: {link: left_shoulder_roll_link, position: 3}
  right_shoulder: {link: right_shoulder_roll_link, position: 3}
  left_elbow: {link: left_elbow_link, position: 5}
  right_elbow: {link: right_elbow_link, position: 5}
  left_wrist: {link: left_hand_sphere_link, position: 5}
  right_wrist: {link: right_hand_sphere_link, position: 5}
feet:
  left: {link: left_ankle_link, toe: [0.2, 0, -0.065], heel: [-0.1, 0, -0.065]}
  right: {link: right_ankle_link, toe: [0.2, 0, -0.065], heel: [-0.1, 0, -0.065]}
