"""Occupancy grids (``nav_msgs/OccupancyGrid`` semantics) and their signed distance fields.

No ROS import: :class:`OccupancyGrid` mirrors the message so the ROS shell converts it 1:1
(``info.width``, ``info.height``, ``info.resolution``, ``info.origin`` and ``data``).

Conventions
-----------
* ``data`` is row-major, starting at the origin cell: ``data[j * width + i]`` is the cell whose
  lower-left corner is ``origin + R(yaw) @ (i * res, j * res)``.  Values 0..100 (occupancy
  probability in percent), -1 unknown.
* The SDF is sampled at cell centres.  Its zero level set is the boundary between occupied and
  free cells (cell edges): a free cell next to an obstacle is ``+res/2``, an occupied cell next to
  free space ``-res/2``.  So a 1 m square obstacle is -0.5 m at its centre (up to half a cell on the
  ridge, where bilinear interpolation flattens the peak) and +0.5 m half a metre from its edge.
* Inflation: the stored field is ``sdf - inflation`` (a robot body of radius ``inflation`` is in
  collision exactly where the stored value is <= 0).
* Points outside the map (``outside="obstacle"``, the default): the map rectangle acts as a wall;
  the value is ``min(sdf(clamped point), signed distance to the rectangle) - inflation``, so it is
  continuous, negative outside and keeps growing more negative (gradient pointing back inside)
  with distance from the map.  ``outside="clamp"`` just uses the value at the nearest border cell.
* Frames: every map-frame conversion goes through :mod:`gmd_ros.frames`.
"""
from __future__ import annotations

import math
import os
import threading
import weakref
from dataclasses import dataclass, field
from typing import Callable, Optional, Protocol, Union, runtime_checkable

import numpy as np
import torch

from . import frames
from .cow import Versioned
from .types import PlanningError, Pose2D, Status

UNKNOWN = -1


class MapError(PlanningError, ValueError):
    """An invalid map (a :class:`PlanningError` with ``Status.NO_MAP`` and a ``ValueError``)."""

    def __init__(self, message: str, status: Status = Status.NO_MAP):
        PlanningError.__init__(self, status, message)


# ----------------------------------------------------------------------------------------------
# OccupancyGrid
# ----------------------------------------------------------------------------------------------
@dataclass
class OccupancyGrid:
    """ROS-free mirror of ``nav_msgs/OccupancyGrid`` (row-major data from the origin cell)."""

    width: int
    height: int
    resolution: float
    origin: Pose2D = field(default_factory=Pose2D)
    data: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int8))
    frame_id: str = "map"

    def __post_init__(self):
        for name in ("width", "height"):
            v = getattr(self, name)
            if isinstance(v, bool) or int(v) != v or int(v) <= 0:
                raise MapError(f"map {name} must be a positive integer, got {v!r}")
            setattr(self, name, int(v))
        res = float(self.resolution)
        if not math.isfinite(res) or res <= 0.0:
            raise MapError(f"map resolution must be > 0 m/cell, got {self.resolution!r}")
        self.resolution = res
        if not isinstance(self.origin, Pose2D):
            try:
                self.origin = Pose2D(*self.origin)
            except Exception as e:  # noqa: BLE001
                raise MapError(f"map origin must be a Pose2D or (x, y, yaw), got {self.origin!r}") from e
        data = np.asarray(self.data)
        if data.size != self.width * self.height:
            raise MapError(
                f"map data has {data.size} values but width*height = {self.width}*{self.height} "
                f"= {self.width * self.height}")
        if data.size and (data.min() < -1 or data.max() > 100):
            raise MapError(f"map values must be in -1..100, got range {data.min()}..{data.max()}")
        self.data = data.reshape(-1).astype(np.int8, copy=False)

    # -- views ---------------------------------------------------------------------------------
    def as_array(self) -> np.ndarray:
        """(height, width) int8 view; row 0 is the origin row (lowest y in the grid frame)."""
        return self.data.reshape(self.height, self.width)

    @classmethod
    def from_array(cls, array: np.ndarray, resolution: float, origin: Pose2D = Pose2D(),
                   frame_id: str = "map") -> "OccupancyGrid":
        """From a (height, width) array whose row 0 is the origin row."""
        a = np.asarray(array)
        if a.ndim != 2:
            raise MapError(f"occupancy array must be 2-D (height, width), got shape {a.shape}")
        return cls(a.shape[1], a.shape[0], resolution, origin, a.reshape(-1), frame_id)

    @property
    def size_m(self) -> tuple[float, float]:
        return self.width * self.resolution, self.height * self.resolution

    def cell_of(self, xy) -> np.ndarray:
        """(..., 2) map-frame points -> (..., 2) integer (i col, j row) indices (may be outside)."""
        xy = np.asarray(xy, dtype=np.float64)
        local = frames.map_to_local(xy, self.origin.x, self.origin.y, self.origin.yaw)
        return np.floor(local / self.resolution).astype(np.int64)

    def contains(self, xy) -> np.ndarray:
        """Whether map-frame points (..., 2) lie inside the grid rectangle."""
        ij = self.cell_of(xy)
        return (ij[..., 0] >= 0) & (ij[..., 0] < self.width) & (ij[..., 1] >= 0) & (ij[..., 1] < self.height)

    def value_at(self, xy) -> np.ndarray:
        """Cell values at map-frame points (-1 where unknown *or* outside the map)."""
        ij = self.cell_of(xy)
        inside = self.contains(xy)
        i = np.clip(ij[..., 0], 0, self.width - 1)
        j = np.clip(ij[..., 1], 0, self.height - 1)
        return np.where(inside, self.as_array()[j, i], UNKNOWN)


