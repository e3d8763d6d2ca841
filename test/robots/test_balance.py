"""Balance and self-collision figures of robot trajectories (MuJoCo collision model, mj_inverse)."""
from __future__ import annotations

import mujoco
import numpy as np
import pytest
from harness import plan_joints


def balance_of(robot):
    from gmd_ros.robots.balance import for_retargeter
    from gmd_ros.robots.retarget import Retargeter

    rt = Retargeter(robot)
    return rt, for_retargeter(rt)


def pose_on_floor(bm, joint_names, joints=None, pitch=0.0):
    """A configuration (base at the origin, pitched ``pitch`` forward, ``joints`` by name, others 0)
    lowered so that its lowest foot contact point touches the floor."""
    m, d = bm.model, bm.data
    q = np.zeros(m.nq)
    q[3:7] = [np.cos(pitch / 2), 0.0, np.sin(pitch / 2), 0.0]
    for name, value in (joints or {}).items():
        q[7 + list(joint_names).index(name)] = value
    d.qpos[:] = q
    mujoco.mj_kinematics(m, d)
    q[2] -= min(float((d.xpos[b] + p @ d.xmat[b].reshape(3, 3).T)[:, 2].min() - r.max(initial=0.0))
                for b, p, r in bm.feet)
    return q


def test_support_polygon_and_distance_outside():
    from gmd_ros.robots.balance import distance_outside, support_polygon

    square = support_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5], [0.2, 0.9]]))
    assert len(square) == 4
    assert distance_outside(np.array([0.5, 0.5]), square) == 0.0
    assert distance_outside(np.array([1.0, 0.3]), square) == 0.0  # on the edge
    assert distance_outside(np.array([1.5, 0.5]), square) == pytest.approx(0.5)
    assert distance_outside(np.array([2.0, 2.0]), square) == pytest.approx(np.sqrt(2))
    segment = support_polygon(np.array([[0, 0], [1, 0], [0.5, 0]]))  # collinear: no area
    assert len(segment) == 2 and distance_outside(np.array([0.5, 0.2]), segment) == pytest.approx(0.2)


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_standing_still_is_balanced_and_free_of_self_collisions(robot):
    """The zero pose standing still: no self-collision, CoM and ZMP inside the feet, and with no
    motion the ZMP is the CoM's projection (inverse dynamics of a static pose)."""
    from gmd_ros.robots.balance import summarize

    rt, bm = balance_of(robot)
    q = np.repeat(pose_on_floor(bm, rt.robot.joint_names)[None], 10, axis=0)
    f = bm.frames(q, 20)
    s = summarize(f)
    assert s["self_collision_frames"] == 0 and s["support_frames"] == 10
    assert s["com_outside_support_share"] == 0.0 and s["zmp_outside_support_share"] == 0.0
    assert np.allclose(f["zmp"], f["com"], atol=1e-6)


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_crossed_legs_are_self_collisions(robot):
    """Hips rolled inwards (0.35 rad each) push the legs through each other."""
    from gmd_ros.robots.balance import summarize

    rt, bm = balance_of(robot)
    q = pose_on_floor(bm, rt.robot.joint_names, {"left_hip_roll_joint": -0.35, "right_hip_roll_joint": 0.35})
    hits = bm.self_collisions(q)
    assert any(a.startswith("left_") and b.startswith("right_") for a, b, _ in hits), hits
    s = summarize(bm.frames(np.repeat(q[None], 3, axis=0), 20))
    assert s["self_collision_frames"] == 3 and s["self_collision_depth_max_m"] > 0.02


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_leaning_far_forward_puts_the_centre_of_mass_outside_the_feet(robot):
    """The body tilted 0.4 rad forward about flat feet (ankles bent back by as much): its CoM lies
    more than 5 cm in front of the toes, and so does the (static) ZMP."""
    from gmd_ros.robots.balance import summarize

    rt, bm = balance_of(robot)
    ankles = [n for n in rt.robot.joint_names if n.endswith(("ankle_pitch_joint", "ankle_joint"))]
    assert len(ankles) == 2
    q = pose_on_floor(bm, rt.robot.joint_names, {n: -0.4 for n in ankles}, pitch=0.4)
    f = bm.frames(np.repeat(q[None], 5, axis=0), 20)
    s = summarize(f)
    assert s["support_frames"] == 5 and s["com_outside_support_share"] == 1.0
    assert s["com_outside_support_max_m"] > 0.05
    assert s["zmp_outside_support_share"] == 1.0
    assert f["com"][0, 0] > f["support"][0][:, 0].max()  # in front of the toes, not beside the feet


