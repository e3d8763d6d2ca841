"""Retargeting a plan onto a robot (gmd_ros.robots.retarget): limits, stance feet, the floor, the
velocity limit, jumps and crossed feet in the plan, the pelvis tilt, a foot that pivots (no ROS)."""
from __future__ import annotations

import numpy as np
import pytest
from harness import plan_joints, synth_joints, traj_urdf


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_retarget_clean_walk_respects_limits_and_keeps_stance_feet(robot):
    from gmd_ros.robots.model import read_urdf_joints
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import retarget

    joints = synth_joints(frames=40)
    traj = retarget(joints, robot)
    urdf = read_urdf_joints(traj_urdf(robot))
    assert set(traj.joint_names) == set(urdf) and len(traj.joint_names) == {"g1": 29, "h1": 19}[robot]
    e = evaluate(traj)
    assert e["limit_violations"] == 0 and e["velocity_violations"] == 0
    assert e["stance_share"] > 0.3  # the walk has stances to check
    assert e["stance_slip_m"] < 0.02 and e["relaxed_steps"] == 0  # the stance hold was never dropped
    assert e["lowest_sole_m"] > -0.01
    assert e["keypoint_err_median_mm"] < 150.0  # measured: G1 82, H1 126 mm (2 IK steps per frame)
    assert traj.positions.shape == traj.velocities.shape == (40, len(traj.joint_names))
    # the base follows the planned pelvis path (the feet, held harder, may pull it a few cm)
    assert np.linalg.norm(traj.base_position[:, :2] - joints[:, 0, :2], axis=-1).mean() < 0.1


def test_retarget_plan_slice_with_the_planners_yaw():
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import retarget

    joints, root = plan_joints()
    traj = retarget(joints, "g1", yaw=root[:, 2])
    e = evaluate(traj)
    assert e["limit_violations"] == 0 and e["velocity_violations"] == 0
    assert e["stance_slip_m"] < 0.02 and e["lowest_sole_m"] > -0.01
    with pytest.raises(ValueError, match="yaw"):
        retarget(joints, "g1", yaw=root[:-1, 2])


def test_stance_hold_keeps_a_standing_toe_where_it_began():
    """The StanceLimit alone (every other task pulls the pelvis 30 cm away) holds the toe."""
    from gmd_ros.robots.retarget import Retargeter

    rt = Retargeter("g1")
    joints = synth_joints(frames=10)
    traj = rt.run(joints)
    site = rt.robot.model.site("left_toe_sole").id
    rt.configuration.update(np.concatenate([traj.base_position[-1], traj.base_orientation[-1], traj.positions[-1]]))
    anchor = rt.configuration.data.site_xpos[site, :2].copy()
    rt.stance_limit.anchors = [anchor, None]
    for task in rt.kp_tasks[:1]:  # the pelvis keypoint, 30 cm sideways
        pose = task.transform_target_to_world
        task.set_target(mink_translate(pose, [0.0, 0.3, 0.0]))
    rt._solve(0.025, 10, [rt.config_limit, rt.velocity_limit, rt.floor_limit], [rt.stance_limit])
    moved = np.abs(rt.configuration.data.site_xpos[site, :2] - anchor)  # the limit holds each ground axis
    assert moved.max() <= rt.stance_limit.tol + 1e-3, moved


def mink_translate(pose, d):
    import mink

    return mink.SE3.from_rotation_and_translation(pose.rotation(), pose.translation() + np.asarray(d))


