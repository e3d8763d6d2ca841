#!/usr/bin/env python3
"""The main job (`make demo`): the whole pipeline through the ROS node on the embedded default models.

1. the bundled map publisher publishes maps/tb3_sandbox.yaml on /map (transient local);
2. the gmd_planner node (default models) turns it into an SDF;
3. a client calls /generate_motion with a start, a goal (+ heading) and a text;
4. the returned MotionPlan is written as a preview PNG and GIF, a BVH and an .npz, and a summary
   is printed.

    python scripts/demo.py [--start X Y YAW] [--goal X Y YAW] [--text T] [--out out/demo]
"""
from __future__ import annotations

import argparse
import math
import os
import sys
import threading
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOP)


def parse_args(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--map", default=os.path.join(TOP, "maps", "tb3_sandbox.yaml"))
    ap.add_argument("--start", type=float, nargs=3, default=[-2.0, -0.55, 0.0], metavar=("X", "Y", "YAW"))
    ap.add_argument("--goal", type=float, nargs=3, default=[2.0, 0.55, 0.0], metavar=("X", "Y", "YAW"))
    ap.add_argument("--text", default="a person walks forward")
    ap.add_argument("--duration", type=float, default=6.0)
    ap.add_argument("--candidates", type=int, default=4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=os.path.join(TOP, "out", "demo"))
    return ap.parse_args(argv)


def make_request(args):
    from geometry_msgs.msg import PoseStamped

    from gmd_ros.srv import GenerateMotion

    def pose(x, y, yaw):
        p = PoseStamped()
        p.header.frame_id = "map"
        p.pose.position.x, p.pose.position.y = x, y
        p.pose.orientation.z, p.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        return p

    req = GenerateMotion.Request(text=args.text, duration=args.duration, num_candidates=args.candidates,
                                 seed=args.seed, use_goal_heading=True)
    req.use_start, req.start = True, pose(*args.start)
    req.use_goal, req.goal = True, pose(*args.goal)
    return req


def plan_through_node(args):
    """Start map publisher + planner node + client in this process; return (response, seconds)."""
    import rclpy
    from rclpy.parameter import Parameter

    from gmd_ros.ros.executor import PoolExecutor
    from gmd_ros.ros.map_publisher import MapPublisher
    from gmd_ros.ros.node import GmdPlannerNode
    from gmd_ros.srv import GenerateMotion

    rclpy.init()
    executor = PoolExecutor(num_threads=4)
    nodes = []
    try:
        nodes.append(MapPublisher(parameter_overrides=[Parameter("yaml_filename", value=args.map)]))
        t0 = time.perf_counter()
        planner = GmdPlannerNode(parameter_overrides=[Parameter("playback", value=False)])
        print(f"[demo] planner node up in {time.perf_counter() - t0:.1f} s (models loaded)")
        nodes.append(planner)
        client_node = rclpy.create_node("gmd_demo_client")
        nodes.append(client_node)
        for n in nodes:
            executor.add_node(n)
        threading.Thread(target=executor.spin, daemon=True).start()
        deadline = time.monotonic() + 30
        while planner._sdf is None and time.monotonic() < deadline:
            time.sleep(0.05)
        if planner._sdf is None:
            raise RuntimeError("the planner node never received the map")
        client = client_node.create_client(GenerateMotion, "generate_motion")
        if not client.wait_for_service(timeout_sec=10):
            raise RuntimeError("generate_motion service not available")
        t0 = time.perf_counter()
        future = client.call_async(make_request(args))
        while not future.done():
            time.sleep(0.01)
        return future.result(), time.perf_counter() - t0, planner._sdf
    finally:
        executor.shutdown()
        for n in nodes:
            n.destroy_node()
        rclpy.try_shutdown()


def main(argv=None) -> int:
    args = parse_args(argv)
    from gmd_ros import frames
    from gmd_ros.maps import load_map
    from gmd_ros.motion import export, metrics
    from gmd_ros.types import Status

    res, call_s, sdf = plan_through_node(args)
    if not res.success:
        print(f"[demo] planning failed: {Status(res.error_code).name}: {res.error_msg}")
        return 1
    plan = res.plan
    joints = np.array([[[t.translation.x, t.translation.y, t.translation.z] for t in pt.transforms]
                       for pt in plan.joints.points])  # (T, 22, 3) map frame
    root = np.array([[p.pose.position.x, p.pose.position.y] for p in plan.path.poses])
    os.makedirs(args.out, exist_ok=True)
    grid = load_map(args.map)
    extent_pad = 0.8
    lo, hi = root.min(0) - extent_pad, root.max(0) + extent_pad
    export.render_png(os.path.join(args.out, "plan.png"), joints, sdf=sdf,
                      extent=(lo[0], hi[0], lo[1], hi[1]), title=f"{plan.text!r}", goal_xy=args.goal[:2])
    export.render_gif(os.path.join(args.out, "plan.gif"), joints, stride=2)
    hml = frames.ros_to_hml(joints)
    export.write_bvh(os.path.join(args.out, "motion.bvh"), hml)
    export.write_npz(os.path.join(args.out, "motion.npz"), joints, text=plan.text, fps=int(plan.fps))
    skate = metrics.foot_skating_ratio(hml)
    pen = metrics.obstacle_penetration(root, sdf, radius=0.0)
    print("[demo] summary")
    print(f"  map            {os.path.relpath(args.map, TOP)} ({grid.width}x{grid.height} @ {grid.resolution} m)")
    print(f"  text           {plan.text!r}")
    print(f"  start -> goal  ({args.start[0]:.2f}, {args.start[1]:.2f}, {args.start[2]:.2f}) -> "
          f"({args.goal[0]:.2f}, {args.goal[1]:.2f}, {args.goal[2]:.2f})")
    print(f"  frames         {len(root)} at {plan.fps:.0f} fps ({len(root) / plan.fps:.1f} s), "
          f"{plan.num_candidates} candidates")
    print(f"  planning time  {plan.planning_time.sec + plan.planning_time.nanosec * 1e-9:.2f} s "
          f"(service call {call_s:.2f} s)")
    print(f"  goal error     {plan.goal_error:.3f} m, heading error {math.degrees(plan.heading_error):.1f} deg")
    print(f"  clearance      min {plan.min_obstacle_distance:.3f} m beyond the body radius; "
          f"frames inside obstacles: {pen:.1%}")
    print(f"  foot skating   {skate:.3f}")
    print(f"  wrote          {', '.join(sorted(os.listdir(args.out)))} in {os.path.relpath(args.out, TOP)}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