# ----------------------------------------------------------------------------------------------
# map_server loader
# ----------------------------------------------------------------------------------------------
def _read_pnm(path: str) -> np.ndarray:
    """Read a binary/ASCII PGM or PPM (P2, P3, P5, P6) as a (rows, cols[, 3]) array, top row first."""
    with open(path, "rb") as f:
        raw = f.read()
    tokens: list[bytes] = []
    pos = 0
    n = len(raw)
    while len(tokens) < 4 and pos < n:  # magic, width, height, maxval (comments start with '#')
        c = raw[pos:pos + 1]
        if c == b"#":
            while pos < n and raw[pos:pos + 1] not in (b"\n", b"\r"):
                pos += 1
        elif c.isspace():
            pos += 1
        else:
            start = pos
            while pos < n and not raw[pos:pos + 1].isspace() and raw[pos:pos + 1] != b"#":
                pos += 1
            tokens.append(raw[start:pos])
    if len(tokens) < 4 or tokens[0] not in (b"P2", b"P3", b"P5", b"P6"):
        raise MapError(f"{path}: not a PGM/PPM image")
    magic = tokens[0]
    w, h, maxval = int(tokens[1]), int(tokens[2]), int(tokens[3])
    channels = 3 if magic in (b"P3", b"P6") else 1
    count = w * h * channels
    if magic in (b"P5", b"P6"):
        pos += 1  # exactly one whitespace after maxval
        dtype = np.uint8 if maxval < 256 else np.dtype(">u2")
        arr = np.frombuffer(raw, dtype=dtype, count=count, offset=pos)
    else:
        arr = np.array(raw[pos:].split()[:count], dtype=np.int64)
    if arr.size != count:
        raise MapError(f"{path}: truncated image ({arr.size} of {count} values)")
    arr = arr.astype(np.float64) * (255.0 / maxval)
    return arr.reshape(h, w, channels) if channels == 3 else arr.reshape(h, w)


def _read_image(path: str) -> np.ndarray:
    ext = os.path.splitext(path)[1].lower()
    if ext in (".pgm", ".ppm", ".pnm"):
        return _read_pnm(path)
    try:
        from PIL import Image
    except ImportError as e:  # pragma: no cover
        raise MapError(f"{path}: reading {ext} images needs Pillow (PGM works without)") from e
    img = Image.open(path)
    if img.mode not in ("L", "RGB"):
        img = img.convert("RGB" if "A" not in img.mode and img.mode != "P" else "L")
    return np.asarray(img, dtype=np.float64)


