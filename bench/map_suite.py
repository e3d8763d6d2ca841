"""Map suite: building-like maps, seeded start/goal pairs, and the plan figures measured on the raw grid.

    python bench/map_suite.py make [--out bench/maps] [--seed 0]         # write the suite's maps
    python bench/map_suite.py run [--maps bench/maps] [--pair-seed 0] [--short 20] [--long 10]
                                  [--heldout-maps 0] [--candidates 4] [--json out.json]

The maps (map_server format, 0.05 m cells; occupied 100, free 0, unknown -1 outside the building):
* ``warehouse``: rows of long racks (0.9 m deep) with aisles 1.0-1.5 m wide, gaps under 1 m between
  rack segments, one rack reaching almost across the hall (goals behind it need a long way round), pallets;
* ``office``: a 1.5 m corridor (dead ends at both walls) with rooms on both sides behind 0.9 m
  doorways, furniture, and one room without a door (a region no route reaches);
* ``hall``: a pillar grid with L-shaped partitions and a dead end;
* ``apartment``: rooms joined by 0.8-1.0 m doorways, furniture along the walls;
plus ``tb3_sandbox`` (Nav2's sandbox, the project's map) when it is found.
``--heldout-maps N`` adds N more maps of each kind drawn with other seeds (never committed).

Pairs: start and goal in free space at least 0.4 m from any obstacle or unknown cell, 2-6 m
("short") or 10-30 m ("long") apart in a straight line; the start faces the goal +-60 deg and the
goal yaw is the start-goal bearing +-60 deg. Requests use the node's defaults (``default_text``,
4 candidates, duration 6 s; the planner extends it or plans in segments).

Figures per map and pair class (all on the raw grid, occupied and unknown cells as obstacles):
OK share; collisions of OK plans (any joint's horizontal position in an obstacle cell, or the root
closer than the body radius to one); goal reached within 5 cm; heading error (median, p90); speed
bursts (max root speed > 1.25x the plan's own p90 speed); NO_VALID_PLAN where a route exists
(connectivity of the free space eroded by the body radius); latency (median, p90); the delivered
body's peak yaw rate, fastest joint and bone-length spread (:mod:`gmd_ros.motion.plausibility`).
"""
from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass

import numpy as np

ROOT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
sys.path.insert(0, ROOT)

from gmd_ros import frames, plan_checks  # noqa: E402
from gmd_ros.motion import plausibility  # noqa: E402
from gmd_ros.motion.metrics import heading_error  # noqa: E402
from gmd_ros.maps import OccupancyGrid, SignedDistanceField, load_map  # noqa: E402
from gmd_ros.types import MotionRequest, Pose2D, Status  # noqa: E402

RES = 0.05
OCC, FREE, UNKNOWN = 100, 0, -1
KINDS = ("warehouse", "office", "hall", "apartment")
SHARED_MAP = os.path.join(ROOT, "..", "shared", "maps", "tb3_sandbox.yaml")
PACKAGE_MAP = os.path.join(ROOT, "maps", "tb3_sandbox.yaml")


# ============================================================================ drawing
class Canvas:
    """An occupancy array in metres: ``box(x0, y0, x1, y1, value)`` fills a rectangle."""

    def __init__(self, w_m: float, h_m: float, margin: float = 1.0):
        self.margin = margin
        self.a = np.full((int(round((h_m + 2 * margin) / RES)), int(round((w_m + 2 * margin) / RES))),
                         UNKNOWN, np.int8)
        self.w, self.h = w_m, h_m

    def box(self, x0, y0, x1, y1, value=OCC):
        c = lambda v: int(round((v + self.margin) / RES))  # noqa: E731
        self.a[c(min(y0, y1)):c(max(y0, y1)), c(min(x0, x1)):c(max(x0, x1))] = value

    def disc(self, cx, cy, r, value=OCC):
        yy, xx = np.mgrid[0:self.a.shape[0], 0:self.a.shape[1]]
        px, py = (xx + 0.5) * RES - self.margin, (yy + 0.5) * RES - self.margin
        self.a[(px - cx) ** 2 + (py - cy) ** 2 < r * r] = value

    def hall(self, wall=0.15):
        """Free interior, walls around, unknown outside."""
        self.box(-wall, -wall, self.w + wall, self.h + wall, OCC)
        self.box(0, 0, self.w, self.h, FREE)

    def wall_x(self, y, x0, x1, doors=(), t=0.12):
        """A wall along x at height y from x0 to x1 with door openings [(xa, xb), ...]."""
        cuts = sorted(doors)
        xs = [x0] + [v for d in cuts for v in d] + [x1]
        for a, b in zip(xs[0::2], xs[1::2]):
            self.box(a, y - t / 2, b, y + t / 2)

    def wall_y(self, x, y0, y1, doors=(), t=0.12):
        cuts = sorted(doors)
        ys = [y0] + [v for d in cuts for v in d] + [y1]
        for a, b in zip(ys[0::2], ys[1::2]):
            self.box(x - t / 2, a, x + t / 2, b)

    def grid(self) -> OccupancyGrid:
        return OccupancyGrid.from_array(self.a, RES, Pose2D(-self.margin, -self.margin, 0.0))


