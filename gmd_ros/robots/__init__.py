"""Joint-space output for robots and avatars (no ROS import).

- :mod:`gmd_ros.robots.avatar`: a URDF of the 22-joint skeleton and its joint angles.
- :mod:`gmd_ros.robots.model`: a humanoid URDF loaded for kinematics (MuJoCo) with its limits.
- :mod:`gmd_ros.robots.retarget`: ``retarget(joints, robot)`` onto any humanoid URDF + keypoint YAML.
- :mod:`gmd_ros.robots.quality`: limit, tracking, foot-slip and floor checks of a retargeted motion.
"""
