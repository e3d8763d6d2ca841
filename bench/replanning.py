#!/usr/bin/env python3
"""Live replanning, measured from outside the node: a moving goal, an obstacle dropped on the path
(on a 25 m map and a 200 m x 200 m one), no way round, and periodic replanning sustained.

Runs ``python -m gmd_ros.ros.lifecycle`` (the shipped models, node defaults, 2 torch threads) and talks
to it over ROS like a user: maps on ``map``, goals on ``goal_pose`` and ``generate_motion``.  The
motion as played is rebuilt from the ``gmd/plan`` messages (each plan plays from its stamp until
the next one's), and every switch is measured on it with
:func:`gmd_ros.planning.continuation.switch_figures`; collisions with the map of the moment by the
planner's own rule (:func:`~gmd_ros.planning.continuation.first_blocked_frame`).  Maps are drawn
with ``bench/map_suite.py``'s generators at seeds never used for tuning (``--seed``).

    . ./env.sh && python bench/replanning.py --seed 11 --minutes 5
"""
from __future__ import annotations

import argparse
import array
import functools
import json
import math
import os
import random
import subprocess
import sys
import tempfile
import threading
import time

import numpy as np

TOP = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, TOP)
sys.path.insert(0, os.path.join(TOP, "bench"))

print = functools.partial(print, flush=True)  # noqa: A001

FPS = 20
LIMITS = {"fastest_joint": 10.0, "peak_yaw_rate": 5.0, "foot_slide": 0.02}  # the plausible-body limits at a switch


def pose(x, y, yaw):
    from geometry_msgs.msg import PoseStamped

    p = PoseStamped()
    p.header.frame_id = "map"
    p.pose.position.x, p.pose.position.y = float(x), float(y)
    p.pose.orientation.z, p.pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
    return p


def stamp_s(st) -> float:
    return st.sec + st.nanosec * 1e-9


