"""The global route: one grid search over the whole map before any sampling (no ROS import).

A :class:`RouteGraph` is built once per signed distance field: the 8-connected graph of the cells
whose inflated distance is positive (the root fits there), each step weighted by its length times
a clearance cost in the spirit of Nav2's inflation layer, ``1 + weight * exp(-d / decay)``, so that
routes keep to the middle of corridors and aisles.  :func:`plan_route` joins the start, the
keyframes and the goal by shortest paths on it and says why when a point cannot be reached.
A :class:`Route` then gives what the planner needs from it: its length (and so the duration at a
walking or running pace), points at arc lengths, and cut points for long goals where the route is
straight and open.
"""
from __future__ import annotations

import copy
import math
import re
import weakref
from dataclasses import dataclass
from typing import TYPE_CHECKING, Optional, Sequence

import numpy as np

from . import frames
from .cow import Versioned
from .types import PlanningError, Status

if TYPE_CHECKING:
    from .maps import DistanceMap

__all__ = ["RouteGraph", "Route", "plan_route", "pace_for_text", "route_graph", "ramp_speeds", "ramp_profile",
           "coast_steps", "retime", "free_run", "RAMP_SECONDS"]

# Walking and running paces (m/s) of the procedural data's speed categories (data/synth.py SPEEDS).
PACES = (("run", 3.0), ("sprint", 3.0), ("jog", 2.4), ("hurr", 1.8), ("fast", 1.8), ("quick", 1.8),
         ("brisk", 1.7), ("slow", 0.8), ("stroll", 0.8), ("leisure", 0.8), ("relax", 0.8),
         ("backward", 0.7), ("sideways", 0.5), ("sidestep", 0.5))
WALK_PACE = 1.3
RAMP_SECONDS = 0.6  # what a walk needs beyond length / pace to speed up at its start and slow down at its end


def pace_for_text(text: str) -> float:
    """The ground speed (m/s) a prompt asks for: its first pace word, else a walk (1.3 m/s)."""
    words = re.findall(r"[a-z]+", (text or "").lower())
    for w in words:
        for stem, pace in PACES:
            if w.startswith(stem):
                return pace
    return WALK_PACE


_NEIGHBOURS = ((-1, -1), (-1, 0), (-1, 1), (0, -1), (0, 1), (1, -1), (1, 0), (1, 1))  # (row, col) steps, in column order
SEARCH_BOUND = 4.0  # a route's first search is bounded by this many times the straight-line length
MAX_GRAPH_CELLS = 2_000_000  # larger maps are searched on every k-th cell (k the smallest that fits)