def test_retarget_rejects_bad_input():
    from gmd_ros.robots.retarget import retarget

    with pytest.raises(ValueError, match="shape"):
        retarget(np.zeros((10, 22, 2)), "g1")
    j = synth_joints(frames=5)
    j[2, 3, 0] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        retarget(j, "g1")
    with pytest.raises(ValueError, match="no such config"):
        retarget(synth_joints(frames=5), "r2d2")


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_no_foot_geometry_goes_below_the_floor(robot):
    """The lowest point of each foot's collision geometry (sphere bottoms, mesh hull) stays at or
    above -2 mm on every frame of a plan of the shipped models."""
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import Retargeter

    joints, root = plan_joints()
    rt = Retargeter(robot)
    traj = rt.run(joints, yaw=root[:, 2])
    assert traj.foot_lowest.shape == (len(joints), 2)
    assert traj.foot_lowest.min() >= -0.002, traj.foot_lowest.min()
    e = evaluate(traj)
    assert e["heel_up_share"] <= 0.03 and e["stance_slip_m"] <= 0.02  # standing feet stay flat and put
    # the same from the trajectory alone: FK of the published pose and every contact point
    q = np.concatenate([traj.base_position, traj.base_orientation, traj.positions], axis=1)
    for k, side in enumerate(("left", "right")):
        pos, rot = rt.robot.body_poses(q, [rt.cfg.feet[side].link])
        g = rt.contacts[side]
        z = pos[:, 0, 2, None] + np.einsum("tij,kj->tki", rot[:, 0], g.points)[..., 2] - g.radii
        assert np.allclose(z.min(1), traj.foot_lowest[:, k])


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_joint_velocities_stay_within_the_ik_velocity_limit(robot):
    """With velocity_scale 0.1 (a tenth of the URDF's joint speeds) a plan whose joints move faster
    (unlimited, its walk reaches 0.26-0.85 of the URDF's) is followed at no more than that."""
    import dataclasses

    from gmd_ros.robots.config import load_robot_config
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import retarget

    joints, root = plan_joints()
    slow = dataclasses.replace(load_robot_config(robot), velocity_scale=0.1)
    e = evaluate(retarget(joints, slow, yaw=root[:, 2]))
    assert e["velocity_violations"] == 0 and e["limit_violations"] == 0
    assert 0.05 < e["max_velocity_share"] <= 0.1 + 1e-6, e["max_velocity_share"]
    assert e["knee_hyperextension_share"] == 0.0  # ik_limits: knees never bend backwards


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_a_planner_jump_degrades_gracefully(robot):
    """The left leg of a plan jumps 69 cm forward between two frames and stays there (a
    discontinuous plan): the jump is counted, the robot's left toe gets there within a few frames
    (at the speeds its joints allow) while the pelvis stays within its tilt limit, the limits hold
    and the right foot keeps its stances."""
    from gmd_ros.motion.skeleton import JOINT_NAMES
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import MAX_PELVIS_TILT, Retargeter

    joints, root = plan_joints()
    rt = Retargeter(robot)
    clean = evaluate(rt.run(joints, yaw=root[:, 2]))
    jumped = joints.copy()
    for name, d in (("left_knee", 0.35), ("left_ankle", 0.69), ("left_foot", 0.69)):
        jumped[20:, JOINT_NAMES.index(name), 0] += d
    traj = rt.run(jumped, yaw=root[:, 2])
    e = evaluate(traj)
    assert clean["input_jumps"] == 0 and e["input_jumps"] == 1
    assert e["pelvis_tilt_max_deg"] <= np.degrees(MAX_PELVIS_TILT) + 2.0, e["pelvis_tilt_max_deg"]
    assert e["limit_violations"] == 0 and e["velocity_violations"] == 0 and e["relaxed_steps"] == 0
    assert e["stance_slip_m"] <= 0.02 and e["lowest_foot_geometry_m"] >= -0.002
    toe = jumped[:, JOINT_NAMES.index("left_foot"), :2]
    miss = np.linalg.norm(traj.soles[:, 0, 0, :2] - toe, axis=-1)
    assert miss[19] < 0.05 and miss[20] > 0.2  # tracked before the jump, then left behind
    assert miss[25:].max() < 0.2 and miss[-3:].max() < 0.05, miss  # caught up within 5 frames, on it at the end


def test_feet_never_cross_even_where_the_plan_crosses_them():
    """A plan whose feet cross over (the right toe 15 cm left of the left toe for 10 frames): the
    robot's feet stay apart, their contact geometry sideways at least FOOT_GAP apart less 1 cm."""
    from gmd_ros.motion.skeleton import JOINT_NAMES
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import Retargeter

    joints, root = plan_joints()
    crossed = joints.copy()
    yaw = root[:, 2]
    left = np.stack([-np.sin(yaw), np.cos(yaw)], -1)
    for name in ("right_ankle", "right_foot"):
        k = JOINT_NAMES.index(name)
        sep = ((joints[:, JOINT_NAMES.index(name.replace("right", "left")), :2] - joints[:, k, :2]) * left).sum(-1)
        crossed[:10, k, :2] += (sep[:10] + 0.15)[:, None] * left[:10]  # 15 cm left of the left foot
    rt = Retargeter("g1")
    traj = rt.run(crossed, yaw=yaw)
    assert evaluate(traj)["start_crossing_m"] == 0.0
    q = np.concatenate([traj.base_position, traj.base_orientation, traj.positions], axis=1)
    pos, rot = rt.robot.body_poses(q, [rt.cfg.feet[s].link for s in ("left", "right")])
    lat = [np.einsum("td,tdk->tk", np.c_[left, np.zeros(len(q))] @ np.eye(3), rot[:, k] @ rt.floor_points[s][0].T)
           + (pos[:, k, :2] * left).sum(-1)[:, None] for k, s in enumerate(("left", "right"))]
    gap = lat[0].min(1) - lat[1].max(1)
    assert gap[:10].min() > 0.01, gap[:10]