def image_to_occupancy(pixels: np.ndarray, mode: str = "trinary", negate: bool = False,
                       occupied_thresh: float = 0.65, free_thresh: float = 0.196) -> np.ndarray:
    """map_server's pixel -> occupancy rule; returns (rows, cols) int8 with the *image* row order."""
    px = np.asarray(pixels, dtype=np.float64)
    if px.ndim == 3:
        px = px.mean(axis=2)
    if mode == "raw":
        return np.clip(np.rint(px), -1, 100).astype(np.int8)  # raw values are the occupancy
    p = px / 255.0 if negate else (255.0 - px) / 255.0  # probability of being occupied
    out = np.full(px.shape, UNKNOWN, np.int8)
    occ = p > occupied_thresh
    free = p < free_thresh
    out[occ] = 100
    out[free] = 0
    if mode == "scale":
        mid = ~(occ | free)
        span = max(occupied_thresh - free_thresh, 1e-9)
        out[mid] = np.rint(99.0 * (p[mid] - free_thresh) / span).astype(np.int8)
    elif mode != "trinary":
        raise MapError(f"unknown map mode {mode!r} (trinary, scale or raw)")
    return out


def load_map(yaml_path: str) -> OccupancyGrid:
    """Load a map_server map (``.yaml`` + image): trinary/scale/raw, negate, thresholds, origin yaw."""
    import yaml

    if not os.path.isfile(yaml_path):
        raise MapError(f"map file {yaml_path!r} does not exist")
    with open(yaml_path) as f:
        meta = yaml.safe_load(f) or {}
    for key in ("image", "resolution", "origin"):
        if key not in meta:
            raise MapError(f"{yaml_path}: missing '{key}'")
    image = str(meta["image"])
    if not os.path.isabs(image):
        image = os.path.join(os.path.dirname(os.path.abspath(yaml_path)), image)
    if not os.path.isfile(image):
        raise MapError(f"{yaml_path}: image {image!r} does not exist")
    origin = list(meta["origin"]) + [0.0] * 3
    occ = image_to_occupancy(
        _read_image(image), mode=str(meta.get("mode", "trinary")), negate=bool(int(meta.get("negate", 0))),
        occupied_thresh=float(meta.get("occupied_thresh", 0.65)), free_thresh=float(meta.get("free_thresh", 0.196)))
    # image row 0 is the top (largest y); OccupancyGrid row 0 is the origin row.
    return OccupancyGrid.from_array(occ[::-1], float(meta["resolution"]),
                                    Pose2D(float(origin[0]), float(origin[1]), float(origin[2])))


# ----------------------------------------------------------------------------------------------
# What the planner reads of a map
# ----------------------------------------------------------------------------------------------
@runtime_checkable
class DistanceMap(Protocol):
    """Everything the planner, the route and the metrics read of a map (map-frame points ``(..., 2)``).

    :class:`SignedDistanceField` is the implementation; a stand-in (a test's probe) offers the same
    members.  Consumers take ``Optional[DistanceMap]`` (None: no map) and never probe for members.
    """

    values: np.ndarray   # (height, width) inflated distance (m) at the cell centres, row 0 the origin row
    resolution: float    # metres per cell
    origin: Pose2D       # the lower-left corner of cell (0, 0)
    inflation: float     # the body radius subtracted from the distance to the occupied cells
    previous: Optional[Callable[[], Optional["DistanceMap"]]]  # the field it was updated from (weakref; None: whole)
    changed_window: Optional[tuple]  # (r0, r1, c0, c1): the cells whose values it recomputed from ``previous``

    def query(self, xy_map) -> torch.Tensor:
        """Inflated signed distance (m) at the points, differentiable (torch)."""

    def __call__(self, xy_map) -> torch.Tensor:
        """The same as :meth:`query`."""

    def query_np(self, xy_map) -> np.ndarray:
        """:meth:`query` without gradient, as numpy."""

    def contains(self, xy_map) -> np.ndarray:
        """Whether the points lie inside the map's rectangle."""

    def on_unknown_cell(self, xy_map) -> np.ndarray:
        """Whether the points lie on a cell the grid left unknown (counted as an obstacle)."""

    def is_free(self, xy_map, margin: float = 0.0) -> np.ndarray:
        """Inside the map and the inflated distance above ``margin``."""


