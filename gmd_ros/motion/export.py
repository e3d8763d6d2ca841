"""Export motions: BVH, ``.npz`` and headless previews (PNG / GIF).

Frames: BVH files are written in the HumanML3D frame (y up, metres by default), which is BVH's
usual up axis, so no axis change happens here.  Previews take joints in the **ROS map frame**
(x, y ground, z up); convert model output once with
``gmd_ros.frames.canonical_points_to_map(joints_hml, start)``.  Rendering uses matplotlib's Agg
backend and Pillow only (no display needed).
"""
from __future__ import annotations

import os
from typing import TYPE_CHECKING, Optional, Sequence, Union

import numpy as np

from gmd_ros.motion import skeleton as sk
from gmd_ros.motion.skeleton import NUM_JOINTS, check_array
from gmd_ros.types import FPS

if TYPE_CHECKING:
    from gmd_ros.maps import DistanceMap

PathLike = Union[str, "os.PathLike[str]"]

_LEAF_END = 0.05  # metres: length of the End Site of leaf joints, along their raw bone direction


def _np(a) -> np.ndarray:
    if hasattr(a, "detach"):
        a = a.detach().cpu().numpy()
    if not isinstance(a, np.ndarray):
        raise ValueError(f"expected an array, got {type(a).__name__}")
    return a.astype(np.float64)


def _joints_from(joints_or_features, absolute: bool) -> np.ndarray:
    a = _np(joints_or_features)
    if a.ndim == 2 and a.shape[-1] == 263:
        from gmd_ros.motion.representation import features_to_joints

        check_array("features", a, (None, 263))
        return features_to_joints(a, absolute=absolute)
    check_array("joints", a, (None, NUM_JOINTS, 3))
    return a


# ----------------------------------------------------------------------------- BVH


