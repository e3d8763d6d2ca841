"""Best of N and the result: the hard collision check and goal costs pick a candidate; its joints
are cleaned up, given global rotations and turned into the map frame."""
from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Optional

import numpy as np
import torch

from .. import frames
from ..diffusion.sampling import ModelSpace
from ..maps import DistanceMap, least_clearance
from ..motion import skeleton
from ..motion.metrics import foot_contact_shares, foot_skating_ratio, heading_error
from ..motion import plausibility
from ..motion.body import rigid_body, rigid_projection
from ..motion.representation import features_to_joints, heading_to_yaw, root_from_features
from ..types import ModelError, MotionResult, Status
from .problem import PlanProblem
from .settings import PlannerSettings, PostSettings

__all__ = ["Selection", "select", "clearances", "to_result", "global_rotations"]


@dataclass
class Selection:
    """Every candidate's root, costs and validity (tensors over the batch) and the chosen index."""

    best: int
    features: torch.Tensor      # (B, T, 263)
    xz: torch.Tensor            # (B, T, 2) canonical
    heading: torch.Tensor       # (B, T) r
    terms: dict                 # goal term name -> (B,)
    total: torch.Tensor
    keyframe_error: torch.Tensor
    keyframe_error_sampled: torch.Tensor
    clearance: torch.Tensor
    body_clearance: torch.Tensor
    collides: torch.Tensor
    valid: torch.Tensor
    order: list                 # candidates best first (valid ones by goal cost, then invalid ones)


@torch.no_grad()
def select(problem: PlanProblem, space: ModelSpace, x: torch.Tensor, sdf: Optional[DistanceMap], settings: PlannerSettings,
           keyframe_error_sampled: Optional[torch.Tensor] = None) -> Selection:
    """A candidate is valid when every root point clears the inflated obstacles by more than the
    collision margin, no joint's horizontal position lies in an occupied cell, and it meets its
    keyframes (before and after the snap) within the goal tolerance; valid ones rank by goal cost
    (then invalid ones, colliding ones last)."""
    sel = settings.selection
    feats = space.features(x)  # (B, T, 263)
    xz, heading = space.root(x)
    if not torch.isfinite(feats).all():
        raise ModelError("the motion model produced non-finite values")
    B = x.shape[0]
    goal = problem.goal(settings.goals, sdf)
    terms = goal.terms(xz, heading) if goal is not None else {}
    total = goal(xz, heading) if goal is not None else torch.zeros(B)
    kf_err = problem.keyframe_error(xz)
    kf_err_sampled = kf_err if keyframe_error_sampled is None else keyframe_error_sampled
    clearance, body = clearances(features_to_joints(feats, absolute=True), xz, sdf, problem.start)
    if not sel.whole_body:
        body = torch.full_like(body, float("inf"))
    collides = (clearance <= sel.collision_margin) | (body <= sel.body_margin)
    misses = torch.maximum(kf_err, kf_err_sampled) > sel.goal_tolerance  # no snap by more than that
    valid = ~(collides | misses)
    rank = total + 1e6 * (~valid).float() + 1e3 * collides.float()
    order = [int(b) for b in torch.argsort(rank, stable=True)]
    return Selection(order[0], feats, xz, heading, terms, total, kf_err, kf_err_sampled,
                     clearance, body, collides, valid, order)


def clearances(joints: torch.Tensor, xz: torch.Tensor, sdf: Optional[DistanceMap], start) -> tuple:
    """Per candidate: the root's least inflated clearance, and the least distance of any joint's
    horizontal position to an occupied cell (the inflated SDF plus its inflation; <= 0 inside one).
    ``joints`` (B, T, 22, 3) and ``xz`` (B, T, 2) canonical; inf without a map."""
    B = xz.shape[0]
    if sdf is None:
        inf = torch.full((B,), float("inf"))
        return inf, inf
    root = least_clearance(sdf, frames.canonical_to_map(xz, start))
    body = least_clearance(sdf, frames.canonical_to_map(joints[..., [0, 2]].reshape(B, -1, 2), start), body=True)
    return root, body


def global_rotations(joints_map: np.ndarray) -> np.ndarray:
    """(T, 22, 4) wxyz global joint rotations in the map frame (of the rest pose facing +x) from
    map-frame joint positions (T, 22, 3), by the skeleton's IK."""
    local = skeleton.rotations_from_positions(frames.ros_to_hml(np.asarray(joints_map, np.float64)))
    glob = [local[:, 0]]
    for j in range(1, len(skeleton.JOINT_NAMES)):
        glob.append(skeleton.quat_mul(glob[skeleton.PARENTS[j]], local[:, j]))
    glob = np.stack(glob, axis=1)  # HumanML3D axes
    # the same rotation in ROS axes: permute the vector part
    return np.concatenate([glob[..., :1], frames.hml_to_ros(glob[..., 1:])], axis=-1)


