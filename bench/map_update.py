#!/usr/bin/env python3
"""What a small map change costs on a large map, step by step, in-process (no node, no DDS peer).

The 200 m x 200 m map of ``bench/replanning.py`` (its 25 m warehouse at ``--seed`` tiled to 4000 x
4000 cells at 5 cm), its SDF and route graph made once; then ``--repeats`` times a 0.8 m box (as
``drop_obstacle`` drops it) on a free spot, each update made from the previous field, as the node
makes them.  Per step, the median over the repeats (ms):

* **deserialize**: rclpy turning the serialized ``nav_msgs/OccupancyGrid`` into the message the
  map callback gets (the subscription does this before ``_on_map`` runs);
* **grid_from_msg**: the message -> :class:`~gmd_ros.maps.OccupancyGrid` (validation included);
* **sdf update**: ``sdf_from_grid(grid, settings, previous)``, what the node logs as "SDF updated";
* **blocked check**: ``first_blocked_frame`` of a 6 s walk through the box (``on_new_map``, before
  the replan is queued; the replan's own first step does it again);
* **route graph** / **route**: the planner's first route on the new field (``route_graph``: the
  previous graph with the changed weights; ``plan_route``: its labels and one search);
* **first query f32** / **first query f64**: the first ``query`` (float32 points: guidance, the
  checks) and ``query_np`` (float64: free runs, cut points) on the new field;
* **publish_sdf**: the node's ``PlanOutputs.publish_sdf`` on a real publisher (no subscriber)
  (``publish_sdf`` is on by default, config/gmd.yaml; it runs on the map callback's thread after
  the replan is queued, so it competes with the replan's start for the CPU).

* **node _on_map**: the node's own map callback (a :class:`~gmd_ros.ros.node.GmdPlannerNode` on
  a planner stand-in, node defaults, nothing playing, so no blocked check) on the same messages:
  grid_from_msg + sdf update + its log line + publish_sdf.

"map callback" sums deserialize .. blocked check + publish_sdf (the callback's thread); "replan
start" sums route graph .. first query f64 (the replan's own first steps on the worker).  The CPU,
its load average before and after, and the machine's memory are printed beside the figures: on a
loaded 2-core machine every figure is larger.

    . ./env.sh && nice -n 10 env OMP_NUM_THREADS=1 python bench/map_update.py [--repeats 5] [--seed 11]
"""
from __future__ import annotations

import argparse
import functools
import json
import os
import random
import statistics
import time

import _paths  # noqa: E402,F401 -- sys.path and HF_HUB_OFFLINE before the imports below

import numpy as np  # noqa: E402

print = functools.partial(print, flush=True)  # noqa: A001

STEPS = ("deserialize", "grid_from_msg", "sdf update", "blocked check", "publish_sdf", "route graph", "route", "first query f32", "first query f64",
         "node _on_map")
CALLBACK = ("deserialize", "grid_from_msg", "sdf update", "blocked check", "publish_sdf")
REPLAN = ("route graph", "route", "first query f32", "first query f64")


def _ms(fn):
    t = time.perf_counter()
    out = fn()
    return out, (time.perf_counter() - t) * 1e3


def walk_through(c, direction, frames=120, speed=1.3):
    """A straight 6 s walk whose frame 70 is at ``c`` (root and 22 joints around it), as a MotionResult."""
    from gmd_ros.types import MotionResult, Status

    d = np.asarray(direction, np.float64) / np.linalg.norm(direction)
    s = (np.arange(frames) - 70) * speed / 20.0
    xy = np.asarray(c, np.float64) + s[:, None] * d
    root = np.concatenate([xy, np.full((frames, 1), np.arctan2(d[1], d[0]))], -1).astype(np.float32)
    rng = np.random.default_rng(0)
    joints = np.concatenate([xy[:, None] + rng.uniform(-0.2, 0.2, (frames, 22, 2)),
                             rng.uniform(0.0, 1.7, (frames, 22, 1))], -1).astype(np.float32)
    return MotionResult(Status.OK, "", joints=joints, root=root)


