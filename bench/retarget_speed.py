#!/usr/bin/env python3
"""Retargeting quality and speed on the 20 cached plans (bench/robot_plans.py), per robot.

    python bench/robot_plans.py --out /tmp/gmd_robot_plans.npz      # once (~2-5 min)
    python bench/retarget_speed.py --plans /tmp/gmd_robot_plans.npz [--robots g1 h1] [--threads 1]

Prints one row per plan and a summary per robot: joint-limit and velocity-limit violations,
keypoint tracking error after scaling (median / p90, mm), stance-foot slip (max, cm), lowest sole
point (cm, floor = 0), retargeting time per plan (ms) and per 120 frames, and the machine load;
self-collisions and balance (gmd_ros.robots.balance): frames with a self-collision and the deepest,
the share of support frames with the centre of mass / the ZMP outside the support polygon.
Also the avatar check: its angles against the limits its URDF declares, and FK of them through
yourdfpy against the planned joints.
"""
from __future__ import annotations

import argparse
import collections
import io
import json
import os
import sys

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOP)
sys.path.insert(0, os.path.join(TOP, "bench"))

from robot_plans import load_plans  # noqa: E402


def avatar_summary(plans) -> dict:
    """The avatar's published angles on every plan: samples outside the limits its URDF declares
    (position, velocity) and how far yourdfpy's FK of them lies from the planned joints (m)."""
    import yourdfpy

    from gmd_ros.motion.skeleton import JOINT_NAMES
    from gmd_ros.robots import avatar
    from gmd_ros.robots.output import RobotOutput

    urdf = yourdfpy.URDF.load(io.StringIO(avatar.avatar_urdf()), load_meshes=False,
                              build_collision_scene_graph=False)
    if urdf.actuated_joint_names != avatar.joint_names():
        raise SystemExit("avatar joint order differs between yourdfpy and gmd_ros.robots.avatar")
    out, err, lim, vel, n = RobotOutput("avatar"), [], 0, 0, 0
    for p in plans:
        seq = out.joint_sequence(p["joints"])
        lim += seq.figures["limit_violations"]
        vel += seq.figures["velocity_violations"]
        n += seq.trajectory_positions.size
        for t in range(len(seq.trajectory_positions)):
            urdf.update_cfg(seq.trajectory_positions[t])
            pos = np.array([urdf.get_transform(j, "map")[:3, 3] for j in JOINT_NAMES])
            err.append(np.linalg.norm(pos - p["joints"][t], axis=-1))
    err = np.concatenate(err)
    return {"robot": "avatar", "plans": len(plans), "samples": n, "limit_violations": lim, "velocity_violations": vel,
            "fk_vs_plan_median_m": float(np.median(err)), "fk_vs_plan_p95_m": float(np.percentile(err, 95)),
            "fk_vs_plan_max_m": float(err.max())}


def run_robot(name: str, plans) -> list[dict]:
    from gmd_ros.robots.balance import for_retargeter, summarize
    from gmd_ros.robots.quality import evaluate
    from gmd_ros.robots.retarget import Retargeter

    rt = Retargeter(name)
    bal = for_retargeter(rt)
    rt.run(plans[0]["joints"][:5], yaw=plans[0]["root"][:5, 2])  # warm-up (imports, first QP)
    rows = []
    for k, p in enumerate(plans):
        traj = rt.run(p["joints"], yaw=p["root"][:, 2])
        e = evaluate(traj)
        frames = bal.frames(np.concatenate([traj.base_position, traj.base_orientation, traj.positions], axis=1),
                            traj.fps)
        e.update(summarize(frames), plan=k, text=p["text"],
                 pairs=collections.Counter(pair for f in frames["collision_pairs"] for pair in f))
        rows.append(e)
        print(f"{name} {k:2d} {p['text'][:34]:34s} lim {e['limit_violations']} vel {e['velocity_violations']} "
              f"(max {e['max_velocity_share']:.2f} of limit) kp {e['keypoint_err_median_mm']:5.0f}/"
              f"{e['keypoint_err_p90_mm']:4.0f} mm slip {100 * e['stance_slip_m']:4.2f} cm "
              f"foot {100 * e['lowest_foot_geometry_m']:5.2f} cm knee- {100 * e['knee_hyperextension_share']:4.1f}% "
              f"heel-up {100 * e['heel_up_share']:4.1f}% cross {100 * e['start_crossing_m']:4.1f} cm "
              f"tilt {e['pelvis_tilt_max_deg']:4.1f} deg jumps {e['input_jumps']} "
              f"{1000 * e['seconds']:5.0f} ms (cpu {1000 * e['cpu_seconds']:4.0f}) "
              f"/ {e['frames']} fr | self-coll {e['self_collision_frames']} fr "
              f"({100 * e['self_collision_depth_max_m']:.1f} cm) CoM out {100 * e['com_outside_support_share']:3.0f}% "
              f"ZMP out {100 * e['zmp_outside_support_share']:3.0f}% (p90 {100 * e['zmp_outside_support_p90_m']:.0f} cm)",
              flush=True)
    return rows