# ----------------------------------------------------------------------------------------------
# Signed distance field
# ----------------------------------------------------------------------------------------------
class SignedDistanceField:
    """Signed Euclidean distance (metres, map frame) to the occupied cells, minus an inflation radius.

    Positive outside obstacles, negative inside; ``query`` is a differentiable bilinear lookup.
    Implements :class:`DistanceMap`.
    """

    OUTSIDE_POLICIES = ("obstacle", "clamp")

    def __init__(self, values: np.ndarray, resolution: float, origin: Pose2D = Pose2D(),
                 inflation: float = 0.0, outside: str = "obstacle", frame_id: str = "map"):
        v = np.asarray(values, dtype=np.float32)
        if v.ndim != 2 or v.shape[0] < 1 or v.shape[1] < 1:
            raise MapError(f"SDF values must be a non-empty (height, width) array, got shape {v.shape}")
        if not math.isfinite(resolution) or resolution <= 0:
            raise MapError(f"SDF resolution must be > 0, got {resolution!r}")
        if outside not in self.OUTSIDE_POLICIES:
            raise MapError(f"outside policy must be one of {self.OUTSIDE_POLICIES}, got {outside!r}")
        if not math.isfinite(inflation) or inflation < 0:
            raise MapError(f"inflation must be >= 0, got {inflation!r}")
        self.values = np.ascontiguousarray(v)  # already inflated (sdf - inflation); read-only made from a grid
        self.height, self.width = v.shape
        self.resolution = float(resolution)
        self.origin = origin
        self.inflation = float(inflation)
        self.outside = outside
        self.frame_id = frame_id
        self._tensor = torch.from_numpy(self.values)  # shares memory
        self._cache: dict = {}
        self._cache_lock = threading.Lock()
        self._store: Optional[Versioned] = None  # the version of ``values`` a newer field derives its own from
        self._unknown = self._obstacles = _UNSET  # unknown_cells / obstacles: from the grid's cells when asked
        self._rule: Optional[tuple] = None  # (occupied_threshold, unknown) it was made with
        self._cells: Optional[np.ndarray] = None  # (height, width) the grid values it was made from
        self._vis: Optional[tuple] = None  # (max_distance, (height, width) int8): to_grid's cells
        self.changed_cells: Optional[int] = None  # cells changed since the field it was updated from
        self.previous = None  # weakref to that field (None: converted whole)
        self.changed_window: Optional[tuple] = None  # (r0, r1, c0, c1) the cells whose values it recomputed

    @property
    def unknown_cells(self) -> Optional[np.ndarray]:
        """(height, width) bool: the unknown cells counted as obstacles; None when there are none
        (or the rule counts them free).  Made from the grid's cells on first use."""
        if self._unknown is _UNSET:
            a = self._cells
            unknown = a < 0 if a is not None and self._rule[1] == "obstacle" else None
            self._unknown = unknown if unknown is not None and bool(unknown.any()) else None
        return self._unknown

    @unknown_cells.setter
    def unknown_cells(self, cells: Optional[np.ndarray]) -> None:
        self._unknown = cells

    @property
    def obstacles(self) -> Optional[np.ndarray]:
        """(height, width) bool: the obstacle cells of the grid it was made from (None: not made
        from a grid).  Made from the grid's cells on first use."""
        if self._obstacles is _UNSET:
            self._obstacles = None if self._cells is None else _obstacle_cells(self._cells, *self._rule)
        return self._obstacles

    @obstacles.setter
    def obstacles(self, cells: Optional[np.ndarray]) -> None:
        self._obstacles = cells

    # -- construction --------------------------------------------------------------------------
    @classmethod
    def from_grid(cls, grid: OccupancyGrid, occupied_threshold: int = 65, unknown: str = "obstacle",
                  inflation: float = 0.0, outside: str = "obstacle") -> "SignedDistanceField":
        """Two-sided Euclidean distance transform of ``grid`` (cells >= threshold are obstacles),
        limited to +-:data:`SDF_RANGE`.

        ``unknown``: 'obstacle' (default, safe) or 'free' for cells with value -1.
        """
        occ = _obstacles(grid, occupied_threshold, unknown)
        sdf = _signed_distance(occ, grid.resolution) - np.float32(inflation)
        store = Versioned.of(sdf)  # large: in a file whose later versions share its memory
        field = cls(store.array, grid.resolution, grid.origin, inflation=inflation, outside=outside,
                    frame_id=grid.frame_id)
        field._store, field._rule, field._obstacles = store, (occupied_threshold, unknown), occ
        field._cells = grid.as_array()  # the values it was made from (an update compares against them)
        field._seal()
        return field

    def _seal(self) -> None:
        """``values`` a read-only view: newer versions share its memory (the store's array stays
        writable, so a field made of it shares it without torch's warning about read-only memory)."""
        self.values = self.values.view()
        self.values.flags.writeable = False

    def updated(self, grid: OccupancyGrid) -> "SignedDistanceField":
        """The field of ``grid``, a newer version of the grid this one was made from (same size,
        resolution and origin; same rules): the distances are computed again only within
        :data:`SDF_RANGE` of the cells whose obstacle state changed (exactly what :meth:`from_grid`
        gives, since no distance reaches farther), so a small change on a large map costs little.
        No pass over the whole map either: the changed cells are found 8 at a time, the obstacle
        and unknown masks are made from the grid only when asked, and the new values are a new
        version of this field's (:class:`~gmd_ros.cow.Versioned`): they share the unchanged
        memory, and this field, which a plan in progress may be reading, keeps its own values.
        A grid of another shape or place is converted whole."""
        same = (grid.width, grid.height, grid.resolution, grid.origin, grid.frame_id) == \
            (self.width, self.height, self.resolution, self.origin, self.frame_id)
        if not same:
            return SignedDistanceField.from_grid(grid, *self._rule, inflation=self.inflation, outside=self.outside)
        a, old, rule = grid.as_array(), self._cells, self._rule
        box = _changed_box(a, old)  # the raw values that changed (a superset of the obstacle changes)
        store, window, changed = self._store, (0, 0, 0, 0), 0
        values = store.array if store is not None else self.values  # (the same memory)
        m = int(math.ceil(SDF_RANGE / self.resolution)) + 2  # cells a distance can reach, and a margin
        if box is not None:
            r0, r1, c0, c1 = box
            b = (slice(r0, r1), slice(c0, c1))
            changed = int((_obstacle_cells(a[b], *rule) != _obstacle_cells(old[b], *rule)).sum())
        if changed:
            w = (slice(max(r0 - m, 0), min(r1 + m, self.height)), slice(max(c0 - m, 0), min(c1 + m, self.width)))
            crop = (slice(max(r0 - 2 * m, 0), min(r1 + 2 * m, self.height)),
                    slice(max(c0 - 2 * m, 0), min(c1 + 2 * m, self.width)))
            local = _signed_distance(_obstacle_cells(a[crop], *rule), self.resolution) - np.float32(self.inflation)
            inner = tuple(slice(x.start - y.start, x.stop - y.start) for x, y in zip(w, crop))
            window = (w[0].start, w[0].stop, w[1].start, w[1].stop)
            # this field's values stay as they are (a plan may be reading them): the new version
            # shares the unchanged memory with them and has its own copy of the window
            store = (store if store is not None else Versioned(values)).derive(window)
            store.array[w] = local[inner]
            values = store.array
        field = SignedDistanceField(values, self.resolution, self.origin, inflation=self.inflation,
                                    outside=self.outside, frame_id=self.frame_id)
        field._store, field._rule, field._cells = store, rule, a
        field._seal()
        field.changed_cells = changed
        field.previous, field.changed_window = weakref.ref(self), window
        return field

    # -- geometry ------------------------------------------------------------------------------
    @property
    def size_m(self) -> tuple[float, float]:
        return self.width * self.resolution, self.height * self.resolution

    def _table(self, device, dtype, g: Optional[torch.Tensor] = None):
        """The values as a ``(height, width)`` tensor of ``dtype`` on ``device``: the field's own
        memory for float32 on the CPU; another dtype on the CPU is converted only in the tiles
        around the normalised query points ``g`` (``(..., 2)``, as ``grid_sample`` reads them;
        None: all of it), so a first float64 query on a 16 M-cell map costs no whole conversion."""
        device = torch.device(device)
        if device.type == "cpu" and dtype == torch.float32:
            return self._tensor
        key = (str(device), dtype)
        with self._cache_lock:
            t = self._cache.get(key)
            if device.type != "cpu":
                if t is None:
                    t = self._cache[key] = self._tensor.to(device=device, dtype=dtype)
                return t
            if t is None:
                t = self._cache[key] = _TileTable(self._tensor, dtype)
            t.ensure(g)
            return t.table

    def query(self, xy_map) -> torch.Tensor:
        """Bilinear SDF lookup at map-frame points ``(..., 2)`` -> ``(...)`` metres (differentiable).

        Accepts numpy or torch; returns torch (same dtype/device for torch input, float32 otherwise).
        """
        if not isinstance(xy_map, torch.Tensor):
            xy_map = torch.as_tensor(np.asarray(xy_map), dtype=torch.float32)
        if not xy_map.is_floating_point():
            xy_map = xy_map.float()
        if xy_map.shape[-1] != 2:
            raise ValueError(f"query points must have shape (..., 2), got {tuple(xy_map.shape)}")
        local = frames.map_to_local(xy_map, self.origin.x, self.origin.y, self.origin.yaw)
        # bilinear between cell centres (centre of cell (i, j) at (i, j)), clamped at the border cells:
        # grid_sample with align_corners maps -1 / +1 to the first / last centre
        g = torch.stack([2.0 * (local[..., 0] / self.resolution - 0.5) / max(self.width - 1, 1) - 1.0,
                         2.0 * (local[..., 1] / self.resolution - 0.5) / max(self.height - 1, 1) - 1.0], -1)
        table = self._table(xy_map.device, xy_map.dtype, g)
        val = torch.nn.functional.grid_sample(table[None, None], g.reshape(1, 1, -1, 2), mode="bilinear",
                                              padding_mode="border", align_corners=True).reshape(g.shape[:-1])
        if self.outside == "obstacle":
            # signed distance to the map rectangle (positive inside), a wall around the map
            wx, wy = self.size_m
            lx, ly = local[..., 0], local[..., 1]
            dx = torch.maximum(-lx, lx - wx)  # > 0 outside in x
            dy = torch.maximum(-ly, ly - wy)
            out = torch.sqrt(dx.clamp(min=0) ** 2 + dy.clamp(min=0) ** 2 + 1e-12)
            box = torch.where((dx > 0) | (dy > 0), -out, -torch.maximum(dx, dy))
            val = torch.minimum(val, box - self.inflation)
        return val

    def __call__(self, xy_map) -> torch.Tensor:
        return self.query(xy_map)

    def query_np(self, xy_map) -> np.ndarray:
        with torch.no_grad():
            return self.query(torch.as_tensor(np.asarray(xy_map, dtype=np.float64))).numpy()

    def contains(self, xy_map) -> np.ndarray:
        """Whether map-frame points (..., 2) lie inside the field's rectangle."""
        xy = np.asarray(xy_map, dtype=np.float64)
        local = frames.map_to_local(xy, self.origin.x, self.origin.y, self.origin.yaw)
        wx, wy = self.size_m
        return (local[..., 0] >= 0) & (local[..., 0] < wx) & (local[..., 1] >= 0) & (local[..., 1] < wy)

    def on_unknown_cell(self, xy_map) -> np.ndarray:
        """Whether map-frame points (..., 2) lie on a cell the grid left unknown (-1), counted as an obstacle."""
        xy = np.asarray(xy_map, dtype=np.float64)
        from_cells = self._unknown is _UNSET and self._cells is not None  # read the cells, not a whole mask
        none = self._rule[1] != "obstacle" if from_cells else self.unknown_cells is None
        if none:
            return np.zeros(xy.shape[:-1], bool)
        local = frames.map_to_local(xy, self.origin.x, self.origin.y, self.origin.yaw)
        ij = np.floor(local / self.resolution).astype(np.int64)
        i = np.clip(ij[..., 0], 0, self.width - 1)
        j = np.clip(ij[..., 1], 0, self.height - 1)
        return self.contains(xy) & (self._cells[j, i] < 0 if from_cells else self.unknown_cells[j, i])

    def is_free(self, xy_map, margin: float = 0.0) -> np.ndarray:
        """Inside the map and (inflated) distance > margin."""
        return self.contains(xy_map) & (self.query_np(xy_map) > margin)

    def to_grid(self, max_distance: float = 2.0) -> OccupancyGrid:
        """An OccupancyGrid for rviz: 100 where the inflated SDF <= 0, fading to 0 at max_distance.
        Its cells are read-only: the field keeps them, and a field updated from it makes its own
        from them (only the changed window again)."""
        if max_distance <= 0:
            raise ValueError(f"max_distance must be > 0, got {max_distance}")
        return OccupancyGrid.from_array(self._visual(float(max_distance)), self.resolution, self.origin, self.frame_id)

    def _visual(self, max_distance: float) -> np.ndarray:
        """to_grid's (height, width) int8 cells (read-only, kept): those of the field it was
        updated from (while it lives and has them) with the changed window made again."""
        vis = self._vis
        if vis is not None and vis[0] == max_distance:
            return vis[1]
        prev = self.previous() if self.previous is not None else None
        old = prev._vis if isinstance(prev, SignedDistanceField) else None
        if old is not None and old[0] == max_distance:
            r0, r1, c0, c1 = self.changed_window
            cells = old[1]
            if r0 < r1 and c0 < c1:
                cells = cells.copy()
                cells[r0:r1, c0:c1] = _visual_cells(self.values[r0:r1, c0:c1], max_distance)
        else:
            cells = _visual_cells(self.values, max_distance)
        cells.flags.writeable = False
        self._vis = (max_distance, cells)
        return cells