class RouteGraph:
    """The whole map's free cells as a weighted 8-connected graph (built once per SDF).

    A map of more than ``MAX_GRAPH_CELLS`` cells is searched on every ``step``-th cell in each
    direction (the selection still checks the plan on the full-resolution SDF).  Every cell keeps
    its 8 neighbour slots (the grid padded by a ring of blocked cells), a step into or out of a
    cell that is not free weighing infinity, so a newer map changes weights only
    (:meth:`updated`); the weights and cost factors of a large map are versions
    (:class:`~gmd_ros.cow.Versioned`) that an updated graph shares except where it changed."""

    def __init__(self, sdf: DistanceMap, cost_weight: float = 10.0, cost_decay: float = 0.15):
        from scipy.sparse import csr_matrix

        self.step = max(1, int(math.ceil(math.sqrt(sdf.values.size / MAX_GRAPH_CELLS))))
        self.sdf, self.cost_weight, self.cost_decay = sdf, cost_weight, cost_decay
        self.cell_size = sdf.resolution * self.step
        v = sdf.values[::self.step, ::self.step]
        self.h, self.w = v.shape
        self.free = v > 0.0
        self._pen = np.full((self.h + 2, self.w + 2), np.inf)  # the step cost factor; inf: not free
        self._set_pen(v, 0, self.h, 0, self.w)
        n, W = (self.h + 2) * (self.w + 2), self.w + 2
        offsets = np.array([dr * W + dc for dr, dc in _NEIGHBOURS])
        nodes = np.arange(n)
        self._weights = np.full((n, len(_NEIGHBOURS)), np.inf)
        self._set_weights(0, self.h + 2, 0, self.w + 2)
        cols = np.clip(nodes[:, None] + offsets[None], 0, n - 1).astype(np.int32)  # the ring's slots point inward
        self.graph = csr_matrix((self._weights.reshape(-1), cols.reshape(-1),
                                 np.arange(0, n * len(_NEIGHBOURS) + 1, len(_NEIGHBOURS))), shape=(n, n))
        self._pen_store = Versioned.of(self._pen)
        self._pen = self._pen_store.array
        self._adopt_weights(Versioned.of(self.graph.data.reshape(self.h + 2, self.w + 2, len(_NEIGHBOURS))))
        self._labels = None

    def _adopt_weights(self, store: Versioned) -> None:
        """Make ``store``'s array the matrix's weights (its own storage, which _set_weights writes)."""
        self.graph.data = store.array.reshape(-1)
        self._weights = self.graph.data.reshape(-1, len(_NEIGHBOURS))
        if not np.shares_memory(self._weights, store.array):  # pragma: no cover -- a reshape that copies
            store = Versioned(self._weights.reshape(store.array.shape))
        self._w_store = store

    def _set_pen(self, v: np.ndarray, r0: int, r1: int, c0: int, c1: int) -> None:
        """The cost factors of the (subsampled) cells r0:r1, c0:c1 from their values ``v``."""
        pen = 1.0 + self.cost_weight * np.exp(-np.maximum(v, 0.0) / self.cost_decay)
        self._pen[r0 + 1:r1 + 1, c0 + 1:c1 + 1] = np.where(v > 0.0, pen, np.inf)

    def _set_weights(self, r0: int, r1: int, c0: int, c1: int) -> None:
        """The weights of the steps out of the padded cells r0:r1, c0:c1 (the ring stays blocked)."""
        r0, c0 = max(r0, 1), max(c0, 1)
        r1, c1 = min(r1, self.h + 1), min(c1, self.w + 1)
        if r0 >= r1 or c0 >= c1:
            return
        W = self.w + 2
        here = self._pen[r0:r1, c0:c1]
        rows = (np.arange(r0, r1)[:, None] * W + np.arange(c0, c1)[None]).reshape(-1)
        for k, (dr, dc) in enumerate(_NEIGHBOURS):
            there = self._pen[r0 + dr:r1 + dr, c0 + dc:c1 + dc]
            self._weights[rows, k] = (0.5 * (here + there) * self.cell_size * math.hypot(dr, dc)).reshape(-1)

    def updated(self, sdf: DistanceMap, window: tuple) -> "RouteGraph":
        """The graph of ``sdf``, a newer field of the same map whose values changed only within
        ``window`` (r0, r1, c0, c1 full-resolution cells): a copy with those cells' weights set again."""
        from scipy.sparse import csr_matrix

        g = copy.copy(self)
        r0, r1, c0, c1 = (int(x) for x in window)
        s = self.step
        r0, c0 = r0 // s, c0 // s
        r1, c1 = min(-(-r1 // s), self.h), min(-(-c1 // s), self.w)
        # the steps stay: new versions of the cost factors and weights on the same structure, which
        # this graph keeps as they are (a plan may be searching it)
        g.sdf, g._labels = sdf, None
        g._pen_store = self._pen_store.derive((r0 + 1, r1 + 1, c0 + 1, c1 + 1))
        g._pen = g._pen_store.array
        old = self.graph
        g.graph = csr_matrix((old.data, old.indices, old.indptr), shape=old.shape)  # its data replaced next
        g._adopt_weights(self._w_store.derive((max(r0, 1), min(r1 + 2, self.h + 1),
                                               max(c0, 1), min(c1 + 2, self.w + 1))))
        v = sdf.values[r0 * s:r1 * s:s, c0 * s:c1 * s:s]
        g.free = self.free.copy()
        g.free[r0:r1, c0:c1] = v > 0.0
        g._set_pen(v, r0, r1, c0, c1)
        g._set_weights(r0, r1 + 2, c0, c1 + 2)  # the changed cells (padded +1) and the steps into them
        return g

    def cell(self, xy) -> tuple[int, int]:
        o = self.sdf.origin
        local = frames.map_to_local(np.asarray(xy, np.float64)[None], o.x, o.y, o.yaw)[0]
        i, j = np.floor(local / self.cell_size).astype(int)
        return int(np.clip(j, 0, self.h - 1)), int(np.clip(i, 0, self.w - 1))

    def node(self, cell: tuple) -> int:
        """The graph node of a (row, col) cell (nodes are the cells of the padded grid)."""
        return (cell[0] + 1) * (self.w + 2) + cell[1] + 1

    def cells(self, nodes: np.ndarray) -> tuple:
        """(rows, cols) of graph nodes."""
        return nodes // (self.w + 2) - 1, nodes % (self.w + 2) - 1

    def labels(self) -> np.ndarray:
        """Connected regions of the free cells (0 = not free)."""
        if self._labels is None:
            from scipy import ndimage

            self._labels, _ = ndimage.label(self.free, structure=np.ones((3, 3)))
        return self._labels

    def connected(self, a_xy, b_xy) -> bool:
        la, lb = self.labels()[self.cell(a_xy)], self.labels()[self.cell(b_xy)]
        return bool(la and la == lb)

    def shortest(self, a_xy, b_xy) -> Optional[np.ndarray]:
        """The cheapest polyline (N, 2), map frame, from a to b, or None if they are not connected."""
        from scipy.sparse.csgraph import dijkstra

        if not self.connected(a_xy, b_xy):
            return None
        sa, sb = self.cell(a_xy), self.cell(b_xy)
        ia, ib = self.node(sa), self.node(sb)
        # the search stops at a cost bound (SEARCH_BOUND x the straight line; the same path if the
        # goal lies within it), widened SEARCH_BOUND-fold while it does not, twice, before the whole
        # map: scipy's search holds the GIL (the playback timer waits), so it covers what it needs
        bound = SEARCH_BOUND * float(np.hypot(sa[0] - sb[0], sa[1] - sb[1]) + 2.0) * self.cell_size
        for limit in (bound, bound * SEARCH_BOUND, bound * SEARCH_BOUND ** 2, np.inf):
            _, pred = dijkstra(self.graph, indices=ia, return_predecessors=True, limit=limit)
            if pred[ib] >= 0 or ia == ib:
                break
        node, path = ib, []
        while node >= 0:
            path.append(node)
            node = pred[node]
        r, c = self.cells(np.array(path[::-1]))
        local = np.stack([(c * self.step + 0.5) * self.sdf.resolution, (r * self.step + 0.5) * self.sdf.resolution], -1)
        o = self.sdf.origin
        pts = frames.local_to_map(local, o.x, o.y, o.yaw)
        pts[0], pts[-1] = a_xy, b_xy
        return pts


_GRAPHS: "weakref.WeakKeyDictionary" = weakref.WeakKeyDictionary()


def route_graph(sdf: DistanceMap) -> RouteGraph:
    """The route graph of ``sdf`` (built on first use, kept while the SDF lives; for a field
    updated from another whose graph exists, that graph with the changed region's weights set
    again, :meth:`RouteGraph.updated`)."""
    g = _GRAPHS.get(sdf)
    if g is None:
        previous = sdf.previous() if sdf.previous is not None else None
        old = _GRAPHS.get(previous) if previous is not None else None
        g = _GRAPHS[sdf] = old.updated(sdf, sdf.changed_window) if old is not None else RouteGraph(sdf)
    return g


@dataclass(frozen=True)
class Route:
    """A polyline through the start, the keyframes and the goal (map frame)."""

    points: np.ndarray          # (N, 2)
    anchors: tuple[int, ...]    # index into points of the start and of each waypoint

    @property
    def arclength(self) -> np.ndarray:
        return np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(self.points, axis=0), axis=1))])

    @property
    def length(self) -> float:
        return float(self.arclength[-1])

    def leg_lengths(self) -> np.ndarray:
        s = self.arclength
        return np.diff(s[list(self.anchors)])

    def at(self, s) -> np.ndarray:
        """Points at arc lengths ``s`` (clipped to the route)."""
        arc = self.arclength
        s = np.clip(np.asarray(s, np.float64), 0.0, arc[-1])
        return np.stack([np.interp(s, arc, self.points[:, 0]), np.interp(s, arc, self.points[:, 1])], -1)

    def heading_at(self, s, span: float = 0.5) -> np.ndarray:
        """Direction of travel (yaw) at arc lengths ``s``, from the chord over +-span metres."""
        s = np.asarray(s, np.float64)
        d = self.at(s + span) - self.at(s - span)
        return np.arctan2(d[..., 1], d[..., 0])

    def piece(self, a: float, b: float) -> "Route":
        """The part of the route between arc lengths a and b, as a one-leg route."""
        arc = self.arclength
        inner = self.points[(arc > a) & (arc < b)]
        pts = np.concatenate([self.at([a]), inner, self.at([b])])
        return Route(pts, (0, len(pts) - 1))

    def end_direction(self, span: float = 0.5) -> np.ndarray:
        """Unit direction (map frame) in which the route ends: the chord over its last ``span``
        metres, which smooths out the grid search's last cell-to-point step (zero for no length)."""
        d = self.points[-1] - self.at(self.length - span)
        n = float(np.linalg.norm(d))
        return d / n if n > 1e-9 else np.zeros(2)

    def run_out(self, sdf: Optional[DistanceMap], margin: float, max_len: float, step: float = 0.05) -> float:
        """How far (metres, up to ``max_len``) the walk can go on straight past the route's end
        (:meth:`end_direction`) with the inflated distance above ``margin`` (``sdf`` None:
        ``max_len``)."""
        return free_run(sdf, self.points[-1], self.end_direction(), margin, max_len, step)

    def cut_points(self, max_len: float, sdf: Optional[DistanceMap] = None, window: float = 0.3) -> list[float]:
        """Arc lengths at which to cut the route into pieces of at most ``max_len`` metres.

        The route is cut into ``n = ceil(length / max_len)`` near-equal pieces; each cut moves, within
        +-``window`` of a piece's length, to where the route is straightest over +-1 m and (with
        ``sdf``) most open, so that segments meet where a walk is simple.
        """
        L = self.length
        if L <= max_len:
            return []
        n = int(math.ceil(L / max_len))
        piece = L / n
        cuts, prev = [], 0.0
        for k in range(1, n):
            lo = max(prev + (1 - window) * piece, k * piece - window * piece)
            hi = min(prev + max_len, k * piece + window * piece, L - 0.5 * piece)
            cand = np.linspace(lo, max(lo, hi), 25)
            turn = np.abs(frames.wrap_angle(self.heading_at(cand + 1.0, 0.5) - self.heading_at(cand - 1.0, 0.5)))
            score = turn + 0.01 * np.abs(cand - k * piece) / piece  # ties: nearest the even split
            if sdf is not None:
                clear = np.asarray(sdf.query_np(self.at(cand)), np.float64)
                score -= 0.5 * np.clip(clear, 0.0, 1.0)
            prev = float(cand[int(np.argmin(score))])
            cuts.append(prev)
        return cuts


