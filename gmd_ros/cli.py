"""Plan a motion from the command line (no ROS).

    python -m gmd_ros.cli --map ../shared/maps/tb3_sandbox.yaml --start 0 0 0 --goal 1.5 0.5 1.57 \
        --text "a person walks forward" --out out/

Writes ``out/motion.npz`` (joints (T,22,3) map frame z up, features, text, fps), ``out/root.csv``
(x, y, yaw per frame) and ``out/result.json`` (status, message, costs, timings).  The exit code
is the :class:`gmd_ros.types.Status` value (0 = OK).
"""
from __future__ import annotations

import argparse
import json
import os
import sys

import numpy as np

from .maps import MapSettings, load_map, sdf_from_grid
from .planning.settings import default_config_path, fixed_steps, unflatten
from .types import Keyframe, MotionRequest, PlanningError, Pose2D, Status


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m gmd_ros.cli", description=__doc__.split("\n\n")[0])
    p.add_argument("--map", help="map_server .yaml (optional: no obstacles without it)")
    p.add_argument("--start", nargs=3, type=float, default=[0.0, 0.0, 0.0], metavar=("X", "Y", "YAW"))
    p.add_argument("--goal", nargs=3, type=float, metavar=("X", "Y", "YAW"))
    p.add_argument("--no-goal-heading", action="store_true", help="ignore the goal yaw")
    p.add_argument("--keyframe", nargs=3, type=float, action="append", default=[], metavar=("T", "X", "Y"),
                   help="reach (X, Y) at T seconds (repeatable)")
    p.add_argument("--text", default="a person walks forward")
    p.add_argument("--duration", type=float, default=6.0)
    p.add_argument("--candidates", type=int, default=4)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", default="out")
    p.add_argument("--config", default=default_config_path(), help="planner YAML (default: %(default)s)")
    p.add_argument("--model-dir", help="directory with trajectory/motion checkpoints (default: models/)")
    p.add_argument("--steps", nargs=2, type=int, metavar=("STAGE1", "STAGE2"))
    p.add_argument("--unknown", choices=["obstacle", "free"], default=MapSettings.unknown)
    p.add_argument("--occupied-threshold", type=int, default=MapSettings.occupied_threshold)
    p.add_argument("--inflation", type=float, default=MapSettings.body_radius, help="body radius (m)")
    p.add_argument("--device", default=None)
    p.add_argument("--robot", help="also write joint_trajectory.csv/.npz for: avatar, g1, h1 or a robot YAML "
                                   "(robots also robot_motion.csv: base xyz, quaternion xyzw, joints)")
    return p


def write_robot_outputs(out_dir: str, robot: str, result) -> None:
    """The plan's joint trajectory for ``robot`` as CSV + npz (``gmd_ros.robots.output``); its
    per-plan figures (limits, tracking, self-collisions, balance) go into ``result.costs`` as
    ``robot.<name>``, as the node publishes them."""
    from .motion.export import write_joint_csv, write_joint_npz, write_robot_motion_csv
    from .robots.output import RobotOutput

    seq = RobotOutput(robot).joint_sequence(result.joints, yaw=result.root[:, 2])
    result.costs.update({f"robot.{k}": float(v) for k, v in seq.figures.items()})
    base = dict(base_position=seq.base_position, base_orientation=seq.base_orientation)
    write_joint_csv(os.path.join(out_dir, "joint_trajectory.csv"), seq.trajectory_names, seq.trajectory_positions,
                    seq.trajectory_velocities, seq.fps, **base)
    write_joint_npz(os.path.join(out_dir, "joint_trajectory.npz"), seq.trajectory_names, seq.trajectory_positions,
                    seq.trajectory_velocities, seq.fps, robot=np.array(robot), **base)
    if seq.base_position is not None:
        write_robot_motion_csv(os.path.join(out_dir, "robot_motion.csv"), seq.base_position, seq.base_orientation,
                               seq.trajectory_positions)


def main(argv=None) -> int:
    args = build_parser().parse_args(argv)
    from .planner import Planner, load_settings

    overrides = {}
    if args.steps:
        overrides.update(unflatten(fixed_steps(*args.steps)))
    if args.device:
        overrides["models"] = {"device": args.device}
    settings = load_settings(args.config if args.config and os.path.isfile(args.config) else None, **overrides)
    os.makedirs(args.out, exist_ok=True)
    result_path = os.path.join(args.out, "result.json")
    if args.robot and args.robot != "avatar":
        from .robots.config import load_robot_config
        try:
            load_robot_config(args.robot)
        except (ValueError, FileNotFoundError) as e:
            print(f"INVALID_REQUEST: --robot: {e}", file=sys.stderr)
            return int(Status.INVALID_REQUEST)
    try:
        sdf = None
        if args.map:
            grid = load_map(args.map)
            sdf = sdf_from_grid(grid, MapSettings(args.occupied_threshold, args.unknown, args.inflation))
        request = MotionRequest(
            text=args.text, start=Pose2D(*args.start), goal=Pose2D(*args.goal) if args.goal else None,
            keyframes=tuple(Keyframe(t, x, y) for t, x, y in args.keyframe), duration=args.duration,
            num_candidates=args.candidates, seed=args.seed, use_goal_heading=not args.no_goal_heading)
        planner = Planner.from_default(settings, model_dir=args.model_dir)
        result = planner.plan(request, sdf=sdf, progress=None)
    except PlanningError as e:
        with open(result_path, "w") as f:
            json.dump({"status": int(e.status), "status_name": e.status.name, "message": e.message}, f, indent=2)
        print(f"{e.status.name}: {e.message}", file=sys.stderr)
        return int(e.status)
    if result.joints.shape[0]:
        try:
            from .motion.export import write_npz
            write_npz(os.path.join(args.out, "motion.npz"), result.joints, result.features, result.text)
        except ImportError:  # pragma: no cover
            np.savez(os.path.join(args.out, "motion.npz"), joints=result.joints, features=result.features)
        np.savetxt(os.path.join(args.out, "root.csv"), result.root, delimiter=",", header="x,y,yaw", comments="")
        if args.robot:
            write_robot_outputs(args.out, args.robot, result)
    with open(result_path, "w") as f:
        json.dump({"status": int(result.status), "status_name": Status(result.status).name,
                   "message": result.message, "costs": result.costs, "timings": result.timings,
                   "frames": int(result.joints.shape[0])}, f, indent=2)
    print(f"{Status(result.status).name}: {result.message}")
    return int(result.status)


if __name__ == "__main__":
    sys.exit(main())
