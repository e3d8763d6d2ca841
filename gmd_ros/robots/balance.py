"""Balance and self-collision figures of a retargeted motion, from the robot's own URDF in MuJoCo.

:class:`BalanceModel` compiles the URDF with its collision geometry and inertias (the IK's model
has neither) and checks a :class:`~gmd_ros.robots.retarget.JointTrajectory` frame by frame:

- **Self-collisions**: MuJoCo's contacts between the robot's own collision geometries deeper than
  :data:`SELF_DEPTH`, leaving out parent-child pairs (MuJoCo's default) and the pairs that already
  touch in the zero pose (links whose geometries overlap by design at a joint).  MuJoCo collides
  a mesh as its convex hull, so links beside a concave mesh (the upper arm by the torso) can
  count contacts their real meshes do not have: the figure errs on the side of a collision.
- **Support polygon**: the convex hull, on the floor, of the feet's contact points (the URDF's
  collision geometry, :func:`gmd_ros.robots.model.contact_geometry`) lower than
  :data:`SUPPORT_HEIGHT`; a frame with such points is a support frame.
- **Centre of mass** (the whole robot's, from the URDF's inertias) projected on the floor, in
  every support frame.
- **ZMP** from inverse dynamics: ``mj_inverse`` with the trajectory's velocities and
  accelerations (finite differences on the configuration manifold, smoothed over
  :data:`SMOOTHING` frames: the plans' frame-to-frame jitter would otherwise dominate) gives the
  wrench the floor must supply at the floating base; the ZMP is the floor point about which that
  wrench has no horizontal moment.  Frames in which the floor would have to pull (vertical force
  below :data:`MIN_LOAD` of the weight) have no ZMP.

The CoM and the ZMP are measured by their distance outside the support polygon (0 inside).  The
CoM may leave the polygon in a dynamic walk; the ZMP may not, where the robot is to keep its
feet flat on the floor.
"""
from __future__ import annotations

import copy

import mujoco
import numpy as np
from scipy.ndimage import gaussian_filter1d
from scipy.spatial import ConvexHull, QhullError

from gmd_ros.robots.model import _kinematic_xml

SELF_DEPTH = 0.005  # m: a self-contact deeper than this counts as a collision
SUPPORT_HEIGHT = 0.01  # m: a foot contact point this low supports the robot
SMOOTHING = 1.0  # frames (Gaussian sigma) on the velocities before they are differentiated again
MIN_LOAD = 0.1  # share of the robot's weight: the least vertical floor force that defines a ZMP

FIGURES = ("self_collision_frames", "self_collision_depth_max_m", "support_frames", "com_outside_support_share",
           "com_outside_support_max_m", "zmp_outside_support_share", "zmp_outside_support_p90_m")

_MODELS: dict[tuple, mujoco.MjModel] = {}


def collision_model(urdf_path: str, base_link: str) -> mujoco.MjModel:
    """The URDF with collision geometry, inertias and a free joint on ``base_link`` (cached)."""
    key = (urdf_path, base_link)
    if key not in _MODELS:
        spec = mujoco.MjSpec.from_string(_kinematic_xml(urdf_path, collisions=True))
        root = spec.worldbody.first_body()
        if root is None or root.name != base_link:
            raise ValueError(f"{urdf_path}: base_link {base_link!r} must be the URDF's root link")
        root.add_freejoint(name="floating_base")
        _MODELS[key] = spec.compile()
    return _MODELS[key]


def support_polygon(points: np.ndarray) -> np.ndarray:
    """Counter-clockwise vertices of the convex hull of ``points (N, 2)``; fewer than three (a point
    or a segment) where the points do not span an area."""
    pts = np.asarray(points, float)
    if len(pts) < 3 or np.ptp(pts, axis=0).min() < 1e-9:
        pts = np.unique(np.round(pts, 9), axis=0)
    if len(pts) < 3:
        return pts
    try:
        return pts[ConvexHull(pts).vertices]  # 2-D hulls come counter-clockwise
    except QhullError:  # collinear: the segment between the two extreme points
        d = pts - pts.mean(0)
        axis = np.linalg.svd(d, full_matrices=False)[2][0]
        s = d @ axis
        return pts[[int(np.argmin(s)), int(np.argmax(s))]]