def _euler_zyx_degrees(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` quaternions -> ``(..., 3)`` (Z, Y, X) degrees with ``R = Rz Ry Rx``."""
    m = sk.quat_to_matrix(q)
    sy = np.clip(-m[..., 2, 0], -1.0, 1.0)
    y = np.arcsin(sy)
    x = np.arctan2(m[..., 2, 1], m[..., 2, 2])
    z = np.arctan2(m[..., 1, 0], m[..., 0, 0])
    gimbal = np.abs(sy) > 1 - 1e-9  # cos(y) ~ 0: put everything into z
    if np.any(gimbal):
        x = np.where(gimbal, 0.0, x)
        z = np.where(gimbal, np.arctan2(-m[..., 0, 1], m[..., 1, 1]), z)
    return np.degrees(np.stack([z, y, x], axis=-1))


def bvh_offsets_for(joints: np.ndarray) -> np.ndarray:
    """Rest offsets with HumanML3D's raw bone directions and the motion's mean bone lengths."""
    lengths = sk.bone_lengths_of(joints).mean(axis=0)
    return sk.RAW_OFFSETS * lengths[:, None]


def write_bvh(
    path: PathLike,
    joints_or_features,
    fps: int = FPS,
    absolute: bool = True,
    offsets: Optional[np.ndarray] = None,
    scale: float = 1.0,
) -> np.ndarray:
    """Write a 22-joint BVH (HumanML3D frame, y up) and return the ``(T, 22, 4)`` rotations used.

    Input: ``(T, 22, 3)`` joints (metres, HumanML3D frame) or ``(T, 263)`` features (converted with
    ``features_to_joints(absolute=absolute)``).  Rotations come from
    :func:`skeleton.rotations_from_positions`; channels are ``Xposition Yposition Zposition
    Zrotation Yrotation Xrotation`` on the root and ``Zrotation Yrotation Xrotation`` elsewhere
    (degrees, ``R = Rz Ry Rx``).  ``offsets`` default to :func:`bvh_offsets_for` (mean bone lengths
    of the motion, so the file reproduces the positions up to bone-length variation); ``scale``
    multiplies all lengths (100 for centimetres).
    """
    j = _joints_from(joints_or_features, absolute)
    if j.shape[0] < 1:
        raise ValueError("joints must have at least 1 frame, got 0")
    if not (isinstance(fps, (int, float)) and fps > 0):
        raise ValueError(f"fps must be positive, got {fps!r}")
    off = bvh_offsets_for(j) if offsets is None else _np(offsets)
    check_array("offsets", off, (NUM_JOINTS, 3))
    quats = sk.rotations_from_positions(j, off)
    euler = _euler_zyx_degrees(quats)  # (T, 22, 3)

    lines: list[str] = ["HIERARCHY"]

    def fmt(v) -> str:
        return " ".join(f"{x:.6f}" for x in v)

    def emit(jid: int, depth: int) -> None:
        ind = "  " * depth
        if jid == 0:
            lines.append(f"ROOT {sk.JOINT_NAMES[0]}")
            lines.append("{")
            lines.append(f"{ind}  OFFSET 0.000000 0.000000 0.000000")
            lines.append(f"{ind}  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation")
        else:
            lines.append(f"{ind}JOINT {sk.JOINT_NAMES[jid]}")
            lines.append(f"{ind}{{")
            lines.append(f"{ind}  OFFSET {fmt(off[jid] * scale)}")
            lines.append(f"{ind}  CHANNELS 3 Zrotation Yrotation Xrotation")
        kids = sk.CHILDREN[jid]
        for c in kids:
            emit(c, depth + 1)
        if not kids:
            lines.append(f"{ind}  End Site")
            lines.append(f"{ind}  {{")
            lines.append(f"{ind}    OFFSET {fmt(sk.RAW_OFFSETS[jid] * _LEAF_END * scale)}")
            lines.append(f"{ind}  }}")
        lines.append(f"{ind}}}")

    emit(0, 0)
    order = _dfs_order()
    lines.append("MOTION")
    lines.append(f"Frames: {j.shape[0]}")
    lines.append(f"Frame Time: {1.0 / fps:.8f}")
    for t in range(j.shape[0]):
        vals = list(j[t, 0] * scale)
        for jid in order:
            vals.extend(euler[t, jid])
        lines.append(" ".join(f"{v:.6f}" for v in vals))
    with open(path, "w", encoding="ascii") as fh:
        fh.write("\n".join(lines) + "\n")
    return quats


def _dfs_order() -> list[int]:
    out: list[int] = []

    def rec(j: int) -> None:
        out.append(j)
        for c in sk.CHILDREN[j]:
            rec(c)

    rec(0)
    return out


# ----------------------------------------------------------------------------- npz


def write_npz(path: PathLike, joints, features=None, text: str = "", fps: int = FPS) -> None:
    """Save ``joints (T, 22, 3)``, ``features (T', 263)`` (optional), ``text`` and ``fps``.

    Arrays are stored as float32; frames are whatever the caller uses (document it in ``text``
    or keep to the convention: joints as returned by the planner, i.e. map frame, z up).
    """
    j = _np(joints)
    check_array("joints", j, (None, NUM_JOINTS, 3))
    data = {"joints": j.astype(np.float32), "text": np.array(str(text)), "fps": np.array(int(fps))}
    if features is not None:
        f = _np(features)
        check_array("features", f, (None, 263))
        data["features"] = f.astype(np.float32)
    np.savez_compressed(path, **data)


def read_npz(path: PathLike) -> dict:
    """Load what :func:`write_npz` wrote: dict with joints, features (or None), text, fps."""
    with np.load(path, allow_pickle=False) as z:
        return {
            "joints": z["joints"],
            "features": z["features"] if "features" in z.files else None,
            "text": str(z["text"]),
            "fps": int(z["fps"]),
        }


# ----------------------------------------------------------------------------- previews

_BONES = [(j, p) for j, p in enumerate(sk.PARENTS) if p >= 0]


def _mpl():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _sdf_image(sdf: "DistanceMap", extent: Sequence[float], res: int = 200):
    """Sample ``sdf`` on a grid: (res, res) image."""
    x0, x1, y0, y1 = extent
    xs, ys = np.linspace(x0, x1, res), np.linspace(y0, y1, res)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.stack([gx.ravel(), gy.ravel()], -1)
    return sdf.query_np(pts).reshape(res, res)


def render_png(
    path: PathLike,
    joints_map_frame,
    sdf: Optional["DistanceMap"] = None,
    map_image: Optional[np.ndarray] = None,
    extent: Optional[Sequence[float]] = None,
    n_poses: int = 5,
    title: Optional[str] = None,
    goal_xy: Optional[Sequence[float]] = None,
) -> None:
    """PNG: top-down root trajectory (over an SDF or map image) and a few stick-figure poses.

    ``joints_map_frame``: ``(T, 22, 3)`` ROS map frame, z up, metres.  ``sdf``: the map's
    :class:`~gmd_ros.maps.DistanceMap`; ``map_image``: any 2-D array drawn
    with ``extent = (xmin, xmax, ymin, ymax)`` (map metres; default: around the motion).
    """
    j = _np(joints_map_frame)
    check_array("joints_map_frame", j, (None, NUM_JOINTS, 3))
    if j.shape[0] < 1:
        raise ValueError("joints_map_frame must have at least 1 frame, got 0")
    plt = _mpl()
    root = j[:, 0, :2]
    if extent is None:
        lo, hi = j[..., :2].reshape(-1, 2).min(0), j[..., :2].reshape(-1, 2).max(0)
        pad = max(0.5, 0.15 * float((hi - lo).max()))
        extent = (lo[0] - pad, hi[0] + pad, lo[1] - pad, hi[1] + pad)
    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 5), dpi=80)
    if map_image is not None:
        ax.imshow(np.asarray(map_image), origin="lower", extent=extent, cmap="gray_r", alpha=0.6)
    if sdf is not None:
        img = _sdf_image(sdf, extent)
        ax.imshow(img, origin="lower", extent=extent, cmap="RdBu", alpha=0.5)
        ax.contour(np.linspace(extent[0], extent[1], img.shape[1]), np.linspace(extent[2], extent[3], img.shape[0]),
                   img, levels=[0.0], colors="k")
    ax.plot(root[:, 0], root[:, 1], "-", color="tab:blue", lw=2, label="root")
    ax.plot(root[0, 0], root[0, 1], "o", color="tab:green", label="start")
    ax.plot(root[-1, 0], root[-1, 1], "s", color="tab:red", label="end")
    if goal_xy is not None:
        ax.plot(goal_xy[0], goal_xy[1], "*", ms=14, color="gold", mec="k", label="goal")
    idx = np.unique(np.linspace(0, j.shape[0] - 1, max(1, n_poses)).round().astype(int))
    for t in idx:
        for c, p in _BONES:
            ax.plot(j[t, [c, p], 0], j[t, [c, p], 1], "-", color="0.3", lw=1)
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_aspect("equal")
    ax.set_xlabel("map x [m]")
    ax.set_ylabel("map y [m]")
    ax.legend(loc="best", fontsize=7)
    # side view along the travel: poses spread over the arc length, height up
    for k, t in enumerate(idx):
        dx = 0.8 * k - j[t, 0, 0]
        for c, p in _BONES:
            ax2.plot(j[t, [c, p], 0] + dx, j[t, [c, p], 2], "-", color=plt.cm.viridis(k / max(1, len(idx) - 1)), lw=2)
        ax2.text(0.8 * k, -0.1, f"{t}", ha="center", fontsize=7)
    ax2.axhline(0.0, color="k", lw=0.5)
    ax2.set_aspect("equal")
    ax2.set_title("poses (frame index), side view: map x, z")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def render_gif(
    path: PathLike,
    joints_map_frame,
    fps: int = FPS,
    size: int = 320,
    azimuth: float = -0.6,
    stride: int = 1,
) -> None:
    """GIF stick-figure animation drawn with Pillow (oblique view; map frame z up, metres)."""
    from PIL import Image, ImageDraw

    j = _np(joints_map_frame)
    check_array("joints_map_frame", j, (None, NUM_JOINTS, 3))
    if j.shape[0] < 1:
        raise ValueError("joints_map_frame must have at least 1 frame, got 0")
    if stride < 1:
        raise ValueError(f"stride must be >= 1, got {stride}")
    ca, sa = np.cos(azimuth), np.sin(azimuth)
    u = j[..., 0] * ca - j[..., 1] * sa  # screen right
    depth = j[..., 0] * sa + j[..., 1] * ca
    v = j[..., 2] + 0.35 * depth  # screen up
    lo = np.array([u.min(), v.min()])
    hi = np.array([u.max(), v.max()])
    span = float((hi - lo).max()) + 0.4
    k = (size - 20) / span

    def px(uu, vv):
        return (10 + (uu - lo[0] + 0.2) * k, size - 10 - (vv - lo[1] + 0.2) * k)

    frames_img = []
    trail = [px(a, b) for a, b in zip(u[:, 0], 0.35 * depth[:, 0])]
    for t in range(0, j.shape[0], stride):
        im = Image.new("RGB", (size, size), "white")
        d = ImageDraw.Draw(im)
        if len(trail) > 1:
            d.line(trail, fill=(180, 200, 255), width=2)
        for c, p in _BONES:
            col = (200, 60, 60) if c in (1, 4, 7, 10, 13, 16, 18, 20) else (60, 60, 200) if c in (2, 5, 8, 11, 14, 17, 19, 21) else (40, 40, 40)
            d.line([px(u[t, p], v[t, p]), px(u[t, c], v[t, c])], fill=col, width=3)
        d.text((5, 5), f"{t}/{j.shape[0] - 1}", fill=(0, 0, 0))
        frames_img.append(im.convert("P", palette=Image.ADAPTIVE, colors=32))
    duration = int(round(1000.0 * stride / fps))
    frames_img[0].save(path, save_all=True, append_images=frames_img[1:], duration=duration, loop=0)


def render_preview(path: PathLike, joints_map_frame, sdf: Optional["DistanceMap"] = None, **kwargs) -> None:
    """PNG or GIF preview by file extension (``.png`` -> :func:`render_png`, ``.gif`` -> :func:`render_gif`).

    ``joints_map_frame``: ``(T, 22, 3)`` ROS map frame, z up, metres.
    """
    ext = os.path.splitext(str(path))[1].lower()
    if ext == ".png":
        render_png(path, joints_map_frame, sdf=sdf, **kwargs)
    elif ext == ".gif":
        if sdf is not None:
            kwargs.pop("map_image", None)
        render_gif(path, joints_map_frame, **kwargs)
    else:
        raise ValueError(f"preview path must end in .png or .gif, got {path!r}")


# ----------------------------------------------------------------------------- joint trajectories


def _joint_table(names, positions, velocities=None) -> tuple[list[str], np.ndarray, Optional[np.ndarray]]:
    q = _np(positions)
    if q.ndim != 2 or q.shape[1] != len(names):
        raise ValueError(f"positions must have shape (T, {len(names)}) for {len(names)} joint names, got {q.shape}")
    check_array("positions", q, (None, len(names)))
    v = None
    if velocities is not None:
        v = _np(velocities)
        if v.shape != q.shape:
            raise ValueError(f"velocities must have the shape of positions {q.shape}, got {v.shape}")
        check_array("velocities", v, q.shape)
    return [str(n) for n in names], q, v


def write_joint_csv(path: PathLike, names, positions, velocities=None, fps: int = FPS,
                    base_position=None, base_orientation=None) -> None:
    """CSV with a header: ``time``, then optional ``base_x, base_y, base_z, base_qw, base_qx,
    base_qy, base_qz`` (map frame), then one column per joint (rad / m) and, with velocities,
    ``<joint>_vel`` columns.  One row per frame at ``fps``."""
    names, q, v = _joint_table(names, positions, velocities)
    cols, header = [np.arange(len(q))[:, None] / float(fps)], ["time"]
    if base_position is not None:
        bp, bo = _np(base_position), _np(base_orientation)
        check_array("base_position", bp, (len(q), 3))
        check_array("base_orientation", bo, (len(q), 4))
        cols += [bp, bo]
        header += ["base_x", "base_y", "base_z", "base_qw", "base_qx", "base_qy", "base_qz"]
    cols.append(q)
    header += names
    if v is not None:
        cols.append(v)
        header += [f"{n}_vel" for n in names]
    np.savetxt(path, np.concatenate(cols, axis=1), delimiter=",", header=",".join(header), comments="", fmt="%.6f")


def read_joint_csv(path: PathLike) -> dict:
    """``{column name: (T,) array}`` of a CSV written by :func:`write_joint_csv`."""
    with open(path) as f:
        header = f.readline().strip().split(",")
    data = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2)
    return {h: data[:, i] for i, h in enumerate(header)}


def write_joint_npz(path: PathLike, names, positions, velocities=None, fps: int = FPS, **extra) -> None:
    """``joint_names``, ``positions`` (T, n), ``velocities``, ``fps`` and any ``extra`` arrays."""
    names, q, v = _joint_table(names, positions, velocities)
    data = {"joint_names": np.array(names), "positions": q, "fps": np.array(int(fps))}
    if v is not None:
        data["velocities"] = v
    data.update({k: np.asarray(a) for k, a in extra.items() if a is not None})
    np.savez_compressed(path, **data)


def write_robot_motion_csv(path: PathLike, base_position, base_orientation, positions) -> None:
    """Headerless CSV in the layout of the public retargeted-motion sets for Unitree robots (e.g.
    the LAFAN1 G1/H1 retargets) that robot-learning tools replay: per row ``x, y, z`` of the base,
    its quaternion ``qx, qy, qz, qw``, then the joint positions in the URDF's joint order."""
    bp, bo, q = _np(base_position), _np(base_orientation), _np(positions)
    check_array("base_position", bp, (None, 3))
    check_array("base_orientation", bo, (len(bp), 4))
    check_array("positions", q, (len(bp), None))
    xyzw = bo[:, [1, 2, 3, 0]]
    np.savetxt(path, np.concatenate([bp, xyzw, q], axis=1), delimiter=",", fmt="%.6f")


def render_stick_gif(path: PathLike, points, bones, fps: int = FPS, size: int = 320, azimuth: float = -0.6,
                     stride: int = 1, title: str = "", obstacles=None) -> None:
    """GIF of a stick model: ``points (T, N, 3)`` map frame z up, ``bones`` [(i, j)] index pairs;
    ``obstacles``: optional (M, 2) ground points drawn as grey dots (e.g. occupied map cells)."""
    from PIL import Image, ImageDraw

    p = _np(points)
    if p.ndim != 3 or p.shape[-1] != 3 or p.shape[0] < 1:
        raise ValueError(f"points must have shape (T, N, 3) with T >= 1, got {p.shape}")
    ca, sa = np.cos(azimuth), np.sin(azimuth)

    def proj(xyz):
        return xyz[..., 0] * ca - xyz[..., 1] * sa, xyz[..., 2] + 0.35 * (xyz[..., 0] * sa + xyz[..., 1] * ca)

    u, v = proj(p)
    obs = None if obstacles is None else np.concatenate([_np(obstacles), np.zeros((len(obstacles), 1))], axis=1)
    lo, hi = np.array([u.min(), v.min()]), np.array([u.max(), v.max()])
    k = (size - 20) / (float((hi - lo).max()) + 0.4)

    def px(a, b):
        return (10 + (a - lo[0] + 0.2) * k, size - 10 - (b - lo[1] + 0.2) * k)

    frames = []
    for t in range(0, p.shape[0], stride):
        im = Image.new("RGB", (size, size), "white")
        d = ImageDraw.Draw(im)
        if obs is not None:
            ou, ov = proj(obs)
            for a, b in zip(ou, ov):
                x, y = px(a, b)
                if 0 <= x < size and 0 <= y < size:
                    d.point((x, y), fill=(150, 150, 150))
        for i, j in bones:
            d.line([px(u[t, i], v[t, i]), px(u[t, j], v[t, j])], fill=(40, 60, 160), width=3)
        d.text((5, 5), f"{title} {t}/{p.shape[0] - 1}", fill=(0, 0, 0))
        frames.append(im.convert("P", palette=Image.ADAPTIVE, colors=32))
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=int(round(1000.0 * stride / fps)), loop=0)