def warehouse(rng) -> OccupancyGrid:
    c = Canvas(34.0, 22.0)
    c.hall()
    y = 2.5
    long_row = int(rng.integers(1, 4))
    row = 0
    while y < c.h - 3.0:
        if row == long_row:  # a rack almost across the hall: the way round is at its far end
            c.box(0.0, y, c.w - 1.4, y + 0.9)
        else:
            x = rng.uniform(1.2, 2.0)
            while x < c.w - 2.0:
                length = rng.uniform(6.0, 12.0)
                c.box(x, y, min(x + length, c.w - 1.2), y + 0.9)
                x += length + rng.uniform(0.6, 0.95)  # a gap under 1 m
        y += 0.9 + rng.uniform(1.0, 1.5)
        row += 1
    for _ in range(int(rng.integers(3, 6))):  # pallets in the open strip along the top wall
        px = rng.uniform(1.0, c.w - 2.0)
        c.box(px, c.h - 1.6, px + rng.uniform(0.8, 1.2), c.h - 0.8)
    return c.grid()


def office(rng) -> OccupancyGrid:
    c = Canvas(32.0, 18.0)
    c.hall()
    cy0, cy1 = 8.25, 9.75  # the corridor, 1.5 m wide
    x = 0.0
    closed = int(rng.integers(1, 5))
    k = 0
    while x < c.w - 3.5:
        w = min(rng.uniform(3.5, 6.0), c.w - x)
        for side, (ya, yb) in enumerate(((0.0, cy0), (cy1, c.h))):
            c.wall_y(x + w, ya, yb)
            door = rng.uniform(x + 0.5, x + w - 1.4)
            wall_y = cy0 if side == 0 else cy1
            doors = () if (k == closed and side == 1) else ((door, door + 0.9),)
            c.wall_x(wall_y, x, x + w, doors)
            # furniture: a desk against the outer wall
            fy = 0.2 if side == 0 else c.h - 1.0
            fx = rng.uniform(x + 0.4, x + max(w - 2.0, 0.5))
            c.box(fx, fy, fx + 1.4, fy + 0.8)
        x += w
        k += 1
    return c.grid()


def hall(rng) -> OccupancyGrid:
    c = Canvas(26.0, 18.0)
    c.hall()
    step = rng.uniform(2.6, 3.4)
    for px in np.arange(step, c.w - 1.0, step):
        for py in np.arange(step, c.h - 1.0, step):
            if rng.random() < 0.85:
                c.box(px - 0.2, py - 0.2, px + 0.2, py + 0.2)
    for _ in range(3):  # L-shaped partitions
        x0, y0 = rng.uniform(3.0, c.w - 8.0), rng.uniform(3.0, c.h - 6.0)
        c.wall_x(y0, x0, x0 + rng.uniform(3.0, 6.0), t=0.15)
        c.wall_y(x0, y0, y0 + rng.uniform(2.0, 4.0), t=0.15)
    # a dead end: a U of walls open to one side
    dx, dy = rng.uniform(2.0, c.w - 6.0), c.h - 3.2
    c.wall_x(dy, dx, dx + 4.0, t=0.15)
    c.wall_x(dy + 1.4, dx, dx + 4.0, t=0.15)
    c.wall_y(dx + 4.0, dy, dy + 1.4, t=0.15)
    return c.grid()