def summary(name: str, rows: list[dict]) -> dict:
    per120 = [r["seconds"] * 120 / r["frames"] for r in rows]
    cpu120 = [r["cpu_seconds"] * 120 / r["frames"] for r in rows]
    return {
        "robot": name, "plans": len(rows),
        "limit_violations": sum(r["limit_violations"] for r in rows),
        "velocity_violations": sum(r["velocity_violations"] for r in rows),
        "max_velocity_share": max(r["max_velocity_share"] for r in rows),
        "keypoint_err_median_mm (median over plans)": float(np.median([r["keypoint_err_median_mm"] for r in rows])),
        "keypoint_err_p90_mm (median over plans)": float(np.median([r["keypoint_err_p90_mm"] for r in rows])),
        "stance_slip_cm_max": 100 * max(r["stance_slip_m"] for r in rows),
        "lowest_foot_geometry_cm": 100 * min(r["lowest_foot_geometry_m"] for r in rows),
        "knee_hyperextension_share_max": max(r["knee_hyperextension_share"] for r in rows),
        "heel_up_share_max": max(r["heel_up_share"] for r in rows),
        "start_crossing_cm_max": 100 * max(r["start_crossing_m"] for r in rows),
        "ms_per_120_frames_median": 1000 * float(np.median(per120)),
        "ms_per_120_frames_max": 1000 * float(np.max(per120)),
        "cpu_ms_per_120_frames_median": 1000 * float(np.median(cpu120)),
        "plans_with_slip_over_2cm": sum(r["stance_slip_m"] > 0.02 for r in rows),
        "relaxed_ik_steps": sum(r["relaxed_steps"] for r in rows),
        "pelvis_tilt_max_deg": max(r["pelvis_tilt_max_deg"] for r in rows),
        "input_jumps": sum(r["input_jumps"] for r in rows),
        "plans_with_self_collisions": sum(r["self_collision_frames"] > 0 for r in rows),
        "self_collision_frames_share": sum(r["self_collision_frames"] for r in rows) / sum(r["frames"] for r in rows),
        "self_collision_depth_max_cm": 100 * max(r["self_collision_depth_max_m"] for r in rows),
        "self_collision_pairs_top (frames)": sum((r["pairs"] for r in rows), collections.Counter()).most_common(4),
        "com_outside_support_share_median": float(np.median([r["com_outside_support_share"] for r in rows])),
        "zmp_outside_support_share_median": float(np.median([r["zmp_outside_support_share"] for r in rows])),
        "zmp_outside_support_p90_cm_median": 100 * float(np.median([r["zmp_outside_support_p90_m"] for r in rows])),
    }


def render_gallery(out_dir: str, plans, plan_index: int, robots) -> list[str]:
    """A stick-model GIF per robot following plan ``plan_index`` (its links joined to their parents),
    with the occupied cells of the shipped map near the path as grey dots."""
    from gmd_ros.evaluate import DEFAULT_MAP
    from gmd_ros.maps import load_map
    from gmd_ros.motion.export import render_stick_gif
    from gmd_ros.robots.retarget import Retargeter

    grid = load_map(DEFAULT_MAP)
    iy, ix = np.nonzero(grid.data.reshape(grid.height, grid.width) > 50)
    cells = np.stack([grid.origin.x + (ix + 0.5) * grid.resolution, grid.origin.y + (iy + 0.5) * grid.resolution], -1)
    p = plans[plan_index]
    lo, hi = p["joints"][..., :2].min((0, 1)) - 0.6, p["joints"][..., :2].max((0, 1)) + 0.6
    near = cells[np.all((cells >= lo) & (cells <= hi), axis=1)]
    paths = []
    for name in robots:
        rt = Retargeter(name)
        traj = rt.run(p["joints"], yaw=p["root"][:, 2])
        tree = rt.robot.link_tree()
        links = sorted({n for pair in tree for n in pair} - {"world"})
        idx = {n: i for i, n in enumerate(links)}
        q = np.concatenate([traj.base_position, traj.base_orientation, traj.positions], axis=1)
        pts = rt.robot.body_positions(q, links)
        bones = [(idx[c], idx[par]) for c, par in tree if c in idx and par in idx]
        path = os.path.join(out_dir, f"robot_{name}_walk_around_obstacle.gif")
        render_stick_gif(path, pts, bones, stride=2, size=260, title=f"{name}: {p['text']}", obstacles=near)
        paths.append(path)
    return paths


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--plans", default="/tmp/gmd_robot_plans.npz")
    ap.add_argument("--robots", nargs="*", default=["g1", "h1"])
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-avatar", action="store_true")
    ap.add_argument("--json", help="also write the summaries here")
    ap.add_argument("--gif", help="write a stick-model GIF per robot of --gif-plan into this folder and stop")
    ap.add_argument("--gif-plan", type=int, default=2, help="plan index for --gif (2: a walk on the map)")
    a = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", str(a.threads))
    plans = load_plans(a.plans)
    if a.gif:
        for path in render_gallery(a.gif, plans, a.gif_plan, a.robots):
            print("wrote", path)
        return 0
    print(f"load before: {os.getloadavg()}")
    out = []
    for name in a.robots:
        out.append(summary(name, run_robot(name, plans)))
    if not a.no_avatar:
        out.append(avatar_summary(plans))
    print(f"load after: {os.getloadavg()}")
    for s in out:
        print(json.dumps(s))
    if a.json:
        with open(a.json, "w") as f:
            json.dump({"summaries": out, "load": os.getloadavg()}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