def _post_process(features: np.ndarray, problem: PlanProblem, post: PostSettings, timings: dict):
    """Canonical features of one candidate -> (map-frame joints, rotations, foot and body costs).

    The delivered body is one rigid skeleton turning with the root (:func:`gmd_ros.motion.body.rigid_body`),
    its feet cleaned up, its bone lengths restored after the clean-up."""
    joints_c = features_to_joints(features, absolute=True)
    T = problem.num_frames
    skate_raw = float(foot_skating_ratio(joints_c)) if T >= 2 else 0.0
    r, _, _ = root_from_features(features, absolute=True)
    joints_c = rigid_body(joints_c, np.unwrap(np.asarray(heading_to_yaw(np.asarray(r, np.float64)))))
    if post.foot_cleanup:
        from ..motion.cleanup import clean_motion
        tf = time.perf_counter()
        joints_c = rigid_projection(clean_motion(joints_c))
        timings["cleanup"] = time.perf_counter() - tf
    costs = dict(foot_skating_raw=skate_raw,
                 foot_skating=float(foot_skating_ratio(joints_c)) if T >= 2 else 0.0,
                 foot_support=float(foot_contact_shares(joints_c)["support"]) if T >= 2 else 1.0,
                 **plausibility.figures(joints_c))
    joints = frames.canonical_points_to_map(np.asarray(joints_c, np.float64), problem.start).astype(np.float32)
    tr = time.perf_counter()
    rotations = global_rotations(joints).astype(np.float32) if len(joints) else np.zeros((0, 22, 4), np.float32)
    timings["rotations"] = time.perf_counter() - tr
    return joints, rotations, costs


def _delivered_clearance(joints_map: np.ndarray, sdf: Optional[DistanceMap]) -> float:
    """The least distance (m) of a delivered joint's horizontal position to an occupied cell."""
    if sdf is None or len(joints_map) == 0:
        return float("inf")
    pts = torch.as_tensor(joints_map[..., :2].reshape(-1, 2), dtype=torch.float32)
    with torch.no_grad():
        return float(least_clearance(sdf, pts, body=True))


def _heading_report(problem: PlanProblem, final_yaw: float, settings: PlannerSettings, costs: dict) -> str:
    """``costs["heading_error"]``: |final yaw - goal yaw| (rad) when the request asks for the goal
    heading; returns the message's note when that exceeds ``selection.heading_tolerance_deg``."""
    req = problem.request
    if req.goal is None or not req.use_goal_heading:
        return ""
    err = heading_error(final_yaw, req.goal.yaw)
    costs["heading_error"] = err
    tol = settings.selection.heading_tolerance_deg
    if math.degrees(err) <= tol:
        return ""
    return f"; the final heading misses the goal heading by {math.degrees(err):.0f} deg (> {tol:g} deg)"


def to_result(problem: PlanProblem, sel: Selection, settings: PlannerSettings, timings: dict,
              t0: float, sdf: Optional[DistanceMap] = None) -> MotionResult:
    """The best candidate whose delivered joints (after the clean-up) also clear the obstacles, as a
    map-frame MotionResult; NO_VALID_PLAN saying why when there is none.  A failed result carries
    no trajectory (empty joints, root and features): nothing a client could execute by mistake."""
    start, B, T = problem.start, problem.num_candidates, problem.num_frames
    delivered = None
    for b in sel.order:
        if not bool(sel.valid[b]):
            break
        f = sel.features[b].cpu().numpy().astype(np.float32)
        joints, rotations, foot = _post_process(f, problem, settings.post, timings)
        if not settings.selection.whole_body or _delivered_clearance(joints, sdf) > settings.selection.body_margin:
            delivered = (b, f, joints, rotations, foot)
            break
    b = delivered[0] if delivered is not None else sel.best
    kf_err, kf_sampled = float(sel.keyframe_error[b]), float(sel.keyframe_error_sampled[b])
    costs = {k: float(v[b]) for k, v in sel.terms.items()}
    costs.update(total=float(sel.total[b]), goal_error=kf_err, goal_error_sampled=kf_sampled,
                 min_clearance=float(sel.clearance[b]), min_body_clearance=float(sel.body_clearance[b]),
                 valid_candidates=float(sel.valid.sum()), colliding_candidates=float(sel.collides.sum()))
    timings["total"] = time.perf_counter() - t0
    if delivered is None:
        if not bool(sel.valid[b]) and not bool(sel.collides[b]):
            why = f"misses the goal by {max(kf_err, kf_sampled):.2f} m (> {settings.selection.goal_tolerance} m)"
        elif float(sel.clearance[b]) <= settings.selection.collision_margin:
            why = f"collides with an obstacle (root clearance {float(sel.clearance[b]):.2f} m)"
        else:
            why = "has a joint in an occupied cell"
        return MotionResult(Status.NO_VALID_PLAN, f"no valid candidate out of {B}: the best {why}",
                            timings=timings, costs=costs, text=problem.request.text)
    _, f_best, joints, rotations, foot = delivered
    costs.update(foot)
    xy = frames.canonical_to_map(sel.xz[b].cpu().numpy().astype(np.float64), start)
    yaw = frames.yaw_canonical_to_map(np.asarray(heading_to_yaw(sel.heading[b].cpu().numpy()), np.float64), start)
    root = np.concatenate([xy, np.asarray(yaw).reshape(-1, 1)], -1).astype(np.float32)
    heading_note = _heading_report(problem, float(root[-1, 2]) if len(root) else 0.0, settings, costs)
    msg = f"planned {T} frames, best of {B} (goal error {kf_err:.3f} m){heading_note}"
    return MotionResult(Status.OK, msg, joints=joints, root=root, rotations=rotations, features=f_best,
                        timings=timings, costs=costs, text=problem.request.text)