def apartment(rng) -> OccupancyGrid:
    c = Canvas(16.0, 12.0)
    c.hall()
    xs = [0.0, rng.uniform(4.5, 6.0), rng.uniform(9.5, 11.0), c.w]
    ys = [0.0, rng.uniform(5.0, 7.0), c.h]
    for x in xs[1:-1]:
        doors = [(y + (b - y) / 2 - 0.45, y + (b - y) / 2 + 0.45) for y, b in zip(ys[:-1], ys[1:])]
        c.wall_y(x, 0.0, c.h, doors)
    for y in ys[1:-1]:
        doors = []
        for a, b in zip(xs[:-1], xs[1:]):
            d = rng.uniform(a + 0.6, b - 1.6)
            doors.append((d, d + rng.uniform(0.8, 1.0)))
        c.wall_x(y, 0.0, c.w, doors)
    for a, b in zip(xs[:-1], xs[1:]):  # furniture against the outer walls
        for y_lo in (0.15, c.h - 0.75):
            if rng.random() < 0.8:
                fx = rng.uniform(a + 0.3, b - 1.8)
                c.box(fx, y_lo, fx + 1.5, y_lo + 0.6)
    return c.grid()


GENERATORS = {"warehouse": warehouse, "office": office, "hall": hall, "apartment": apartment}


def make_map(kind: str, seed: int) -> OccupancyGrid:
    return GENERATORS[kind](np.random.default_rng([seed, KINDS.index(kind)]))


def save_map(grid: OccupancyGrid, yaml_path: str) -> None:
    """map_server format: trinary PGM (free 254, occupied 0, unknown 205), top row first."""
    a = grid.as_array()[::-1]
    img = np.where(a < 0, 205, np.where(a >= 65, 0, 254)).astype(np.uint8)
    pgm = os.path.splitext(yaml_path)[0] + ".pgm"
    with open(pgm, "wb") as f:
        f.write(f"P5\n{img.shape[1]} {img.shape[0]}\n255\n".encode())
        f.write(img.tobytes())
    with open(yaml_path, "w") as f:
        f.write(f"image: {os.path.basename(pgm)}\nresolution: {grid.resolution:.6f}\n"
                f"origin: [{grid.origin.x:.6f}, {grid.origin.y:.6f}, {grid.origin.yaw:.6f}]\n"
                "negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\n")


# ============================================================================ pairs
def draw_pairs(grid: OccupancyGrid, n: int, dmin: float, dmax: float, seed: int,
               clearance: float = 0.4, yaw_spread: float = math.radians(60)):
    """``n`` (start, goal) poses: free, >= ``clearance`` from obstacles, dmin..dmax apart."""
    raw = SignedDistanceField.from_grid(grid)
    free = np.argwhere(raw.values >= clearance)
    rng = np.random.default_rng(seed)
    o = grid.origin
    xy = np.stack([o.x + (free[:, 1] + 0.5) * grid.resolution, o.y + (free[:, 0] + 0.5) * grid.resolution], -1)
    pairs = []
    for _ in range(200_000):
        if len(pairs) == n:
            break
        a, b = xy[rng.integers(len(xy))], xy[rng.integers(len(xy))]
        d = float(np.linalg.norm(b - a))
        if dmin <= d <= dmax:
            bearing = math.atan2(b[1] - a[1], b[0] - a[0])
            pairs.append((Pose2D(float(a[0]), float(a[1]), bearing + rng.uniform(-yaw_spread, yaw_spread)),
                          Pose2D(float(b[0]), float(b[1]), bearing + rng.uniform(-yaw_spread, yaw_spread))))
    return pairs


def route_exists(grid: OccupancyGrid, a: Pose2D, b: Pose2D, body_radius: float) -> bool:
    """Whether a and b lie in one connected region of free space eroded by the body radius."""
    from scipy import ndimage

    raw = SignedDistanceField.from_grid(grid)
    labels, _ = ndimage.label(raw.values > body_radius)
    (ia, ja), (ib, jb) = grid.cell_of([[a.x, a.y], [b.x, b.y]])
    return bool(labels[ja, ia] and labels[ja, ia] == labels[jb, ib])