def route_ends(sdf, c, rng):
    """Two free points 3-6 m from ``c`` on either side of it, connected on ``sdf``'s route graph."""
    from gmd_ros.route import route_graph

    g = route_graph(sdf)
    ij = np.argwhere(sdf.values > 0.3)
    xy = np.stack([sdf.origin.x + (ij[:, 1] + 0.5) * sdf.resolution, sdf.origin.y + (ij[:, 0] + 0.5) * sdf.resolution], -1)
    d = np.linalg.norm(xy - c, axis=-1)
    near = xy[(d > 3.0) & (d < 6.0)]
    for _ in range(1000):
        a, b = near[rng.integers(len(near))], near[rng.integers(len(near))]
        if np.dot(a - c, b - c) < 0 and g.connected(a, b):
            return a, b
    raise RuntimeError(f"no connected points around {c}")


class StandIn:
    """A planner stand-in for the node (its settings the defaults; every plan fails at once)."""

    def __init__(self, traj_model=None, motion_model=None, settings=None):
        from gmd_ros.planning.settings import PlannerSettings

        self.traj_model, self.motion_model = traj_model, motion_model
        self.settings = settings or PlannerSettings()

    def plan(self, request, sdf=None, progress=None, should_cancel=None, on_segment=None):
        from gmd_ros.types import MotionResult, Status

        return MotionResult(Status.NO_VALID_PLAN, "stand-in")