def test_zmp_of_an_accelerating_body_lies_behind_its_centre_of_mass():
    """The standing pose carried forward at a constant 1 m/s^2: inverse dynamics puts the ZMP
    z_com * a / g behind the CoM (the cart-table model, exact for a rigid body that does not turn)."""
    rt, bm = balance_of("g1")
    q0 = pose_on_floor(bm, rt.robot.joint_names)
    fps, a = 20, 1.0
    t = np.arange(30) / fps
    q = np.repeat(q0[None], len(t), axis=0)
    q[:, 0] += 0.5 * a * t ** 2
    f = bm.frames(q, fps)
    bm.data.qpos[:] = q0
    mujoco.mj_kinematics(bm.model, bm.data)
    mujoco.mj_comPos(bm.model, bm.data)
    z_com = bm.data.subtree_com[1, 2]
    inner = slice(5, -5)  # away from the one-sided differences at the ends
    behind = f["com"][inner, 0] - f["zmp"][inner, 0]
    assert np.allclose(behind, z_com * a / 9.81, atol=1e-3), (behind, z_com * a / 9.81)
    assert np.allclose(f["zmp"][inner, 1], f["com"][inner, 1], atol=1e-6)


def test_every_robot_plan_carries_balance_figures():
    """RobotOutput adds the balance and self-collision figures to each plan's figures (what the node
    publishes in the plan's costs), computed on the retargeted trajectory."""
    from gmd_ros.robots.balance import FIGURES
    from gmd_ros.robots.output import RobotOutput

    joints, root = plan_joints()
    out = RobotOutput("h1")
    seq = out.joint_sequence(joints, yaw=root[:, 2])
    assert set(FIGURES) <= set(seq.figures), seq.figures
    assert seq.figures["support_frames"] > 0.8 * len(joints)  # a walk: some foot is on the floor
    traj = out.retargeter.run(joints, yaw=root[:, 2])
    assert {k: seq.figures[k] for k in FIGURES} == out.balance.figures(traj)


@pytest.mark.parametrize("robot", ["g1", "h1"])
def test_arm_collisions_option_keeps_the_arms_out_of_the_trunk(robot):
    """``arm_collisions: true`` adds MuJoCo collision avoidance between the arms and the trunk and
    thighs to the IK: on a plan whose arms the plain IK drives into the hips and torso, fewer frames
    collide and the deepest collision is shallower, at the same limits and tracking."""
    import dataclasses

    from gmd_ros.robots.balance import for_retargeter
    from gmd_ros.robots.config import load_robot_config
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import Retargeter

    joints, root = plan_joints()
    got = {}
    for on in (False, True):
        rt = Retargeter(dataclasses.replace(load_robot_config(robot), arm_collisions=on))
        traj = rt.run(joints, yaw=root[:, 2])
        got[on] = (evaluate(traj), for_retargeter(rt).figures(traj))
    (e0, f0), (e1, f1) = got[False], got[True]
    assert f0["self_collision_frames"] >= 10  # the plain IK collides: the check has something to remove
    assert f1["self_collision_frames"] <= 0.5 * f0["self_collision_frames"], (f0, f1)
    assert f1["self_collision_depth_max_m"] < 0.6 * f0["self_collision_depth_max_m"], (f0, f1)
    assert e1["limit_violations"] == 0 and e1["velocity_violations"] == 0 and e1["relaxed_steps"] == 0
    assert e1["keypoint_err_median_mm"] < e0["keypoint_err_median_mm"] + 10.0