# ============================================================================ running
@dataclass
class Row:
    map: str
    cls: str
    status: str
    seconds: float
    route: bool
    body_hits: int = 0
    min_root_clearance: float = float("nan")
    goal_error: float = float("nan")
    heading_error_deg: float = float("nan")
    burst: float = float("nan")
    duration: float = float("nan")
    peak_yaw_rate: float = float("nan")
    fastest_joint: float = float("nan")
    bone_length_std: float = float("nan")


def measure(row: Row, result, grid, raw, goal: Pose2D, body_radius: float) -> Row:
    if result.root.shape[0] == 0:
        return row
    row.body_hits = int(plan_checks.body_collisions(result.joints, grid).any(axis=1).sum())
    row.min_root_clearance = float(plan_checks.root_clearance(result.root[:, :2], grid, sdf=raw).min())
    row.goal_error = plan_checks.goal_error(result.root, goal)
    row.heading_error_deg = math.degrees(heading_error(float(result.root[-1, 2]), goal.yaw))
    row.burst = plan_checks.speed_burst(result.root[:, :2])
    row.duration = result.root.shape[0] / 20.0
    figs = plausibility.figures(frames.ros_to_hml(np.asarray(result.joints, np.float64)))
    row.peak_yaw_rate, row.fastest_joint, row.bone_length_std = (figs[k] for k in
                                                                 ("peak_yaw_rate", "fastest_joint", "bone_length_std"))
    return row


def run_pairs(planner, name, grid, pairs, cls, candidates, seed, text, printer=print):
    s = planner.settings
    radius = float(getattr(s, "body_radius", 0.25))
    sdf = SignedDistanceField.from_grid(grid, inflation=radius)
    raw = SignedDistanceField.from_grid(grid)
    rows = []
    for k, (a, b) in enumerate(pairs):
        req = MotionRequest(text=text, start=a, goal=b, duration=6.0, num_candidates=candidates,
                            seed=seed + k, use_goal_heading=True)
        t0 = time.perf_counter()
        r = planner.plan(req, sdf=sdf)
        row = Row(name, cls, Status(r.status).name, time.perf_counter() - t0, route_exists(grid, a, b, radius))
        rows.append(measure(row, r, grid, raw, b, radius))
        if printer and r.status != Status.OK:
            printer(f"  {name} {cls} #{k}: {row.status} route={row.route}: {r.message}")
    return rows


def summarize(rows, body_radius=0.25) -> dict:
    ok = [r for r in rows if r.status == "OK"]
    n = max(len(rows), 1)

    def pct(v, q):
        return float(np.percentile(v, q)) if len(v) else float("nan")
    collide = [r for r in ok if r.body_hits > 0 or r.min_root_clearance < body_radius]
    return dict(
        pairs=len(rows), ok_share=len(ok) / n,
        ok_colliding=len(collide), ok_body_hits=sum(r.body_hits > 0 for r in ok),
        ok_root_too_close=sum(r.min_root_clearance < body_radius for r in ok),
        reached_5cm=sum(r.goal_error <= 0.05 for r in ok) / max(len(ok), 1),
        heading_median_deg=pct([r.heading_error_deg for r in ok], 50),
        heading_p90_deg=pct([r.heading_error_deg for r in ok], 90),
        bursts=sum(r.burst > 1.25 for r in ok),
        no_plan_with_route=sum(r.status == "NO_VALID_PLAN" and r.route for r in rows),
        no_route=sum(not r.route for r in rows),
        latency_median=pct([r.seconds for r in rows], 50), latency_p90=pct([r.seconds for r in rows], 90),
        yaw_rate_max=max([r.peak_yaw_rate for r in ok], default=float("nan")),
        yaw_rate_over_5=sum(r.peak_yaw_rate > 5.0 for r in ok),
        fastest_joint_max=max([r.fastest_joint for r in ok], default=float("nan")),
        bone_std_max=max([r.bone_length_std for r in ok], default=float("nan")))


def _body(s: dict) -> str:
    return (f"body: peak yaw rate max {s['yaw_rate_max']:.2f} rad/s ({s['yaw_rate_over_5']} > 5), fastest joint max "
            f"{s['fastest_joint_max']:.1f} m/s, bone std max {100 * s['bone_std_max']:.2f} cm")