def distance_outside(point: np.ndarray, hull: np.ndarray) -> float:
    """How far (m) ``point (2,)`` lies outside the polygon ``hull`` (CCW vertices of
    :func:`support_polygon`; a point or a segment); 0 inside or on it."""
    point, hull = np.asarray(point, float), np.asarray(hull, float)
    if len(hull) == 1:
        return float(np.linalg.norm(point - hull[0]))
    a = hull if len(hull) > 2 else hull[:1]
    b = np.roll(hull, -1, axis=0) if len(hull) > 2 else hull[1:]
    ab, ap = b - a, point - a
    if len(hull) > 2 and np.all(ab[:, 0] * ap[:, 1] - ab[:, 1] * ap[:, 0] >= 0):
        return 0.0
    s = np.clip((ap * ab).sum(1) / np.maximum((ab * ab).sum(1), 1e-18), 0.0, 1.0)
    return float(np.linalg.norm(ap - s[:, None] * ab, axis=1).min())


class BalanceModel:
    """The robot's collision and inertia model; :meth:`figures` checks one trajectory.

    ``joint_names``: the trajectory's joint order (the IK model's; checked against this model's).
    ``feet``: ``{link name: (points (K, 3) in the link frame, radii (K,))}``, the contact geometry."""

    def __init__(self, urdf_path: str, base_link: str, joint_names, feet: dict):
        self.model = copy.deepcopy(collision_model(urdf_path, base_link))  # its own: frames() toggles its flags
        self.data = mujoco.MjData(self.model)
        m = self.model
        names = [m.joint(i).name for i in range(1, m.njnt)]
        if names != list(joint_names):
            raise ValueError(f"{urdf_path}: the collision model's joints differ from the IK model's")
        self.feet = [(m.body(n).id, np.asarray(p, float), np.asarray(r, float)) for n, (p, r) in feet.items()]
        self.weight = float(m.body_subtreemass[1] * np.linalg.norm(m.opt.gravity))
        zero = np.r_[0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, np.zeros(m.nq - 7)]
        self.excluded = {tuple(p) for p in self._contacts(zero)[0]}

    def _contacts(self, qpos) -> tuple[np.ndarray, np.ndarray]:
        """Body pairs (sorted, (C, 2)) and penetration depths (C,) of the contacts in ``qpos``."""
        m, d = self.model, self.data
        d.qpos[:] = qpos
        mujoco.mj_fwdPosition(m, d)
        n = d.ncon
        if not n:
            return np.zeros((0, 2), int), np.zeros(0)
        bodies = np.sort(m.geom_bodyid[d.contact.geom[:n]], axis=1)
        return bodies, -d.contact.dist[:n].copy()

    def self_collisions(self, qpos) -> list[tuple[str, str, float]]:
        """(link, link, depth m) of the self-collisions (module doc) in one configuration."""
        pairs, depth = self._contacts(qpos)
        out = {}
        for (a, b), dep in zip(pairs, depth):
            if dep > SELF_DEPTH and (a, b) not in self.excluded:
                key = (self.model.body(int(a)).name, self.model.body(int(b)).name)
                out[key] = max(out.get(key, 0.0), float(dep))
        return [(a, b, dep) for (a, b), dep in out.items()]

    def _derivatives(self, q: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray]:
        m, T, dt = self.model, len(q), 1.0 / fps
        v = np.zeros((T, m.nv))
        for t in range(T):  # central differences on the configuration manifold
            a, b = max(0, t - 1), min(T - 1, t + 1)
            if b > a:
                mujoco.mj_differentiatePos(m, v[t], dt * (b - a), q[a], q[b])
        if T < 3:
            return v, np.zeros_like(v)
        v = gaussian_filter1d(v, SMOOTHING, axis=0, mode="nearest")
        return v, np.gradient(v, dt, axis=0)

    def _support(self) -> np.ndarray | None:
        """The support polygon (:func:`support_polygon`) of the pose in ``self.data``; None in flight."""
        d = self.data
        pts = []
        for bid, p, r in self.feet:
            w = d.xpos[bid] + p @ d.xmat[bid].reshape(3, 3).T
            pts.append(w[w[:, 2] - r < SUPPORT_HEIGHT, :2])
        pts = np.concatenate(pts)
        return support_polygon(pts) if len(pts) else None

    def figures(self, traj) -> dict:
        """Self-collision, centre-of-mass and ZMP figures of ``traj`` (module doc; :data:`FIGURES`)."""
        return summarize(self.frames(np.concatenate([traj.base_position, traj.base_orientation, traj.positions],
                                                    axis=1), traj.fps))

    def frames(self, q: np.ndarray, fps: float) -> dict:
        """Per frame of configurations ``q (T, 7 + n)`` (base xyz, quaternion wxyz, joints) at
        ``fps``: ``collision_depth (T,)`` (the deepest self-collision, 0 if none), ``collision_pairs``
        (T sets of colliding link pairs), ``com (T, 2)``,
        ``zmp (T, 2)`` (NaN where undefined), ``support`` (T polygons or None in flight),
        ``com_outside``, ``zmp_outside (T,)`` (m outside the polygon; NaN without polygon / ZMP)."""
        m, d = self.model, self.data
        q = np.atleast_2d(np.asarray(q, float))
        T = len(q)
        depth, com, hulls, colliding = np.zeros(T), np.zeros((T, 2)), [], []
        for t in range(T):
            pairs, dep = self._contacts(q[t])
            deep = [(x, (int(a), int(b))) for (a, b), x in zip(pairs, dep) if x > SELF_DEPTH and (a, b) not in self.excluded]
            depth[t] = max((x for x, _ in deep), default=0.0)
            colliding.append({(m.body(a).name, m.body(b).name) for _, (a, b) in deep})
            com[t] = d.subtree_com[1, :2]
            hulls.append(self._support())
        v, acc = self._derivatives(q, fps)
        zmp = np.full((T, 2), np.nan)
        flags = m.opt.disableflags
        m.opt.disableflags = flags | mujoco.mjtDisableBit.mjDSBL_CONSTRAINT  # no contact or limit forces
        try:
            for t in range(T):
                d.qpos[:], d.qvel[:], d.qacc[:] = q[t], v[t], acc[t]
                mujoco.mj_inverse(m, d)
                force = d.qfrc_inverse[:3]  # the free joint's: world-frame force, body-frame torque
                if force[2] >= MIN_LOAD * self.weight:
                    moment = d.xmat[1].reshape(3, 3) @ d.qfrc_inverse[3:6] + np.cross(d.xpos[1], force)
                    zmp[t] = np.array([-moment[1], moment[0]]) / force[2]  # about the origin, floor z = 0
        finally:
            m.opt.disableflags = flags
        out = lambda p, h: np.nan if h is None or not np.all(np.isfinite(p)) else distance_outside(p, h)  # noqa: E731
        return {"collision_depth": depth, "collision_pairs": colliding, "com": com, "zmp": zmp, "support": hulls,
                "com_outside": np.array([out(c, h) for c, h in zip(com, hulls)]),
                "zmp_outside": np.array([out(z, h) for z, h in zip(zmp, hulls)])}