_UNSET = object()


def _visual_cells(values: np.ndarray, max_distance: float) -> np.ndarray:
    """100 where the inflated SDF <= 0, fading to 0 at max_distance (int8)."""
    d = np.clip(values / max_distance, 0.0, 1.0)
    return np.where(values <= 0, 100, np.rint(99.0 * (1.0 - d))).astype(np.int8)


_TILE = 64  # cells: a table in another dtype is converted in tiles of _TILE x _TILE


class _TileTable:
    """A CPU copy of a field's float32 table in another dtype, converted tile by tile as queries
    reach them (memory the queries never reach stays untouched)."""

    def __init__(self, source: torch.Tensor, dtype: torch.dtype):
        self.source, self.table = source, torch.empty(source.shape, dtype=dtype)
        h, w = source.shape
        self._done = np.zeros((-(-h // _TILE), -(-w // _TILE)), bool)
        self._all = False

    def ensure(self, g: Optional[torch.Tensor]) -> None:
        """Convert the tiles ``grid_sample`` reads for the normalised points ``g`` (None: every tile)."""
        if self._all:
            return
        need = np.ones_like(self._done) if g is None else self._needed(g)
        need &= ~self._done
        if need.sum() * 2 > need.size:  # most of it: in one go
            self.table.copy_(self.source)
            self._all = True
            return
        for ty, tx in np.argwhere(need):
            rows, cols = slice(ty * _TILE, (ty + 1) * _TILE), slice(tx * _TILE, (tx + 1) * _TILE)
            self.table[rows, cols] = self.source[rows, cols]
        self._done |= need

    def _needed(self, g: torch.Tensor) -> np.ndarray:
        """The tiles holding the four cells around each point (one more on each side for rounding),
        at the coordinates grid_sample reads (align_corners, clamped at the border)."""
        h, w = self.source.shape
        ny, nx = self._done.shape
        pts = g.detach().reshape(-1, 2).to(device="cpu", dtype=torch.float64).numpy()
        x = np.clip((pts[:, 0] + 1.0) * 0.5 * (w - 1), 0.0, w - 1)
        y = np.clip((pts[:, 1] + 1.0) * 0.5 * (h - 1), 0.0, h - 1)
        ok = np.isfinite(x) & np.isfinite(y)  # a NaN point reads no cell
        x, y = np.floor(x[ok]), np.floor(y[ok])
        cols = [np.clip((x + d) // _TILE, 0, nx - 1).astype(np.int64) for d in (-1, 2)]
        rows = [np.clip((y + d) // _TILE, 0, ny - 1).astype(np.int64) for d in (-1, 2)]
        need = np.zeros_like(self._done)
        for r in rows:
            for c in cols:
                need[r, c] = True
        return need


def _changed_box(a: np.ndarray, b: np.ndarray) -> Optional[tuple]:
    """``(r0, r1, c0, c1)``: the smallest window holding every cell where the (height, width)
    int8 arrays ``a`` and ``b`` differ; None where they are equal.  Compared 8 cells at a time
    where the rows allow it, then column by column within the rows that differ."""
    if a is b or (a.__array_interface__["data"][0] == b.__array_interface__["data"][0] and a.strides == b.strides):
        return None
    h, w = a.shape
    if w % 8 == 0 and a.flags.c_contiguous and b.flags.c_contiguous and a.itemsize == 1:
        words = np.flatnonzero(a.view(np.uint64) != b.view(np.uint64))
        if not len(words):
            return None
        rows, blocks = np.divmod(words, w // 8)
        r0, r1, b0, b1 = int(rows[0]), int(rows[-1]) + 1, int(blocks.min()) * 8, int(blocks.max()) * 8 + 8
        cols = np.flatnonzero((a[r0:r1, b0:b1] != b[r0:r1, b0:b1]).any(0))
        return r0, r1, b0 + int(cols[0]), b0 + int(cols[-1]) + 1
    diff = a != b
    rows, cols = np.flatnonzero(diff.any(1)), np.flatnonzero(diff.any(0))
    if not len(rows):
        return None
    return int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1


SDF_RANGE = 5.0  # metres: distances are exact up to this and clipped beyond (nothing reads farther)


def _obstacles(grid: OccupancyGrid, occupied_threshold: int, unknown: str) -> np.ndarray:
    """(height, width) bool: the cells counted as obstacles."""
    if unknown not in ("obstacle", "free"):
        raise MapError(f"unknown policy must be 'obstacle' or 'free', got {unknown!r}")
    if not 0 <= occupied_threshold <= 100:
        raise MapError(f"occupied_threshold must be in 0..100, got {occupied_threshold!r}")
    return _obstacle_cells(grid.as_array(), occupied_threshold, unknown)


def _obstacle_cells(a: np.ndarray, occupied_threshold: int, unknown: str) -> np.ndarray:
    occ = a >= occupied_threshold
    if unknown == "obstacle":
        occ |= a < 0
    return occ


def _signed_distance(occ: np.ndarray, resolution: float) -> np.ndarray:
    """(h, w) float32 signed distance (m) of the cell centres to the obstacle cells' edges, positive
    outside, within +-SDF_RANGE."""
    from scipy import ndimage

    if not occ.any():
        return np.full(occ.shape, SDF_RANGE, np.float32)
    if occ.all():
        return np.full(occ.shape, -SDF_RANGE, np.float32)
    # distance_transform_edt: distance of each non-zero cell to the nearest zero cell (cell centre to
    # cell centre); half a cell less puts the zero level on the cell edge
    outside_d = ndimage.distance_transform_edt(~occ).astype(np.float32)
    inside_d = ndimage.distance_transform_edt(occ).astype(np.float32)
    sdf = np.where(occ, -(inside_d - 0.5), outside_d - 0.5) * np.float32(resolution)
    return np.clip(sdf, -SDF_RANGE, SDF_RANGE)


@dataclass
class MapSettings:
    """How an occupancy grid becomes the planner's SDF: cells >= ``occupied_threshold`` are
    obstacles, unknown cells (-1) count as ``unknown`` ('obstacle' or 'free'), and obstacles are
    inflated by ``body_radius`` (m), the radius of the walking body."""

    occupied_threshold: int = 65
    unknown: str = "obstacle"
    body_radius: float = 0.25


def obstacle_distance(sdf: DistanceMap, xy_map) -> torch.Tensor:
    """Distance (m) of map-frame points to the occupied cells themselves: the inflated SDF plus its
    inflation (<= 0 inside an occupied cell)."""
    return sdf.query(xy_map) + float(sdf.inflation)


def least_clearance(sdf: DistanceMap, xy_map, body: bool = False) -> torch.Tensor:
    """The least clearance (m) over the points of each path ``xy_map`` ``(..., N, 2)`` -> ``(...)``:
    the inflated distance (a root path: <= 0 collides), or with ``body`` the distance to the
    occupied cells themselves (:func:`obstacle_distance`: a body's joints, <= 0 inside a cell)."""
    d = obstacle_distance(sdf, xy_map) if body else sdf.query(xy_map)
    return d.min(-1).values


def sdf_from_grid(grid: OccupancyGrid, settings: Optional[MapSettings] = None,
                  previous: Optional[SignedDistanceField] = None) -> SignedDistanceField:
    """The SDF every caller of the planner uses (:class:`MapSettings` defaults unless given).
    ``previous``: the SDF of an earlier version of the map with the same settings; only the
    region around what changed is computed again (:meth:`SignedDistanceField.updated`)."""
    s = settings or MapSettings()
    if previous is not None and previous._rule == (s.occupied_threshold, s.unknown) \
            and previous.inflation == float(s.body_radius):
        return previous.updated(grid)
    return SignedDistanceField.from_grid(grid, occupied_threshold=s.occupied_threshold, unknown=s.unknown,
                                         inflation=s.body_radius)


ArrayLike = Union[np.ndarray, torch.Tensor]
__all__ = ["OccupancyGrid", "DistanceMap", "SignedDistanceField", "MapError", "MapSettings", "load_map",
           "image_to_occupancy", "obstacle_distance", "least_clearance", "sdf_from_grid", "SDF_RANGE", "UNKNOWN"]