def node_callbacks(ctx, first: bytes, raws: list, gap: float) -> list:
    """The node's whole map callback (``_on_map``, node defaults, nothing playing) on the serialized
    maps ``raws`` after ``first`` (converted whole, not counted; nor is the first of ``raws``), ms."""
    from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
    from rclpy.serialization import deserialize_message

    from gmd_ros.ros.node import GmdPlannerNode

    node = GmdPlannerNode(planner=StandIn(), context=ctx, namespace=f"/map_update_node{os.getpid()}")
    out = []
    try:
        node._on_map(deserialize_message(first, OccupancyGridMsg))
        for raw in raws:
            msg = deserialize_message(raw, OccupancyGridMsg)
            time.sleep(gap)
            _r, ms = _ms(lambda: node._on_map(msg))
            out.append(ms)
            del msg
    finally:
        node.begin_shutdown()
        node.destroy_node()
    return out[1:]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seed", type=int, default=11, help="the 25 m warehouse's seed (bench/replanning.py's)")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--size", type=float, default=200.0, help="map side (m)")
    ap.add_argument("--gap", type=float, default=3.0,
                    help="seconds of quiet before each update (a map comes now and then, not back to back)")
    ap.add_argument("--json", default="")
    args = ap.parse_args(argv)

    import machine
    import rclpy
    import torch
    from nav_msgs.msg import OccupancyGrid as OccupancyGridMsg
    from rclpy.serialization import deserialize_message, serialize_message

    from gmd_ros.maps import MapSettings, OccupancyGrid, sdf_from_grid
    from gmd_ros.planning import continuation as cont
    from gmd_ros.planning.settings import PlannerSettings
    from gmd_ros.route import plan_route, route_graph
    from gmd_ros.ros import convert
    from gmd_ros.ros.outputs import PlanOutputs
    from map_suite import make_map
    from replanning import big_map

    torch.set_num_threads(1)
    os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(101, 200)))
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    load0 = os.getloadavg()
    print(f"# {machine.describe()}; load average {load0[0]:.2f} {load0[1]:.2f} {load0[2]:.2f}; "
          f"torch {torch.__version__}, 1 thread")
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    node = rclpy.create_node("map_update_bench", namespace=f"/map_update_bench{os.getpid()}", context=ctx)
    outputs = PlanOutputs(node, "none", "map")
    stamp = node.get_clock().now().to_msg()

    tile = make_map("warehouse", 7000 + args.seed)
    # as the node has it: through a message (whose resolution is a float32)
    first = serialize_message(convert.grid_to_msg(big_map(tile, args.size), stamp))
    grid = convert.grid_from_msg(deserialize_message(first, OccupancyGridMsg))
    settings, sel = MapSettings(), PlannerSettings().selection
    body_margin = sel.body_margin if sel.whole_body else -float("inf")
    t = time.perf_counter()
    sdf = sdf_from_grid(grid, settings)
    route_graph(sdf)
    outputs.publish_sdf(sdf, stamp)
    print(f"# map {grid.width}x{grid.height} @ {grid.resolution:g} m: SDF, route graph and gmd/sdf made whole in "
          f"{time.perf_counter() - t:.1f} s")

    rng = np.random.default_rng(args.seed)
    res, o = grid.resolution, grid.origin
    free = np.argwhere(sdf.values[200:-200, 200:-200] > 1.5) + 200  # room for the walk around the box
    times = {k: [] for k in STEPS}
    spots = [free[rng.integers(len(free))] for _ in range(args.repeats + 1)]
    ends = [route_ends(sdf, (o.x + (ci + 0.5) * res, o.y + (cj + 0.5) * res), rng) for cj, ci in spots]
    current, raws = grid, []
    try:
        for rep in range(args.repeats + 1):  # the first round warms the code paths up, not counted
            cj, ci = spots[rep]
            c = (o.x + (ci + 0.5) * res, o.y + (cj + 0.5) * res)
            arr = current.as_array().copy()
            h = int(round(0.4 / res))  # a 0.8 m box, as drop_obstacle drops it
            arr[cj - h:cj + h, ci - h:ci + h] = 100
            new = OccupancyGrid.from_array(arr, res, o)
            raw = serialize_message(convert.grid_to_msg(new, stamp))
            raws.append(raw)
            del arr
            row = {}
            time.sleep(args.gap)
            msg, row["deserialize"] = _ms(lambda: deserialize_message(raw, OccupancyGridMsg))
            g, row["grid_from_msg"] = _ms(lambda: convert.grid_from_msg(msg))
            new_sdf, row["sdf update"] = _ms(lambda: sdf_from_grid(g, settings, sdf))
            walk = walk_through(c, rng.normal(size=2))
            blocked, row["blocked check"] = _ms(lambda: cont.first_blocked_frame(
                walk, new_sdf, sel.collision_margin, body_margin, 40))
            assert blocked is not None, "the walk through the box must be blocked"
            _p, row["publish_sdf"] = _ms(lambda: outputs.publish_sdf(new_sdf, stamp))
            _g, row["route graph"] = _ms(lambda: route_graph(new_sdf))
            a, b = ends[rep]
            _r, row["route"] = _ms(lambda: plan_route(new_sdf, [a, b]))
            pts = walk.root[:, :2].astype(np.float64)
            _q, row["first query f32"] = _ms(lambda: new_sdf.query(torch.as_tensor(pts, dtype=torch.float32)))
            _q, row["first query f64"] = _ms(lambda: new_sdf.query_np(pts))
            how = f"{new_sdf.changed_cells} cells changed" if new_sdf.previous is not None else "converted whole"
            print(f"# update {rep}{' (warm-up)' if rep == 0 else ''}: {how}; "
                  + ", ".join(f"{k} {v:.1f}" for k, v in row.items()))
            if rep:
                for k, v in row.items():
                    times[k].append(v)
            sdf, current = new_sdf, g
            del msg, raw, new
        del sdf, new_sdf, current, g, _g, _r
        times["node _on_map"] = node_callbacks(ctx, first, raws, args.gap)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=ctx)
    load1 = os.getloadavg()
    med = {k: statistics.median(v) for k, v in times.items()}
    print(f"\nmedian of {args.repeats} updates (ms), {grid.width}x{grid.height} cells:")
    for k in STEPS:
        print(f"  {k:<20} {med[k]:8.1f}")
    print(f"  {'= map callback':<20} {sum(med[k] for k in CALLBACK):8.1f}   ({' + '.join(CALLBACK)})")
    print(f"  {'= replan start':<20} {sum(med[k] for k in REPLAN):8.1f}   ({' + '.join(REPLAN)})")
    print(f"# load average after {load1[0]:.2f} {load1[1]:.2f} {load1[2]:.2f}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"machine": machine.describe(), "load": [load0, load1], "median_ms": med,
                       "all_ms": times}, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