def summarize(f: dict) -> dict:
    """:data:`FIGURES` from :meth:`BalanceModel.frames`: self-collision frames and the deepest
    one (m); support frames; the share of them with the CoM outside the support polygon and the
    farthest (m); the share of the support frames with a ZMP that have it outside, and the 90th
    percentile of its distance outside (m)."""
    com = f["com_outside"][np.isfinite(f["com_outside"])]
    zmp = f["zmp_outside"][np.isfinite(f["zmp_outside"])]
    return {
        "self_collision_frames": int((f["collision_depth"] > 0).sum()),
        "self_collision_depth_max_m": float(f["collision_depth"].max(initial=0.0)),
        "support_frames": int(len(com)),
        "com_outside_support_share": float((com > 0).mean()) if len(com) else 0.0,
        "com_outside_support_max_m": float(com.max()) if len(com) else 0.0,
        "zmp_outside_support_share": float((zmp > 0).mean()) if len(zmp) else 0.0,
        "zmp_outside_support_p90_m": float(np.percentile(zmp, 90)) if len(zmp) else 0.0,
    }


def for_retargeter(rt) -> BalanceModel:
    """The :class:`BalanceModel` of a :class:`~gmd_ros.robots.retarget.Retargeter`'s robot; its
    feet's contact points are those of the floor limit (the collision geometry's points that can
    be lowest: the outline of the sole)."""
    feet = {rt.cfg.feet[side].link: pr for side, pr in rt.floor_points.items()}
    return BalanceModel(rt.robot.urdf_path, rt.cfg.base_link, rt.robot.joint_names, feet)