class Client:
    """The bench's ROS side: publishes maps and goals, records plans, playback and status."""

    def __init__(self, ns: str):
        import rclpy
        from geometry_msgs.msg import PoseStamped
        from nav_msgs.msg import OccupancyGrid
        from rclpy.executors import SingleThreadedExecutor
        from std_msgs.msg import String
        from visualization_msgs.msg import MarkerArray

        from gmd_ros.msg import MotionPlan
        from gmd_ros.ros.outputs import LATCHED
        from gmd_ros.srv import GenerateMotion

        self.ctx = rclpy.Context()
        rclpy.init(context=self.ctx)
        self.node = rclpy.create_node("replan_bench", namespace=ns, context=self.ctx)
        self.plans, self.playback, self.status = [], [], []
        self.lock = threading.Lock()
        self.node.create_subscription(MotionPlan, "gmd/plan", self._on_plan, LATCHED)
        self.node.create_subscription(MarkerArray, "gmd/playback", self._on_playback, 50)
        self.node.create_subscription(String, "gmd/replan_status", lambda m: self.status.append((self.now(), m.data)), 10)
        self.map_pub = self.node.create_publisher(OccupancyGrid, "map", LATCHED)
        self.goal_pub = self.node.create_publisher(PoseStamped, "goal_pose", 10)
        self.srv = self.node.create_client(GenerateMotion, "generate_motion")
        self.executor = SingleThreadedExecutor(context=self.ctx)  # one thread: the bench's own load stays small
        self.executor.add_node(self.node)
        threading.Thread(target=self.executor.spin, daemon=True).start()

    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _on_plan(self, msg) -> None:
        joints = np.array([[[t.translation.x, t.translation.y, t.translation.z] for t in pt.transforms]
                           for pt in msg.joints.points])
        xy = np.array([[p.pose.position.x, p.pose.position.y] for p in msg.path.poses])
        yaw = np.array([2 * math.atan2(p.pose.orientation.z, p.pose.orientation.w) for p in msg.path.poses])
        with self.lock:
            self.plans.append({"t0": stamp_s(msg.header.stamp), "joints": joints,
                               "root": np.concatenate([xy, yaw[:, None]], -1), "received": self.now(),
                               "planning_time": stamp_s(msg.planning_time),
                               "costs": dict(zip(msg.cost_names, msg.cost_values))})

    def _on_playback(self, msg) -> None:
        self.playback.append((self.now(), stamp_s(msg.markers[0].header.stamp)))

    def publish_map(self, grid) -> float:
        from nav_msgs.msg import OccupancyGrid

        msg = OccupancyGrid()
        msg.header.frame_id = "map"
        msg.info.width, msg.info.height, msg.info.resolution = grid.width, grid.height, grid.resolution
        msg.info.origin.position.x, msg.info.origin.position.y = grid.origin.x, grid.origin.y
        msg.info.origin.orientation.w = 1.0
        msg.data = array.array("b", grid.data.astype(np.int8).tobytes())
        t = self.now()
        self.map_pub.publish(msg)
        return t

    def goal(self, p) -> float:
        t = self.now()
        self.goal_pub.publish(pose(p.x, p.y, p.yaw))
        return t

    def plan(self, start, goal, timeout=60.0):
        from gmd_ros.srv import GenerateMotion

        req = GenerateMotion.Request(text="", duration=0.0, num_candidates=0, seed=-1)
        req.use_start, req.start, req.use_goal, req.goal, req.use_goal_heading = True, pose(start.x, start.y, start.yaw), \
            True, pose(goal.x, goal.y, goal.yaw), True
        req.omit_joints = True
        assert self.srv.wait_for_service(timeout_sec=30.0)
        fut = self.srv.call_async(req)
        end = time.monotonic() + timeout
        while not fut.done() and time.monotonic() < end:
            time.sleep(0.01)
        return fut.result()

    def wait(self, predicate, timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if predicate():
                return True
            time.sleep(0.01)
        return False

    def close(self):
        self.executor.shutdown()
        self.node.destroy_node()
        import rclpy

        rclpy.try_shutdown(context=self.ctx)


def start_node(ns: str, **params):
    p = {"require_map": True, "playback": True, "publish_sdf": False, "torch_threads": 2}
    p.update(params)
    cmd = [sys.executable, "-m", "gmd_ros.ros.lifecycle", "--ros-args", "-r", f"__ns:={ns}"]
    for k, v in p.items():
        cmd += ["-p", f"{k}:={str(v).lower() if isinstance(v, bool) else v}"]
    log = tempfile.NamedTemporaryFile("w+", prefix="gmd_replan_", suffix=".log", delete=False)
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    proc = subprocess.Popen(cmd, cwd=TOP, env=env, stdout=log, stderr=subprocess.STDOUT, text=True)
    proc.log_path = log.name
    return proc


def node_log(proc) -> str:
    with open(proc.log_path, errors="replace") as f:
        return f.read()


def wait_ready(proc, timeout=120.0):
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        if "gmd_planner ready" in node_log(proc):
            return
        if proc.poll() is not None:
            raise RuntimeError(node_log(proc)[-3000:])
        time.sleep(0.2)
    raise TimeoutError("the node did not start")


def stop_node(proc):
    proc.send_signal(2)
    try:
        proc.wait(10)
    except subprocess.TimeoutExpired:
        proc.kill()


# ---------------------------------------------------------------------------------------- played
def switches_of(plans: list) -> list:
    """The plan messages of each switch, in order: a message with the stamp of the one before it is
    the rest of that plan (a plan in segments goes on past the segments it switched on), not a
    switch of its own.  A switch's first message's planning time is the time to the switch; its
    last message is the motion that plays."""
    out = []
    for p in plans:
        if out and out[-1][-1]["t0"] == p["t0"]:
            out[-1].append(p)
        else:
            out.append([p])
    return out


def switch_times(plans: list) -> list:
    """The first message of each switch."""
    return [g[0] for g in switches_of(plans)]


def played(plans: list):
    """The motion as played: each plan from its stamp until the next one's (of a plan sent in parts,
    the last).  Returns the frames (N, 22, 3), their play times (N,) and the switches (index in the
    frames of each switch frame)."""
    plans = [g[-1] for g in switches_of(plans)]
    joints, root, times, switches = [], [], [], []
    for i, p in enumerate(plans):
        t_next = plans[i + 1]["t0"] if i + 1 < len(plans) else math.inf
        n = len(p["joints"])
        keep = [k for k in range(n) if p["t0"] + k / FPS < t_next - 1e-6]
        if i > 0:
            switches.append(len(times))
        joints.append(p["joints"][keep])
        root.append(p["root"][keep])
        times.extend(p["t0"] + k / FPS for k in keep)
    return np.concatenate(joints), np.concatenate(root), np.asarray(times), switches


def switch_table(joints, switches) -> dict:
    from gmd_ros.planning.continuation import switch_figures

    rows = [switch_figures(joints[:s + 1], joints[s:]) for s in switches]
    out = {k: float(max(r[k] for r in rows)) if rows else float("nan") for k in ("fastest_joint", "peak_yaw_rate",
                                                                                  "foot_slide", "root_jump")}
    out["switches"] = len(rows)
    over = [{k: round(v, 3) for k, v in r.items()} for r in rows if any(r[k] > v for k, v in LIMITS.items())]
    out["over_limits"] = len(over)
    if over:
        out["worst"] = over[:3]
    return out


def collisions(joints, root, sdf) -> int:
    from gmd_ros.planning.continuation import first_blocked_frame
    from gmd_ros.types import MotionResult, Status

    r = MotionResult(Status.OK, "", joints=joints.astype(np.float32), root=root.astype(np.float32))
    n, start = 0, 0
    while True:
        b = first_blocked_frame(r, sdf, 0.0, 0.03, start)
        if b is None:
            return n
        n, start = n + 1, b + 1


def free_points(grid, sdf, clearance=0.6, within=40.0):
    """Cell centres at least ``clearance`` from every obstacle and the map's edge, within ``within``
    metres of the map's origin corner (a region the size of a building on larger maps)."""
    free = np.argwhere(sdf.values >= clearance - sdf.inflation)
    o, res = grid.origin, grid.resolution
    xy = np.stack([o.x + (free[:, 1] + 0.5) * res, o.y + (free[:, 0] + 0.5) * res], -1)
    xy = xy[(np.abs(xy - [o.x, o.y]) < within).all(-1)]
    return xy[sdf.query_np(xy) >= clearance - sdf.inflation]


def connected(sdf, a, b) -> bool:
    from gmd_ros.route import route_graph

    return route_graph(sdf).connected(a, b)


# ---------------------------------------------------------------------------------------- scenarios
def moving_goal(client, grid, rng, seconds=20.0, every=2.0) -> dict:
    """A goal moved every ``every`` s for ``seconds``; the body must follow without stopping."""
    from gmd_ros.maps import sdf_from_grid
    from gmd_ros.types import Pose2D

    sdf = sdf_from_grid(grid)
    pts = free_points(grid, sdf)
    a = pts[rng.integers(len(pts))]
    goals, cur, heading = [], a, None
    while len(goals) < int(seconds / every) + 1:  # a goal that walks about: 2-4 m on, within 90 deg of its last step
        b = pts[rng.integers(len(pts))]
        d = float(np.linalg.norm(b - cur))
        step = math.atan2(b[1] - cur[1], b[0] - cur[0])
        ahead = heading is None or abs(math.remainder(step - heading, 2 * math.pi)) <= math.pi / 2
        if (3.0 if not goals else 2.0) <= d <= 4.0 + 2.0 * (not goals) and ahead and connected(sdf, cur, b):
            goals.append(Pose2D(float(b[0]), float(b[1]), step))
            cur, heading = b, step
    client.plans.clear()
    res = client.plan(Pose2D(float(a[0]), float(a[1]), 0.0), goals[0])
    assert res.success, res.error_msg
    t_first = client.now()
    for k, g in enumerate(goals[1:], 1):
        while client.now() < t_first + k * every:
            time.sleep(0.01)
        client.goal(g)
    last = goals[-1]
    client.wait(lambda: len(switch_times(client.plans)) >= len(goals), 30.0)
    time.sleep(2.0)  # the rest of a plan in segments follows the segments it switched on
    end = client.plans[-1]["t0"] + len(client.plans[-1]["joints"]) / FPS
    client.wait(lambda: client.now() > end + 0.3 and len(client.plans) >= len(goals), 60.0)
    joints, root, times, switches = played(list(client.plans))
    speed = np.linalg.norm(np.diff(root[:, :2], axis=0), axis=-1) * FPS
    moving = (times[1:] >= times[0] + 1.0) & (times[1:] <= t_first + seconds)  # after the first second
    win = max(1, FPS // 2)
    smooth = np.convolve(speed[moving], np.ones(win) / win, mode="valid") if moving.sum() > win else np.zeros(0)
    slow = float(smooth.min()) if len(smooth) else float("nan")
    slow_at = float(times[1:][moving][int(np.argmin(smooth))] - times[0]) if len(smooth) else float("nan")
    out = {"goals": len(goals), "plans": len(switch_times(client.plans)), **switch_table(joints, switches),
           "slowest_half_second_m_s": slow, "slowest_at_s": slow_at,
           "half_seconds_below_0.3_m_s": int((smooth[::win] < 0.3).sum()), "collisions": collisions(joints, root, sdf),
           "end_to_last_goal_m": float(np.hypot(root[-1, 0] - last.x, root[-1, 1] - last.y)),
           "planning_time_p90": float(np.percentile([p["planning_time"] for p in switch_times(client.plans)], 90))}
    return out


def drop_obstacle(client, grid, rng, wall=False) -> dict:
    """A walk to a far goal; then a box (or a wall across the map) on the path ahead."""
    from gmd_ros.maps import OccupancyGrid, sdf_from_grid
    from gmd_ros.types import Pose2D

    sdf = sdf_from_grid(grid)
    pts = free_points(grid, sdf, 0.8)
    for _ in range(10000):
        a, b = pts[rng.integers(len(pts))], pts[rng.integers(len(pts))]
        if 7.0 <= np.linalg.norm(b - a) <= 10.0 and connected(sdf, a, b):
            break
    client.plans.clear()
    client.status.clear()
    res = client.plan(Pose2D(float(a[0]), float(a[1]), math.atan2(b[1] - a[1], b[0] - a[0])), Pose2D(float(b[0]), float(b[1]), 0.0))
    assert res.success, res.error_msg
    client.wait(lambda: len(client.plans) == 1, 10.0)
    first = client.plans[0]
    time.sleep(1.0)
    t = client.now()
    k = min(int((t - first["t0"]) * FPS) + int(3.5 * FPS), len(first["root"]) - 1)  # 3.5 s ahead of the body
    c = first["root"][k, :2]
    arr = grid.as_array().copy()
    res_m, o = grid.resolution, grid.origin
    ci, cj = int((c[0] - o.x) / res_m), int((c[1] - o.y) / res_m)
    h = int(0.4 / res_m)
    if wall:  # across the whole map, through the path point, perpendicular to the walk's direction
        d = first["root"][min(k + 1, len(first["root"]) - 1), :2] - first["root"][k - 1, :2]
        if abs(d[0]) > abs(d[1]):
            arr[:, ci - 3:ci + 3] = 100
        else:
            arr[cj - 3:cj + 3, :] = 100
    else:
        arr[cj - h:cj + h, ci - h:ci + h] = 100
    new = OccupancyGrid.from_array(arr, res_m, grid.origin)
    t_map = client.publish_map(new)
    new_sdf = sdf_from_grid(new, previous=sdf)  # the bench's own copy, for its collision count
    ok = client.wait(lambda: any(p["t0"] > t_map for p in client.plans[1:]), 30.0)
    switch = next((p for p in client.plans[1:] if p["t0"] > t_map), None)
    out = {"obstacle_frames_ahead": k - int((t_map - first["t0"]) * FPS), "switched": bool(ok),
           "first_plan_frames": len(first["root"]), "first_plan_age_s": t_map - first["t0"]}
    if switch is not None:
        end = switch["t0"] + len(switch["joints"]) / FPS
        client.wait(lambda: client.now() > min(end, switch["t0"] + 3.0), 30.0)
        joints, root, times, switches = played([p for p in client.plans if p["t0"] <= switch["t0"]])
        after = times >= t_map
        out.update({"reaction_s": switch["t0"] - t_map, "planning_time_s": switch["planning_time"],
                    "received_after_s": switch["received"] - t_map,
                    "collisions_after_update": collisions(joints[after], root[after], new_sdf),
                    **switch_table(joints, switches[-1:])})
        if wall:
            out["end_speed_m_s"] = float(np.linalg.norm(switch["root"][-1, :2] - switch["root"][-2, :2]) * FPS)
            out["stop_clearance_m"] = float(new_sdf.query_np(switch["root"][-1:, :2])[0])
    out["status"] = [s for _, s in client.status][-1:] or [""]
    client.publish_map(grid)  # the map as it was, for the next scenario
    time.sleep(0.5)
    return out


# A playback listener in a process of its own, doing nothing else: it writes the receive time and
# stamp of every gmd/playback frame, and the wall time and length of every wake-up of its own
# frame-period timer later than two periods.  Its frames are the node's publishing, free of the
# bench client's own pauses (the node's writer keeps 10 frames: a reader away longer misses some);
# a late frame its own late wake-ups share is the machine's stall (the VM or the host).
LISTENER = """
import sys, time
import rclpy
import rclpy.executors
from visualization_msgs.msg import MarkerArray
ns, path, period = sys.argv[1], sys.argv[2], 1.0 / float(sys.argv[3])
rclpy.init()
node = rclpy.create_node("playback_listener", namespace=ns)
clock, out, prev = node.get_clock(), open(path, "w", buffering=1), [time.monotonic()]

def on_frame(msg):
    st = msg.markers[0].header.stamp
    out.write(f"frame {clock.now().nanoseconds * 1e-9:.4f} {st.sec + st.nanosec * 1e-9:.4f}\\n")

def tick():
    now = time.monotonic()
    if now - prev[0] > 2.0 * period + 1e-3:
        out.write(f"tick {time.time():.4f} {now - prev[0]:.4f}\\n")
    prev[0] = now

node.create_subscription(MarkerArray, "gmd/playback", on_frame, 50)
node.create_timer(period, tick)
try:
    rclpy.spin(node)
except (KeyboardInterrupt, rclpy.executors.ExternalShutdownException):  # terminated: the record is written
    pass
"""


def listen(ns: str):
    """Start the playback listener for namespace ``ns``: ``(process, path of its record)``."""
    fd, path = tempfile.mkstemp(prefix="gmd_playback_", suffix=".txt")
    os.close(fd)
    return subprocess.Popen([sys.executable, "-c", LISTENER, ns, path, str(FPS)]), path


def listened(proc, path: str) -> tuple:
    """Stop the listener: ``(frames (N, 2): receive time, stamp; late wake-ups (M, 2): wall time, gap)``."""
    proc.terminate()
    proc.wait(10.0)
    with open(path) as f:
        rows = [line.split() for line in f if line.strip()]
    os.unlink(path)
    pick = lambda kind: np.array([[float(a), float(b)] for k, a, b in rows if k == kind]).reshape(-1, 2)  # noqa: E731
    return pick("frame"), pick("tick")


def late_frames(playback: np.ndarray, events: dict, near: float = 0.25) -> dict:
    """The playback frames (rows of receive time, stamp) whose stamp follows the one before by more
    than two frame periods: how many; for each event kind (``events``: name -> times, e.g. the
    listener's late wake-ups, whose stall is the machine's, and the plans' arrivals) how many
    gaps (from the frame before, widened by ``near`` s each side) hold one; and per late frame its
    stamp, gap and the signed time from its gap's start to the nearest event of each kind."""
    if len(playback) < 2:
        return {"late": 0, **{f"holding_{k}": 0 for k in events}, "frames": []}
    late = np.flatnonzero(np.diff(playback[:, 1]) > 2.0 / FPS + 1e-3) + 1
    out = {"late": int(len(late))}
    for k, ts in events.items():
        ts = np.asarray(ts, float)
        out[f"holding_{k}"] = int(sum(bool(((ts >= playback[i - 1, 1] - near) & (ts <= playback[i, 1] + near)).any())
                                      for i in late))
    out["frames"] = [{"stamp": round(float(playback[i, 1]), 3), "gap_s": round(float(playback[i, 1] - playback[i - 1, 1]), 3),
                      **{f"to_{k}_s": (round(float(np.asarray(ts)[np.argmin(np.abs(np.asarray(ts) - playback[i - 1, 1]))]
                                                   - playback[i - 1, 1]), 3) if len(ts) else None)
                         for k, ts in events.items()}} for i in late]
    return out


def sustained(client, proc, grid, rng, minutes: float) -> dict:
    """replan_rate 1 Hz for ``minutes``, a new goal every 10 s: replan latency, playback (as the
    listener process hears it, and as the client does), memory."""
    import psutil

    from gmd_ros.maps import sdf_from_grid
    from gmd_ros.types import Pose2D

    sdf = sdf_from_grid(grid)
    pts = free_points(grid, sdf)
    client.plans.clear()
    client.playback.clear()
    def next_goal_from(cur):
        for _ in range(10000):
            b = pts[rng.integers(len(pts))]
            if 4.0 <= np.linalg.norm(b - cur) <= 8.0 and connected(sdf, cur, b):
                return b, Pose2D(float(b[0]), float(b[1]), float(rng.uniform(-math.pi, math.pi)))
        raise RuntimeError("no goal found")

    start = pts[rng.integers(len(pts))]
    cur, goal = next_goal_from(start)
    res = client.plan(Pose2D(float(start[0]), float(start[1]), 0.0), goal)
    assert res.success, res.error_msg
    t_end = client.now() + 60.0 * minutes
    rss, goal_times = [], []
    next_goal = client.now() + 10.0
    listener, record = listen(client.node.get_namespace())
    try:
        while client.now() < t_end:
            if client.now() >= next_goal:
                cur, goal = next_goal_from(cur)
                goal_times.append(client.goal(goal))
                next_goal += 10.0
            rss.append((client.now(), psutil.Process(proc.pid).memory_info().rss / 2 ** 20))
            time.sleep(1.0)
    finally:
        heard, ticks = listened(listener, record)
    plans = list(client.plans)
    joints, root, times, switches = played(plans)
    pb = np.array(client.playback).reshape(-1, 2)
    gap_max = lambda rows: float(np.diff(rows[:, 1]).max()) if len(rows) > 1 else float("nan")  # noqa: E731
    lag_p99 = lambda rows: float(np.percentile(rows[:, 0] - rows[:, 1], 99)) if len(rows) else float("nan")  # noqa: E731
    late = late_frames(heard, {"listener": ticks[:, 0], "plan": [p["received"] for p in plans],
                               "switch": [p["t0"] for p in plans], "goal": goal_times})
    late_here = late_frames(pb, {})["late"]
    t_rss = np.array(rss)
    base = t_rss[t_rss[:, 0] >= t_rss[0, 0] + 60.0] if (t_rss[:, 0] >= t_rss[0, 0] + 60.0).any() else t_rss
    periodic = [s for _, s in client.status]
    log = node_log(proc)
    first = switch_times(plans)
    return {"minutes": minutes, "plans": len(first), "messages": len(plans),
            "planning_time_p50": float(np.percentile([p["planning_time"] for p in first], 50)),
            "planning_time_p90": float(np.percentile([p["planning_time"] for p in first], 90)),
            "playback_frames_heard": int(len(heard)), "playback_frame_gap_max_s": gap_max(heard),
            "playback_frames_late": late["late"],
            "late_frames_the_listener_shares": late["holding_listener"], "late_frames_at_a_plan": late["holding_plan"],
            "late_frames_at_a_switch": late["holding_switch"], "late_frames_at_a_goal": late["holding_goal"],
            "late_frame_list": late["frames"][:20], "listener_late_wakeups": int(len(ticks)),
            "listener_gap_max_s": float(ticks[:, 1].max()) if len(ticks) else 0.0,
            "playback_frames_at_the_client": int(len(pb)), "playback_frames_late_at_the_client": late_here,
            "playback_frame_gap_max_at_the_client_s": gap_max(pb),
            "playback_receive_lag_p99_s": lag_p99(heard), "playback_receive_lag_p99_at_the_client_s": lag_p99(pb),
            "rss_after_1_min_mb": float(base[0, 1]), "rss_end_mb": float(t_rss[-1, 1]),
            "rss_growth_mb": float(t_rss[-1, 1] - base[0, 1]), **switch_table(joints, switches),
            "collisions": collisions(joints, root, sdf), "status_messages": len(periodic),
            "late_switches": sum(p["costs"].get("switch.late_frames", 0) > 0 for p in first),
            "planned_again_too_late": log.count("too late to take over")}


def big_map(tile, size_m=200.0):
    """A ``size_m`` square map tiled from ``tile`` (an OccupancyGrid)."""
    from gmd_ros.maps import OccupancyGrid

    n = int(round(size_m / tile.resolution))
    a = tile.as_array()
    reps = (-(-n // a.shape[0]), -(-n // a.shape[1]))
    return OccupancyGrid.from_array(np.tile(a, reps)[:n, :n], tile.resolution, tile.origin)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=11, help="map and goal seed (0-10 were used while building)")
    ap.add_argument("--minutes", type=float, default=5.0, help="length of the sustained 1 Hz run (0: skip)")
    ap.add_argument("--skip-big", action="store_true", help="leave out the 200 m x 200 m map")
    ap.add_argument("--json", default="")
    args = ap.parse_args(argv)

    import machine
    from map_suite import make_map

    os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(101, 200)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    print(machine.describe())
    rng = np.random.default_rng(args.seed)
    grid = make_map("warehouse", 7000 + args.seed)
    results = {"machine": machine.describe(), "seed": args.seed}
    ns = f"/replan_bench{os.getpid()}"
    proc = start_node(ns)
    client = Client(ns)
    try:
        wait_ready(proc)
        client.publish_map(grid)
        client.wait(lambda: "SDF in" in node_log(proc), 30.0)
        print(f"map {grid.size_m[0]:.0f} x {grid.size_m[1]:.0f} m")
        results["moving_goal"] = r = moving_goal(client, grid, rng)
        print("moving goal:", json.dumps(r))
        results["obstacle_25m"] = r = drop_obstacle(client, grid, rng)
        print("obstacle, 25 m map:", json.dumps(r))
        results["wall_25m"] = r = drop_obstacle(client, grid, rng, wall=True)
        print("no way round, 25 m map:", json.dumps(r))
        if not args.skip_big:
            big = big_map(grid)
            t = time.perf_counter()
            client.publish_map(big)
            client.wait(lambda: node_log(proc).count("4000x4000") >= 1, 120.0)
            print(f"200 m map converted ({time.perf_counter() - t:.1f} s to the node's log line)")
            results["obstacle_200m"] = r = drop_obstacle(client, big, rng)
            print("obstacle, 200 m map:", json.dumps(r))
            sdf_lines = [ln for ln in node_log(proc).splitlines() if "4000x4000" in ln]
            print("node:", *sdf_lines[-3:], sep="\n  ")
            client.publish_map(grid)
            time.sleep(1.0)
    finally:
        client.close()
        stop_node(proc)
    if args.minutes > 0:
        proc = start_node(ns, replan_rate=1.0)
        client = Client(ns)
        try:
            wait_ready(proc)
            client.publish_map(grid)
            client.wait(lambda: "SDF in" in node_log(proc), 30.0)
            results["sustained_1hz"] = r = sustained(client, proc, grid, rng, args.minutes)
            print("sustained 1 Hz:", json.dumps(r))
        finally:
            client.close()
            stop_node(proc)
    if args.json:
        with open(args.json, "w") as f:
            json.dump(results, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