def ramp_speeds(n: int, ramp_in: bool, ramp_out: bool, ramp_frames: int) -> np.ndarray:
    """Speeds, as fractions of the leg's pace, of the ``n - 1`` steps of a leg of ``n`` frames.

    The speed is constant, except that it rises linearly from 0 over ``ramp_frames`` frames at the
    start (``ramp_in``) and falls linearly to 0 over as many at the end (``ramp_out``).
    """
    if n < 2:
        return np.zeros(0)
    r = min(ramp_frames, (n - 1) // 3)
    v = np.ones(n - 1)
    if r > 0:
        ramp = (np.arange(r) + 0.5) / r
        if ramp_in:
            v[:r] = np.minimum(v[:r], ramp)
        if ramp_out:
            v[-r:] = np.minimum(v[-r:], ramp[::-1])
    return v


def ramp_profile(n: int, ramp_in: bool, ramp_out: bool, ramp_frames: int, holds: tuple = (0, 0)) -> np.ndarray:
    """Fractions of a leg covered at ``n`` evenly spaced frames (0 at the first, 1 at the last) at
    the speeds of :func:`ramp_speeds`, after standing still for ``holds[0]`` frames and before
    standing still for ``holds[1]`` (e.g. to turn on the spot: :mod:`gmd_ros.planning.turns`)."""
    h0, h1 = (int(h) for h in holds)
    if n - h0 - h1 < 2:
        h0 = h1 = 0
    if n < 2:
        return np.zeros(max(n, 0))
    m = n - h0 - h1
    u = np.concatenate([[0.0], np.cumsum(ramp_speeds(m, ramp_in, ramp_out, ramp_frames))])
    return np.concatenate([np.zeros(h0), u / u[-1], np.ones(h1)])


def coast_steps(n: int, stop: int, ramp_frames: int) -> np.ndarray:
    """Distance covered, in steps at the pace it starts with, at each of ``n`` frames of a walk that
    goes on at that pace, slows down over ``ramp_frames`` (as a walk does at its end) to rest
    ``stop`` steps in, and stands."""
    stop = int(min(max(stop, 1), n - 1))
    v = np.concatenate([ramp_speeds(stop + 1, False, True, ramp_frames), np.zeros(n - 1 - stop)])
    return np.concatenate([[0.0], np.cumsum(v)])


def free_run(sdf: Optional[DistanceMap], origin, direction, margin: float, max_len: float, step: float = 0.05) -> float:
    """Metres (up to ``max_len``) from ``origin`` along ``direction`` (map frame) before the first
    point at ``step`` spacing that is not free (:meth:`~gmd_ros.maps.SignedDistanceField.is_free`
    with ``margin``), less one step; ``max_len`` without ``sdf``, 0 for a zero direction."""
    d = np.asarray(direction, np.float64)
    n = float(np.linalg.norm(d))
    if n < 1e-9 or max_len <= 0:
        return 0.0
    if sdf is None:
        return float(max_len)
    s = np.arange(step, max_len + step, step)
    free = np.asarray(sdf.is_free(np.asarray(origin, np.float64) + s[:, None] * (d / n), margin), bool)
    if free.all():
        return float(max_len)
    return float(max(0.0, s[int(np.argmin(free))] - step))


def retime(path, anchors, ramps=(True, True), ramp_frames: int = 6, coast: Optional[int] = None,
           holds: tuple = (0, 0)):
    """Walk a sampled path ``(B, T, 2)`` (torch) at the pace of :func:`ramp_profile`, keeping its shape.

    Between consecutive ``anchors`` (frame indices, 0 and T - 1 included; e.g. the keyframes) each
    frame is moved along the path's own polyline to the arc length the profile gives it, so the
    anchors stay where and when they are, the speed is constant within a leg, and the whole walk
    speeds up at its start (``ramps[0]``) and slows down at its end (``ramps[1]``).  With ``coast``
    the leg after the last anchor before ``T - 1`` walks on instead and is at rest ``coast`` frames
    in (:func:`coast_steps`); the leg before it keeps its pace.  ``holds``: frames the first leg
    stands still before it walks off and the last leg after it arrives (:func:`ramp_profile`).
    """
    import torch

    p = path.detach().cpu().double().numpy()
    out = p.copy()
    a = sorted(set(int(f) for f in anchors) | {0, p.shape[1] - 1})
    n_legs = len(a) - 1
    for k, (f0, f1) in enumerate(zip(a[:-1], a[1:])):
        if coast is not None and k == n_legs - 1 and n_legs > 1:
            u = coast_steps(f1 - f0 + 1, coast, ramp_frames)
            u = u / max(u[-1], 1e-12)
        else:
            u = ramp_profile(f1 - f0 + 1, ramps[0] and k == 0, ramps[1] and k == n_legs - 1, ramp_frames,
                             (holds[0] if k == 0 else 0, holds[1] if k == n_legs - 1 else 0))
        for b in range(p.shape[0]):
            leg = p[b, f0:f1 + 1]
            arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(leg, axis=0), axis=1))])
            s = u * arc[-1]
            out[b, f0:f1 + 1] = np.stack([np.interp(s, arc, leg[:, 0]), np.interp(s, arc, leg[:, 1])], -1)
    return torch.as_tensor(out, dtype=path.dtype, device=path.device)