def suite_maps(maps_dir: str, heldout: int, seed: int):
    worlds = []
    for kind in KINDS:
        path = os.path.join(maps_dir, f"{kind}.yaml")
        worlds.append((kind, load_map(path) if os.path.isfile(path) else make_map(kind, seed)))
    for m in (PACKAGE_MAP, SHARED_MAP):
        if os.path.isfile(m):
            worlds.append(("tb3_sandbox", load_map(m)))
            break
    for h in range(heldout):
        worlds += [(f"{kind}-heldout{h + 1}", make_map(kind, seed + 1000 + h)) for kind in KINDS]
    return worlds


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = ap.add_subparsers(dest="cmd", required=True)
    mk = sub.add_parser("make")
    mk.add_argument("--out", default=os.path.join(ROOT, "bench", "maps"))
    mk.add_argument("--seed", type=int, default=0)
    rn = sub.add_parser("run")
    rn.add_argument("--maps", default=os.path.join(ROOT, "bench", "maps"))
    rn.add_argument("--map-seed", type=int, default=0)
    rn.add_argument("--pair-seed", type=int, default=0)
    rn.add_argument("--short", type=int, default=20)
    rn.add_argument("--long", type=int, default=10)
    rn.add_argument("--heldout-maps", type=int, default=0)
    rn.add_argument("--only", nargs="*", help="map names to run")
    rn.add_argument("--candidates", type=int, default=4)
    rn.add_argument("--text", default="a person walks forward")
    rn.add_argument("--threads", type=int, default=1)
    rn.add_argument("--json")
    args = ap.parse_args(argv)
    if args.cmd == "make":
        os.makedirs(args.out, exist_ok=True)
        for kind in KINDS:
            save_map(make_map(kind, args.seed), os.path.join(args.out, f"{kind}.yaml"))
            print(f"wrote {os.path.join(args.out, kind + '.yaml')}")
        return 0
    import torch

    from gmd_ros.planner import Planner

    torch.set_num_threads(args.threads)
    planner = Planner.from_default()
    report, all_rows = {}, []
    for name, grid in suite_maps(args.maps, args.heldout_maps, args.map_seed):
        if args.only and name not in args.only:
            continue
        for cls, (dmin, dmax, n) in (("short", (2.0, 6.0, args.short)), ("long", (10.0, 30.0, args.long))):
            if n == 0:
                continue
            pairs = draw_pairs(grid, n, dmin, dmax, seed=args.pair_seed * 7919 + len(report))
            if not pairs:
                print(f"{name} {cls}: no pairs fit on this map")
                continue
            rows = run_pairs(planner, name, grid, pairs, cls, args.candidates, args.pair_seed * 1000, args.text)
            s = summarize(rows)
            report[f"{name}/{cls}"] = s
            all_rows += rows
            print(f"{name:22s} {cls:5s} n={s['pairs']:3d} OK {100 * s['ok_share']:5.1f}%  "
                  f"OK-colliding {s['ok_colliding']} (body {s['ok_body_hits']}, root<r {s['ok_root_too_close']})  "
                  f"reached<=5cm {100 * s['reached_5cm']:5.1f}%  heading med/p90 {s['heading_median_deg']:.1f}/"
                  f"{s['heading_p90_deg']:.1f} deg  bursts {s['bursts']}  NO_VALID_PLAN with route "
                  f"{s['no_plan_with_route']} (no route {s['no_route']})  latency {s['latency_median']:.2f}/"
                  f"{s['latency_p90']:.2f} s  {_body(s)}", flush=True)
    for cls in ("short", "long"):
        rows = [r for r in all_rows if r.cls == cls]
        if rows:
            s = summarize(rows)
            report[f"all/{cls}"] = s
            print(f"ALL {cls}: n={s['pairs']} OK {100 * s['ok_share']:.1f}%  OK-colliding {s['ok_colliding']}  "
                  f"reached<=5cm {100 * s['reached_5cm']:.1f}%  heading p90 {s['heading_p90_deg']:.1f} deg  "
                  f"bursts {s['bursts']}  NO_VALID_PLAN with route {s['no_plan_with_route']}  "
                  f"latency median {s['latency_median']:.2f} s p90 {s['latency_p90']:.2f} s  {_body(s)}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(dict(summary=report, rows=[asdict(r) for r in all_rows]), f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