def test_tilt_limit_holds_the_pelvis_upright():
    """The pelvis's own target tilted 1 rad forward: with the TiltLimit the pelvis stops at its
    limit, without it the same steps tilt it well past (the pull is real)."""
    import mink

    from gmd_ros.robots.retarget import MAX_PELVIS_TILT, Retargeter

    rt = Retargeter("h1")
    traj = rt.run(synth_joints(frames=5))
    q0 = np.concatenate([traj.base_position[-1], traj.base_orientation[-1], traj.positions[-1]])
    pelvis = rt.kp_tasks[0]
    assert pelvis.frame_name == "kp_pelvis"
    tilted = mink.SE3.from_rotation_and_translation(mink.SO3.from_y_radians(1.0) @ pelvis.transform_target_to_world.rotation(),
                                                    pelvis.transform_target_to_world.translation())
    pelvis.set_position_cost(0.0)
    pelvis.set_orientation_cost(1000.0)
    tilts = []
    for limits in ([rt.config_limit, rt.velocity_limit, rt.tilt_limit], [rt.config_limit, rt.velocity_limit]):
        rt.configuration.update(q0)
        pelvis.set_target(tilted)
        rt._solve(0.025, 40, limits)
        z = rt.configuration.data.xmat[rt.robot.model.body(rt.cfg.base_link).id].reshape(3, 3)[:, 2]
        tilts.append(float(np.arccos(np.clip(z[2], -1, 1))))
    assert tilts[0] <= MAX_PELVIS_TILT + 0.01, tilts
    assert tilts[1] > MAX_PELVIS_TILT + 0.2, tilts


def test_a_foot_standing_while_the_body_turns_on_it_pivots_with_the_body():
    """The body turns 90 degrees in place over the right foot, which stands still in the plan (the
    left foot held 10 cm up): H1's hips twist its feet at most 0.43 rad against the pelvis, so the
    standing foot pivots about its toe with the body; the pelvis follows the turn, the toe stays
    put and the heel down.  (A foot yaw held for the whole stance would leave the pelvis ~20 degrees off
    the turn.)"""
    from gmd_ros.motion.skeleton import JOINT_NAMES
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import Retargeter, stance_mask

    joints, root = plan_joints()
    t0 = int(np.flatnonzero(stance_mask(joints).all(1))[0])  # a frame with both feet down
    pose = joints[t0].copy()
    for name in ("left_ankle", "left_foot"):
        pose[JOINT_NAMES.index(name), 2] += 0.1
    T = 60
    turn = np.radians(90.0) * np.clip((np.arange(T) - 10) / 40, 0, 1)
    planted = [JOINT_NAMES.index(n) for n in ("right_ankle", "right_foot")]
    body = [i for i in range(len(JOINT_NAMES)) if i not in planted]
    c, s = np.cos(turn)[:, None], np.sin(turn)[:, None]
    rel = pose[:, :2] - pose[0, :2]
    plan = np.repeat(pose[None], T, 0)
    plan[:, body, 0] = pose[0, 0] + c * rel[body, 0] - s * rel[body, 1]
    plan[:, body, 1] = pose[0, 1] + s * rel[body, 0] + c * rel[body, 1]
    yaw = root[t0, 2] + turn
    assert stance_mask(plan)[:, 1].all() and not stance_mask(plan)[:, 0].any()

    rt = Retargeter("h1")
    traj = rt.run(plan, yaw=yaw)
    e = evaluate(traj)
    w, x, y, z = traj.base_orientation.T
    pelvis_yaw = np.unwrap(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
    assert np.degrees(np.abs(pelvis_yaw - yaw)).max() < 8.0, np.degrees(np.abs(pelvis_yaw - yaw)).max()
    assert e["stance_slip_m"] <= 0.02 and e["heel_up_share"] <= 0.03 and traj.soles[:, 1, 1, 2].max() < 0.03
    assert e["limit_violations"] == 0 and e["velocity_violations"] == 0 and e["relaxed_steps"] == 0
    assert e["lowest_foot_geometry_m"] >= -0.002
    # the reach is the hip yaw joint's range less the margin; the held yaw is clipped to it
    from gmd_ros.robots.retarget import FOOT_YAW_MARGIN, foot_yaw

    assert np.allclose(rt.yaw_reach["right"], (-0.43 + FOOT_YAW_MARGIN, 0.43 - FOOT_YAW_MARGIN))
    assert np.isclose(foot_yaw(yaw, np.ones(T, bool), rt.yaw_reach["right"])[-1], yaw[-1] - 0.43 + FOOT_YAW_MARGIN)