def _name(k: int, n: int, has_goal: bool) -> str:
    if has_goal and k == n - 1:
        return "the goal"
    return f"keyframe {k}"


def plan_route(sdf: DistanceMap, points: Sequence[Sequence[float]], has_goal: bool = True) -> Route:
    """The route from ``points[0]`` (the start) through every further point, in order.

    Raises :class:`PlanningError` (NO_VALID_PLAN) naming the first point that no route reaches.
    """
    pts = [np.asarray(p, np.float64) for p in points]
    g = route_graph(sdf)
    out, anchors = [pts[0][None]], [0]
    for k in range(1, len(pts)):
        what = _name(k - 1, len(pts) - 1, has_goal)
        if not g.connected(pts[k - 1], pts[k]):
            if not g.connected(pts[0], pts[k]):
                why = f"{what} ({pts[k][0]:.2f}, {pts[k][1]:.2f}) is in a region not connected to the start"
            else:
                why = f"{what} ({pts[k][0]:.2f}, {pts[k][1]:.2f}) cannot be reached from the previous waypoint"
            raise PlanningError(Status.NO_VALID_PLAN, f"no route: {why} (with the body radius "
                                                      f"{sdf.inflation:.2f} m)")
        leg = g.shortest(pts[k - 1], pts[k])
        out.append(leg[1:])
        anchors.append(anchors[-1] + len(leg) - 1)
    return Route(np.concatenate(out), tuple(anchors))
